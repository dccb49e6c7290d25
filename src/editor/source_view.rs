//! The source viewer: scrub the training clip (frame after frame, take after take), which take
//! the frame is of, a filmstrip of thumbnails around the scrub position, and the button that
//! puts the frame on the timeline.

use super::actions::Action;
use super::frame_field::frame_slider;
use super::shortcuts::{self as sc, label};
use super::textures::source_frame_texture;
use super::EditorApp;
use crate::video::number_label;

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
    let Some(loaded) = app.ui.loaded.clone() else {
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
    // Over the frames the clip has, take after take (their numbers jump between takes).
    let at = loaded.position(scrub);
    let mut pos = at;
    ui.horizontal(|ui| {
        ui.spacing_mut().slider_width = (ui.available_width() - 90.0).max(80.0);
        ui.add(frame_slider(&loaded, &mut pos).text("frame"));
    });
    if pos != at {
        app.ui.scrub = loaded.frame_at(pos);
    }
    if let Some(take) = loaded.take_label(app.ui.scrub) {
        ui.weak(take);
    }
    // The filmstrip: every `step`-th frame around the scrub position.
    let count = loaded.frame_count() as i64;
    let step = (count / 60).max(1);
    let centre = loaded.position(app.ui.scrub) as i64;
    ui.horizontal(|ui| {
        // As wide as the column allows (at most 44 px): a strip wider than the column would
        // run under the animation viewer's transport controls.
        let gap = ui.spacing().item_spacing.x;
        let side = ((ui.available_width() - gap * (STRIP - 1) as f32) / STRIP as f32).clamp(12.0, 44.0);
        let thumb = egui::vec2(side, side / aspect(app));
        for j in -(STRIP / 2)..=STRIP / 2 {
            let p = centre + j * step;
            if p < 0 || p >= count {
                ui.allocate_space(thumb);
                continue;
            }
            let n = loaded.frame_at(p as usize);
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
                if r.on_hover_text(format!("frame {}", number_label(n))).clicked() {
                    app.ui.scrub = n;
                }
            }
        }
    });
    let at = app.ui.playhead;
    let tip = format!("Put source frame {} on the timeline at frame {at} ({})", number_label(app.ui.scrub), label(&ctx, &sc::ADD_KEY));
    if ui.button("Add keyframe at playhead").on_hover_text(tip).clicked() {
        app.push_action(Action::AddKey);
    }
}
