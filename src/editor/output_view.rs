//! The output viewer: the animation at the playhead (a keyframe or an in-between), with an
//! optional onion skin of the neighbouring frames, the pose tool ([`super::pose_tool`]) and the
//! transport buttons.

use super::actions::Action;
use super::shortcuts::{self as sc, label};
use super::source_view::{aspect, fit};
use super::state::Playback;
use super::textures::output_texture;
use super::EditorApp;

pub fn output_view_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    let ctx = ui.ctx().clone();
    let t = app.ui.playhead;
    let n = app.doc.frame_count();
    // The key shown at t, its own or held (before the first key, after the last), if any.
    let (kind, shown_key) = match (app.doc.key_at(t), app.doc.held_key(t)) {
        (Some(k), _) => ("keyframe".to_string(), Some(k)),
        (None, Some((k, edge))) => (format!("{edge}: showing key at {} held", k.time), Some(k)),
        (None, None) => ("in-between".to_string(), None),
    };
    // Only a posed key (being solved) or an in-between (being made) is ever waited for.
    let needs_work = shown_key.map_or(app.doc.keys.len() >= 2, crate::project::KeyFrame::is_posed);
    ui.heading(format!("Animation — frame {t} of {n} ({kind})"));
    super::pose_tool::toolbar(app, ui);
    let side = fit(ui.available_size() - egui::vec2(0.0, 70.0), aspect(app));
    let current = output_texture(app, &ctx, t);
    let stale = current.is_none();
    if let Some(tex) = &current {
        app.ui.last_output = Some(tex.clone());
    }
    let (rect, _) = ui.allocate_exact_size(side, egui::Sense::hover());
    app.ui.output_rect = rect;
    let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, egui::Color32::from_gray(24));
    if let Some(tex) = current.or_else(|| app.ui.last_output.clone()) {
        painter.image(tex.id(), rect, uv, egui::Color32::WHITE);
    }
    if app.ui.onion {
        let neighbours = [t.checked_sub(1), (t + 1 < n).then_some(t + 1)];
        let tints = [egui::Color32::from_rgba_unmultiplied(255, 120, 120, 70), egui::Color32::from_rgba_unmultiplied(120, 200, 255, 70)];
        for (nb, tint) in neighbours.into_iter().zip(tints) {
            if let Some(tex) = nb.and_then(|f| output_texture(app, &ctx, f)) {
                painter.image(tex.id(), rect, uv, tint);
            }
        }
    }
    super::pose_tool::interact(app, ui, rect);
    // A segment that failed (or waits for a training model) says why instead.
    let failed = match stale.then(|| crate::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(t))).flatten() {
        Some(spec) => match app.ui.status.get(&spec.key) {
            Some(super::state::SegmentStatus::Failed(why) | super::state::SegmentStatus::Waiting(why)) => Some(why.clone()),
            _ => None,
        },
        None => None,
    };
    app.ui.waiting = stale && needs_work && failed.is_none();
    if let Some(why) = failed {
        let galley = painter.layout(why, egui::FontId::proportional(14.0), egui::Color32::from_rgb(255, 170, 80), rect.width() - 16.0);
        painter.galley(rect.left_top() + egui::vec2(8.0, 8.0), galley, egui::Color32::WHITE);
    } else if app.ui.waiting {
        painter.text(
            rect.left_top() + egui::vec2(8.0, 8.0),
            egui::Align2::LEFT_TOP,
            "computing…",
            egui::FontId::proportional(14.0),
            egui::Color32::YELLOW,
        );
    }
    ui.horizontal(|ui| {
        let playing = matches!(app.ui.playback, Playback::Playing { .. });
        let buttons: [(&str, Action, &egui::KeyboardShortcut, &str); 5] = [
            ("|<", Action::Home, &sc::HOME, "First frame"),
            ("<", Action::Step(-1), &sc::PREV, "Previous frame"),
            (if playing { "Pause" } else { "Play" }, Action::PlayPause, &sc::PLAY, if playing { "Pause" } else { "Play" }),
            (">", Action::Step(1), &sc::NEXT, "Next frame"),
            (">|", Action::End, &sc::END, "Last frame"),
        ];
        for (text, action, shortcut, tip) in buttons {
            if ui.button(text).on_hover_text(format!("{tip} ({})", label(&ctx, shortcut))).clicked() {
                app.push_action(action);
            }
        }
        ui.checkbox(&mut app.ui.looping, "Loop");
        ui.checkbox(&mut app.ui.onion, "Onion skin");
    });
}
