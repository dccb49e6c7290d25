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
    ui.heading(super::wording::frame_heading(t, n, &kind));
    super::pose_tool::toolbar(app, ui);
    // Room below the frame for the transport row, two lines high where the column is narrow
    // (its height as laid out last frame).
    let transport_id = ui.scope_id().with("transport height");
    let below = ui.data(|d| d.get_temp::<f32>(transport_id)).map_or(70.0, |h| (h + 16.0).max(70.0));
    let side = fit(ui.available_size() - egui::vec2(0.0, below), aspect(app));
    let current = output_texture(app, &ctx, t);
    let stale = current.is_none();
    if let Some(tex) = &current {
        app.ui.last_output = Some(tex.clone());
    }
    let (rect, _) = ui.allocate_exact_size(side, egui::Sense::hover());
    app.ui.output_rect = rect;
    app.ui.view = app.ui.loaded.as_ref().and_then(|l| view_size(rect.size() * ctx.pixels_per_point(), l.clip.crop_size(), l.clip.res));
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
    let row = transport_ui(app, ui);
    ui.data_mut(|d| d.insert_temp(transport_id, row.height()));
}

/// The transport buttons, Loop and Onion skin: a row that wraps at the column's width, so
/// that none is cut off in a narrow window. Returns the row's rect.
fn transport_ui(app: &mut EditorApp, ui: &mut egui::Ui) -> egui::Rect {
    let ctx = ui.ctx().clone();
    ui.horizontal_wrapped(|ui| {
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
    })
    .response
    .rect
}

/// The size in-betweens are drawn at for a viewer of `px` physical pixels: the crop's shape,
/// its height rounded up to a step of 32 pixels (so that a window resized by a few pixels
/// draws nothing again), no larger than the crop itself in the footage; `None` where that is
/// no larger than the model's frames (`res²`), which are shown then.
pub fn view_size(px: egui::Vec2, (cw, ch): (u32, u32), res: u32) -> Option<(u32, u32)> {
    if cw < 16 || ch < 16 || !px.x.is_finite() || !px.y.is_finite() {
        return None;
    }
    let aspect = cw as f32 / ch as f32;
    let fit = px.y.min(px.x / aspect).max(16.0);
    let h = (((fit / 32.0).ceil() * 32.0) as u32).min(ch);
    let w = ((h as f32 * aspect).round() as u32).clamp(16, cw);
    (w.max(h) > res).then_some((w, h.max(16)))
}

#[cfg(test)]
mod tests {
    use super::view_size;

    #[test]
    fn the_view_size_has_the_crops_shape_in_steps_and_never_exceeds_it() {
        // A 9:16 crop in a viewer 300 × 500 pixels: 512 high (500 rounded up), 288 wide.
        assert_eq!(view_size(egui::vec2(300.0, 500.0), (1080, 1920), 128), Some((288, 512)));
        // A few pixels more draw nothing again.
        assert_eq!(view_size(egui::vec2(302.0, 505.0), (1080, 1920), 128), Some((288, 512)));
        // Never larger than the crop in the footage.
        assert_eq!(view_size(egui::vec2(2000.0, 2000.0), (400, 300), 128), Some((400, 300)));
        // No larger than the model's frames: those are shown.
        assert_eq!(view_size(egui::vec2(500.0, 500.0), (128, 128), 128), None);
        assert_eq!(view_size(egui::vec2(90.0, 90.0), (1920, 1080), 128), None);
    }
}
