//! Hover texts that stay in their panel: egui places a tooltip below its widget, as wide as
//! the style's tooltip width, and moves it left where that runs past the window, so a long
//! one on a control in the inspector (on the window's right) would cover the viewers. These
//! are as wide as the room from the widget's left edge to the window's right edge, below the
//! widget (or above it, near the bottom).

/// The narrowest such tooltip, where the room right of the widget is less (it then moves left
/// as egui's own do).
const MIN_WIDTH: f32 = 160.0;

/// Shows `text` on hovering the enabled widget `r`, right of its left edge (see the module doc).
pub fn hover_text_rightwards(r: egui::Response, text: &str) -> egui::Response {
    // The popup's frame (margins and stroke) lies inside the width it is given.
    let room = r.ctx.content_rect().right() - r.rect.left() - 4.0;
    let mut tip = egui::Tooltip::for_enabled(&r);
    tip.popup = tip.popup.width(room.max(MIN_WIDTH)).align(egui::RectAlign::BOTTOM_START).align_alternatives(&[egui::RectAlign::TOP_START]);
    tip.show(|ui| ui.label(text));
    r
}
