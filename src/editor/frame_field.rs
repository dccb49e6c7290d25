//! Source frame numbers as the artist reads and types them: `120`, or `2:120` for frame 120 of
//! take 2 ([`crate::video::number_label`], [`crate::video::parse_number`]). A clip of several
//! takes numbers its frames a million apart, so the scrubber and a key's frame field move over
//! the frames the clip has (its positions, [`Loaded::position`]), not over the numbers between
//! them: one arrow press or one step of a drag goes from a take's last frame to the next one's
//! first.

use super::state::Loaded;
use crate::video::{number_label, parse_number};

/// A slider over the clip's frames, at position `pos` ([`Loaded::frame_at`]); the arrow keys
/// step it one frame.
pub fn frame_slider<'a>(loaded: &'a Loaded, pos: &'a mut usize) -> egui::Slider<'a> {
    let last = loaded.frame_count().saturating_sub(1);
    egui::Slider::new(pos, 0..=last)
        .integer()
        .custom_formatter(move |v, _| number_label(loaded.frame_at(v as usize)))
        .custom_parser(move |text| parse_number(text).map(|n| loaded.position(n) as f64))
}

/// A field of the clip's frames, at position `pos`: dragged one frame a step, or typed as a
/// frame number (the nearest frame the clip has).
pub fn frame_drag<'a>(loaded: &'a Loaded, pos: &'a mut usize) -> egui::DragValue<'a> {
    let last = loaded.frame_count().saturating_sub(1);
    egui::DragValue::new(pos)
        .range(0..=last)
        .custom_formatter(move |v, _| number_label(loaded.frame_at(v as usize)))
        .custom_parser(move |text| parse_number(text).map(|n| loaded.position(n) as f64))
}

/// A field of a frame number before any clip is loaded: typed as `120` or `2:120`.
pub fn number_drag(number: &mut u32) -> egui::DragValue<'_> {
    egui::DragValue::new(number).custom_formatter(|v, _| number_label(v as u32)).custom_parser(|text| parse_number(text).map(f64::from))
}
