//! The source viewer: scrub the training clip, a filmstrip of thumbnails around the scrub
//! position, and the button that puts the frame on the timeline.

use super::actions::Action;
use super::shortcuts::{self as sc, label};
use super::textures::source_frame_texture;
use super::EditorApp;

/// Thumbnails in the filmstrip.
const STRIP: i64 = 9;

/// Fits an image of `aspect` (width over height) into `avail`, 32 points at least a side.
pub fn fit(avail: egui::Vec2, aspect: f32) -> egui::Vec2 {
    let aspect = if aspect.is_finite() && aspect > 0.0 { aspect } else { 1.0 };
    let w = avail.x.min(avail.y * aspect).max(32.0);
    egui::vec2(w, (w / aspect).max(32.0))
}

/// The shape frames are shown in: the open clip's crop, or a square before one is open.
pub fn aspect(app: &EditorApp) -> f32 {
    app.ui.loaded.as_ref().map_or(1.0, super::state::Loaded::aspect)
}

pub fn source_view_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    ui.heading("Source");
    let Some((first, last)) = app.ui.loaded.as_ref().map(super::state::Loaded::frame_range) else {
        ui.label("No clip loaded yet.");
        return;
    };
    let ctx = ui.ctx().clone();
    let side = fit(ui.available_size() - egui::vec2(0.0, 120.0), aspect(app));
    let scrub = app.ui.scrub;
    match source_frame_texture(&mut app.ui, &ctx, scrub) {
        Some(t) => {
            ui.add(egui::Image::new((t.id(), side)).sense(egui::Sense::hover()));
        }
        None => {
            ui.allocate_space(side);
        }
    }
    ui.horizontal(|ui| {
        ui.spacing_mut().slider_width = (ui.available_width() - 90.0).max(80.0);
        ui.add(egui::Slider::new(&mut app.ui.scrub, first..=last).text("frame").integer());
    });
    // The filmstrip: every `step`-th frame around the scrub position.
    let step = (i64::from(last - first) / 60).max(1);
    ui.horizontal(|ui| {
        // As wide as the column allows (at most 44 px): a strip wider than the column would
        // run under the animation viewer's transport controls.
        let gap = ui.spacing().item_spacing.x;
        let side = ((ui.available_width() - gap * (STRIP - 1) as f32) / STRIP as f32).clamp(12.0, 44.0);
        let thumb = egui::vec2(side, side / aspect(app));
        for j in -(STRIP / 2)..=STRIP / 2 {
            let n = i64::from(app.ui.scrub) + j * step;
            if n < i64::from(first) || n > i64::from(last) {
                ui.allocate_space(thumb);
                continue;
            }
            let n = n as u32;
            if let Some(t) = source_frame_texture(&mut app.ui, &ctx, n) {
                let r = ui.add(egui::Image::new((t.id(), thumb)).sense(egui::Sense::click()));
                if j == 0 {
                    ui.painter().rect_stroke(
                        r.rect,
                        2.0,
                        egui::Stroke::new(2.0, ui.visuals().selection.bg_fill),
                        egui::StrokeKind::Outside,
                    );
                }
                if r.on_hover_text(format!("frame {n}")).clicked() {
                    app.ui.scrub = n;
                }
            }
        }
    });
    let at = app.ui.playhead;
    let tip = format!("Put source frame {} on the timeline at frame {at} ({})", app.ui.scrub, label(&ctx, &sc::ADD_KEY));
    if ui.button("Add keyframe at playhead").on_hover_text(tip).clicked() {
        app.push_action(Action::AddKey);
    }
}
