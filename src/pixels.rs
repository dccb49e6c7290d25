//! Pixels between the layers: the networks and synthesis work on planar f32 RGB in [0, 1]
//! (`3 × res × res`), clips hold interleaved u8 RGB, the UI uploads RGBA8, files are PNG.
//! One conversion each way, one PNG encoder, and one writer of numbered PNG sequences with
//! one file-naming rule, for the command line, the editor's export and its screenshot.

use std::path::{Path, PathBuf};

use crate::fs::{self, FsError};
use crate::image_buf::{Planar, PlanarRef};

/// Errors writing pictures.
#[derive(Debug, thiserror::Error)]
pub enum PixelsError {
    #[error("PNG encoding failed: {0}")]
    Encode(String),
    #[error(transparent)]
    Fs(#[from] FsError),
    #[error("cancelled")]
    Cancelled,
    /// A frame of another size than the sequence's: a bug, never the artist's input.
    #[error("internal: a frame of {got:?} (channels, height, width) for a sequence of {want:?}")]
    Size { got: (usize, usize, usize), want: (usize, usize, usize) },
}

/// u8 interleaved RGB `res × res` → planar f32 in [0, 1].
pub fn planar(pixels: &[u8], res: usize) -> Vec<f32> {
    planar_of(pixels, res * res)
}

/// u8 interleaved RGB of `hw` pixels (any shape) → planar f32 in [0, 1].
fn planar_of(pixels: &[u8], hw: usize) -> Vec<f32> {
    let mut out = vec![0f32; 3 * hw];
    for (p, rgb) in pixels.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * hw + p] = f32::from(rgb[c]) / 255.0;
        }
    }
    out
}

/// [`planar`] with its shape: u8 interleaved RGB `res × res` → the image `3 × res × res`.
pub fn planar_image(pixels: &[u8], res: usize) -> Planar {
    planar_sized(pixels, (res, res))
}

/// u8 interleaved RGB of `(h, w)` → the image `3 × h × w`.
pub fn planar_sized(pixels: &[u8], (h, w): (usize, usize)) -> Planar {
    Planar::new(planar_of(pixels, h * w), 3, h, w)
}

/// One planar value in [0, 1] (clamped) as u8.
fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Planar f32 RGB `res × res` → interleaved u8, RGB or (with `alpha`) RGBA with alpha 255.
fn interleave(planar: &[f32], res: usize, alpha: bool) -> Vec<u8> {
    interleave_of(planar, res * res, alpha)
}

/// [`interleave`] of `hw` pixels (any shape).
fn interleave_of(planar: &[f32], hw: usize, alpha: bool) -> Vec<u8> {
    let mut out = Vec::with_capacity(hw * if alpha { 4 } else { 3 });
    for p in 0..hw {
        out.extend((0..3).map(|c| to_u8(planar[c * hw + p])));
        if alpha {
            out.push(255);
        }
    }
    out
}

/// Planar f32 in [0, 1] → an RGB image.
pub fn to_image(planar: &[f32], res: usize) -> image::RgbImage {
    let side = res as u32;
    image::RgbImage::from_raw(side, side, interleave(planar, res, false)).unwrap_or_else(|| image::RgbImage::new(side, side))
}

/// An RGBA8 image (straight alpha, sRGB), what the UI uploads as a texture.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgba {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

impl Rgba {
    /// From planar f32 RGB in [0, 1] (clamped).
    pub fn from_planar(planar: &[f32], res: usize) -> Self {
        Self { width: res, height: res, pixels: interleave(planar, res, true) }
    }

    /// From planar f32 RGB of `(height, width)` in [0, 1] (clamped).
    pub fn from_planar_sized(planar: &[f32], (h, w): (usize, usize)) -> Self {
        Self { width: w, height: h, pixels: interleave_of(planar, h * w, true) }
    }

    /// From interleaved u8 RGB.
    pub fn from_rgb(rgb: &[u8], width: usize, height: usize) -> Self {
        Self { width, height, pixels: rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect() }
    }

    /// As an `image` buffer (for encoders).
    pub fn to_image(&self) -> image::RgbaImage {
        let (w, h) = (self.width as u32, self.height as u32);
        image::RgbaImage::from_raw(w, h, self.pixels.clone()).unwrap_or_else(|| image::RgbaImage::new(w, h))
    }
}

/// Interleaved u8 pixels (`color`: RGB8 or RGBA8) as PNG bytes.
///
/// # Errors
/// [`PixelsError::Encode`] when the buffer does not match the size.
pub fn encode_png(pixels: &[u8], width: u32, height: u32, color: image::ExtendedColorType) -> Result<Vec<u8>, PixelsError> {
    use image::ImageEncoder;
    let expected = u64::from(width) * u64::from(height) * u64::from(color.bits_per_pixel() / 8);
    if pixels.len() as u64 != expected {
        return Err(PixelsError::Encode(format!("{} bytes for a {width}×{height} {color:?} image, expected {expected}", pixels.len())));
    }
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(pixels, width, height, color)
        .map_err(|e| PixelsError::Encode(e.to_string()))?;
    Ok(bytes)
}

/// A planar frame as PNG bytes.
///
/// # Errors
/// As [`encode_png`].
pub fn planar_png(planar: &[f32], res: usize) -> Result<Vec<u8>, PixelsError> {
    planar_png_sized(planar, (res, res))
}

/// [`planar_png`] of a `(h, w)` frame.
pub fn planar_png_sized(planar: &[f32], (h, w): (usize, usize)) -> Result<Vec<u8>, PixelsError> {
    encode_png(&interleave_of(planar, h * w, false), w as u32, h as u32, image::ExtendedColorType::Rgb8)
}

/// The one naming rule of numbered PNG sequences: `<prefix><number>.png`, numbers from
/// `start` zero padded to `padding` digits (more when a number needs them).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SequenceNames {
    pub prefix: String,
    pub padding: usize,
    pub start: u64,
}

impl SequenceNames {
    /// The command line's names for `count` frames: `<prefix>_0001.png`…, at least 4 digits
    /// and as many as the last number needs, so that the files sort in time order.
    pub fn numbered(prefix: &str, count: usize) -> Self {
        Self { prefix: format!("{prefix}_"), padding: count.to_string().len().max(4), start: 1 }
    }

    /// The name of file `i` (0-based).
    pub fn name(&self, i: usize) -> String {
        let p = self.padding;
        format!("{}{:0p$}.png", self.prefix, self.start + i as u64)
    }

    /// The names of `count` files.
    pub fn names(&self, count: usize) -> Vec<String> {
        (0..count).map(|i| self.name(i)).collect()
    }
}

/// A numbered PNG sequence of `(height, width)` frames written as they are drawn, so that a
/// long animation at full size is never held in memory: staged ([`fs::Staged`]) and published
/// whole, so that a run that fails or is cancelled leaves an earlier sequence of the same names
/// intact. The command line and the editor's export both write through it.
#[derive(Debug)]
pub struct PngSequence {
    staged: fs::Staged,
    names: SequenceNames,
    size: (usize, usize),
    frames: usize,
}

impl PngSequence {
    /// A sequence to be published into `folder`; nothing is written until the first frame.
    pub fn new(folder: &Path, names: SequenceNames, size: (usize, usize)) -> Self {
        Self { staged: fs::Staged::new(folder), names, size, frames: 0 }
    }

    /// `(height, width)` of every frame.
    pub fn size(&self) -> (usize, usize) {
        self.size
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The staged PNGs, in order.
    pub fn pngs(&self) -> &[PathBuf] {
        &self.staged.written()[..self.frames]
    }

    /// The staged set, for files written beside the PNGs (a GIF, an MP4).
    pub fn staged(&mut self) -> &mut fs::Staged {
        &mut self.staged
    }

    /// Writes the next frame (planar RGB f32 of the sequence's size).
    ///
    /// # Errors
    /// A frame of another size ([`PixelsError::Size`]), encoding fails, or the folder or the
    /// file cannot be written.
    pub fn emit(&mut self, frame: PlanarRef<'_>) -> Result<(), PixelsError> {
        let want = (3, self.size.0, self.size.1);
        let got = (frame.c(), frame.h(), frame.w());
        if got != want {
            return Err(PixelsError::Size { got, want });
        }
        let bytes = planar_png_sized(frame.data(), self.size)?;
        self.staged.write(&self.names.name(self.frames), &bytes)?;
        self.frames += 1;
        Ok(())
    }

    /// Moves the whole sequence (and what was staged beside it) into the folder.
    ///
    /// # Errors
    /// A file cannot be moved.
    pub fn publish(self) -> Result<Vec<PathBuf>, PixelsError> {
        Ok(self.staged.publish()?)
    }

    /// Removes everything staged.
    pub fn abandon(&mut self) {
        self.staged.abandon();
        self.frames = 0;
    }
}

/// Writes planar `frames` of `res²` as a [`PngSequence`] into `folder`, named by `names`.
/// `progress(files_done)` is called after each file; returning `false` cancels. On an error or
/// a cancel nothing is published, so a folder never holds half a sequence, and an earlier one
/// is left whole. Returns the paths written.
///
/// # Errors
/// The folder or a file cannot be written, encoding fails, or [`PixelsError::Cancelled`].
pub fn write_sequence(
    folder: &Path,
    names: &SequenceNames,
    frames: &[Vec<f32>],
    res: usize,
    progress: &mut dyn FnMut(usize) -> bool,
) -> Result<Vec<PathBuf>, PixelsError> {
    write_sequence_sized(folder, names, frames, (res, res), progress)
}

/// [`write_sequence`] of `(h, w)` frames.
///
/// # Errors
/// As [`write_sequence`].
pub fn write_sequence_sized(
    folder: &Path,
    names: &SequenceNames,
    frames: &[Vec<f32>],
    size: (usize, usize),
    progress: &mut dyn FnMut(usize) -> bool,
) -> Result<Vec<PathBuf>, PixelsError> {
    let mut seq = PngSequence::new(folder, names.clone(), size);
    for (i, frame) in frames.iter().enumerate() {
        seq.emit(PlanarRef::new(frame, 3, size.0, size.1))?;
        if !progress(i + 1) {
            return Err(PixelsError::Cancelled);
        }
    }
    seq.publish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_naming_rule_serves_the_cli_and_export() {
        assert_eq!(SequenceNames::numbered("f", 3).names(3), vec!["f_0001.png", "f_0002.png", "f_0003.png"]);
        assert_eq!(SequenceNames::numbered("f", 12345).name(0), "f_00001.png");
        let s = SequenceNames { prefix: "walk_".into(), padding: 3, start: 98 };
        assert_eq!(s.names(4), vec!["walk_098.png", "walk_099.png", "walk_100.png", "walk_101.png"]);
        let s = SequenceNames { prefix: "f".into(), padding: 1, start: 9 };
        assert_eq!(s.names(2), vec!["f9.png", "f10.png"]);
    }

    #[test]
    fn conversions_round_trip_and_agree() {
        let px: Vec<u8> = (0..4 * 4 * 3).map(|i| (i * 5) as u8).collect();
        let p = planar(&px, 4);
        assert_eq!(to_image(&p, 4).into_raw(), px);
        assert_eq!(Rgba::from_planar(&p, 4), Rgba::from_rgb(&px, 4, 4));
        // Out-of-range values clamp.
        let rgba = Rgba::from_planar(&[-1.0, 2.0, 0.5], 1);
        assert_eq!(rgba.pixels, vec![0, 255, 128, 255]);
    }

    #[test]
    fn png_bytes_decode_to_the_same_pixels() {
        let px: Vec<u8> = (0..4 * 4 * 3).map(|i| (i * 7) as u8).collect();
        let bytes = planar_png(&planar(&px, 4), 4).unwrap();
        let back = image::load_from_memory(&bytes).unwrap().to_rgb8();
        assert_eq!(back.into_raw(), px);
        assert!(encode_png(&px[1..], 4, 4, image::ExtendedColorType::Rgb8).is_err());
    }

    #[test]
    fn a_cancelled_sequence_leaves_no_files() {
        let dir = tempfile::tempdir().unwrap();
        let frames = vec![vec![0.5f32; 3 * 4 * 4]; 5];
        let names = SequenceNames::numbered("f", 5);
        let mut seen = 0;
        let err = write_sequence(dir.path(), &names, &frames, 4, &mut |n| {
            seen = n;
            n < 3
        })
        .unwrap_err();
        assert!(matches!(err, PixelsError::Cancelled));
        assert_eq!(seen, 3);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let files = write_sequence(dir.path(), &names, &frames, 4, &mut |_| true).unwrap();
        assert_eq!(files.len(), 5);
        let img = image::open(&files[0]).unwrap().to_rgb8();
        assert_eq!((img.width(), img.get_pixel(1, 1)[0]), (4, 128));
    }

    /// A frame carries its size, and a sequence takes only frames of its own: the same pixels
    /// as 6 × 4 for a 4 × 6 sequence, or with a fourth channel, are refused, nothing written.
    #[test]
    fn a_sequence_refuses_a_frame_of_another_size() {
        let dir = tempfile::tempdir().unwrap();
        let data = vec![0.5f32; 3 * 4 * 6];
        let mut seq = PngSequence::new(dir.path(), SequenceNames::numbered("f", 2), (4, 6));
        let err = seq.emit(PlanarRef::new(&data, 3, 6, 4)).unwrap_err();
        assert!(matches!(err, PixelsError::Size { got: (3, 6, 4), want: (3, 4, 6) }), "{err}");
        assert!(seq.emit(PlanarRef::new(&data, 4, 3, 6)).is_err());
        assert_eq!(seq.frames(), 0);
        seq.emit(PlanarRef::new(&data, 3, 4, 6)).unwrap();
        assert_eq!(seq.publish().unwrap().len(), 1);
    }
}
