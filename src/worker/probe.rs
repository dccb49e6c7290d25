//! The probe of a video for the new-model dialog: its first frame and facts, read on the
//! worker so the UI never decodes.

use std::path::Path;

use super::JobError;
use crate::pixels::Rgba;

/// What the new-model dialog shows of a video.
#[derive(Debug, Clone)]
pub struct Probe {
    /// The first frame, downscaled to at most 640 px wide.
    pub first: Rgba,
    pub width: u32,
    pub height: u32,
    pub frames: Option<usize>,
    pub fps: Option<f64>,
    /// Set when the video was cut short (known on opening an MP4).
    pub truncation: Option<crate::video::Truncation>,
}

/// Reads a video's first frame and facts.
pub fn probe(path: &Path) -> Result<Probe, JobError> {
    let video = |e| JobError::Video { path: path.to_path_buf(), source: std::sync::Arc::new(e) };
    let mut src = crate::video::open_source(path).map_err(video)?;
    let info = src.info().clone();
    let frame = src.next_frame().map_err(video)?.ok_or_else(|| JobError::NoFrames { path: path.to_path_buf() })?;
    let img = frame.image;
    let (w, h) = img.dimensions();
    let img = if w > 640 { image::imageops::resize(&img, 640, (h * 640 / w).max(1), image::imageops::FilterType::Triangle) } else { img };
    let (pw, ph) = img.dimensions();
    Ok(Probe {
        first: Rgba::from_rgb(img.as_raw(), pw as usize, ph as usize),
        width: w,
        height: h,
        frames: info.frame_count,
        fps: info.fps,
        truncation: info.truncation,
    })
}
