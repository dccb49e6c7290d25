//! Export of an animation as a PNG sequence (and optionally a GIF), each file written
//! atomically; and the probe of a video for the new-model dialog.

use std::path::{Path, PathBuf};

use super::{Cancel, Rgba};
use crate::interp::{encode_png, to_image};
use crate::model::file::write_atomic;
use crate::project::ExportSettings;

/// The file names an export writes: `<prefix><number>.png` from `start_index`, zero padded to
/// `padding` digits (more when the numbers need them).
pub fn file_names(settings: &ExportSettings, count: usize) -> Vec<String> {
    let p = settings.padding;
    (0..count).map(|i| format!("{}{:0p$}.png", settings.prefix, u64::from(settings.start_index) + i as u64)).collect()
}

fn encode_gif(frames: &[Vec<f32>], res: usize, fps: f32) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    {
        let mut enc = image::codecs::gif::GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(image::codecs::gif::Repeat::Infinite).map_err(|e| e.to_string())?;
        let delay = image::Delay::from_numer_denom_ms(1000, fps.max(0.1).round() as u32);
        for f in frames {
            let rgba = Rgba::from_planar(f, res);
            let img = image::RgbaImage::from_raw(res as u32, res as u32, rgba.pixels).ok_or("GIF frame size")?;
            enc.encode_frame(image::Frame::from_parts(img, 0, 0, delay)).map_err(|e| format!("encoding the GIF: {e}"))?;
        }
    }
    Ok(bytes)
}

/// Writes `frames` (planar f32) into `folder`. On error or cancel, the files written so far are
/// removed again, so a folder never holds half an export. `progress(files_done)`.
pub fn write_sequence(
    frames: &[Vec<f32>],
    res: usize,
    folder: &Path,
    settings: &ExportSettings,
    fps: f32,
    cancel: &Cancel,
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(folder).map_err(|e| format!("{}: cannot create the folder: {e}", folder.display()))?;
    let mut written: Vec<PathBuf> = Vec::new();
    let result = (|| {
        for (i, (name, frame)) in file_names(settings, frames.len()).iter().zip(frames).enumerate() {
            if cancel.is_cancelled() {
                return Err("cancelled".to_string());
            }
            let path = folder.join(name);
            let bytes = encode_png(&to_image(frame, res)).map_err(|e| format!("{e:#}"))?;
            write_atomic(&path, &bytes).map_err(|e| format!("{e:#}"))?;
            written.push(path);
            progress(i + 1);
        }
        if settings.gif {
            let path = folder.join(format!("{}.gif", settings.prefix.trim_end_matches(['_', '-', '.'])));
            write_atomic(&path, &encode_gif(frames, res, fps)?).map_err(|e| format!("{e:#}"))?;
            written.push(path);
        }
        Ok(())
    })();
    match result {
        Ok(()) => Ok(written),
        Err(e) => {
            for p in &written {
                let _ = std::fs::remove_file(p);
            }
            Err(e)
        }
    }
}

/// What the new-model dialog shows of a video.
#[derive(Debug, Clone)]
pub struct Probe {
    /// The first frame, downscaled to at most 640 px wide.
    pub first: Rgba,
    pub width: u32,
    pub height: u32,
    pub frames: Option<usize>,
    pub fps: Option<f64>,
}

/// Reads a video's first frame and facts.
pub fn probe(path: &Path) -> Result<Probe, String> {
    let mut src = crate::video::open_source(path).map_err(|e| format!("{e:#}"))?;
    let info = src.info().clone();
    let frame = src.next_frame().map_err(|e| format!("{e:#}"))?.ok_or_else(|| format!("{}: the clip has no frames", path.display()))?;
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
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_prefix_padding_and_start() {
        let s = ExportSettings { prefix: "walk_".into(), padding: 3, start_index: 98, ..ExportSettings::default() };
        assert_eq!(file_names(&s, 4), vec!["walk_098.png", "walk_099.png", "walk_100.png", "walk_101.png"]);
        let s = ExportSettings { prefix: "f".into(), padding: 1, start_index: 9, ..ExportSettings::default() };
        assert_eq!(file_names(&s, 2), vec!["f9.png", "f10.png"]);
    }

    #[test]
    fn a_cancelled_export_leaves_no_files() {
        let dir = tempfile::tempdir().unwrap();
        let frames = vec![vec![0.5f32; 3 * 4 * 4]; 5];
        let cancel = Cancel::default();
        let mut seen = 0;
        let err = write_sequence(&frames, 4, dir.path(), &ExportSettings::default(), 25.0, &cancel, &mut |n| {
            seen = n;
            if n == 3 {
                cancel.cancel();
            }
        })
        .unwrap_err();
        assert_eq!((err.as_str(), seen), ("cancelled", 3));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let s = ExportSettings { gif: true, ..ExportSettings::default() };
        let files = write_sequence(&frames, 4, dir.path(), &s, 25.0, &Cancel::default(), &mut |_| {}).unwrap();
        assert_eq!(files.len(), 6);
        assert!(files[5].ends_with("frame.gif"));
        let img = image::open(&files[0]).unwrap().to_rgb8();
        assert_eq!((img.width(), img.get_pixel(1, 1)[0]), (4, 128));
    }
}
