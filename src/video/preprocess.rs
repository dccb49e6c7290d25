//! Crop (a square, or any rectangle) and resample to the model resolution (a rectangle is
//! resampled to the model's square, each axis by its own factor) or to an output size.
//!
//! Downscaling averages exact pixel areas (each output pixel is the
//! area-weighted mean of the source pixels it covers), which is what keeps
//! thin features and avoids the aliasing of point sampling; upscaling is
//! bilinear. Both are separable: a horizontal pass into a small f32 row buffer
//! of the cropped region, then a vertical pass straight to u8. Only one frame
//! is ever held as f32.

use serde::{Deserialize, Serialize};

use super::error::VideoError;

/// Which part of the source frame to keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Crop {
    /// The largest centred square.
    Center,
    /// The square at (`x`, `y`) with side `size`, grown by `margin` on every
    /// side, then shrunk/shifted to fit inside the image (it stays square).
    Box {
        /// Left edge of the square, source pixels.
        x: u32,
        /// Top edge of the square, source pixels.
        y: u32,
        /// Side of the square, source pixels.
        size: u32,
        /// Extra pixels on every side.
        margin: u32,
    },
    /// The rectangle at (`x`, `y`) of `w` × `h` source pixels, shrunk to the image where it is
    /// larger and slid inside it.
    /// The model sees it resampled to its square; output at the source's size keeps its shape.
    Rect { x: u32, y: u32, w: u32, h: u32 },
}

/// How frames are turned into model input. Stored in the model file's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preprocess {
    /// Square to keep.
    pub crop: Crop,
    /// Output side in pixels: 128 or 256.
    pub res: u32,
    /// First and last source frame number to use (inclusive).
    pub range: Option<(u32, u32)>,
    /// Keep every `stride`-th frame (1 = all).
    pub stride: u32,
}

impl Default for Preprocess {
    fn default() -> Self {
        Self { crop: Crop::Center, res: 128, range: None, stride: 1 }
    }
}

/// Resolutions the model supports.
pub const SUPPORTED_RES: [u32; 2] = [128, 256];

impl Preprocess {
    /// Checks the settings that do not depend on the clip.
    pub fn validate(&self) -> Result<(), VideoError> {
        if !SUPPORTED_RES.contains(&self.res) {
            return Err(VideoError::InvalidPreprocess(format!("resolution {} is not supported; use 128 or 256", self.res)));
        }
        if self.stride == 0 {
            return Err(VideoError::InvalidPreprocess("stride must be at least 1".into()));
        }
        if let Some((a, b)) = self.range {
            if a > b {
                return Err(VideoError::InvalidPreprocess(format!("frame range {a}..={b} is empty: the first frame comes after the last")));
            }
        }
        if let Crop::Box { size: 0, margin: 0, .. } = self.crop {
            return Err(VideoError::InvalidPreprocess("crop box has size 0".into()));
        }
        if let Crop::Rect { w: 0, .. } | Crop::Rect { h: 0, .. } = self.crop {
            return Err(VideoError::InvalidPreprocess("crop rectangle has no area".into()));
        }
        Ok(())
    }
}

/// The rectangle `(x0, y0, width, height)` that `crop` selects in a `w`×`h` image (a square
/// for [`Crop::Center`] and [`Crop::Box`]).
pub fn crop_area(crop: &Crop, w: u32, h: u32) -> (u32, u32, u32, u32) {
    match *crop {
        // Shrunk to the image where it is larger, then slid inside it, as a box is.
        Crop::Rect { x, y, w: cw, h: ch } => {
            let (cw, ch) = (cw.clamp(1, w.max(1)), ch.clamp(1, h.max(1)));
            (x.min(w.saturating_sub(cw)), y.min(h.saturating_sub(ch)), cw, ch)
        }
        _ => {
            let (x0, y0, side) = crop_rect(crop, w, h);
            (x0, y0, side, side)
        }
    }
}

/// The square `(x0, y0, side)` that `crop` selects in a `w`×`h` image; for a [`Crop::Rect`],
/// the square of its shorter side at its corner (use [`crop_area`] for the rectangle).
pub fn crop_rect(crop: &Crop, w: u32, h: u32) -> (u32, u32, u32) {
    let max_side = w.min(h).max(1);
    match *crop {
        Crop::Rect { .. } => {
            let (x0, y0, cw, ch) = crop_area(crop, w, h);
            (x0, y0, cw.min(ch))
        }
        Crop::Center => (w.saturating_sub(max_side) / 2, h.saturating_sub(max_side) / 2, max_side),
        Crop::Box { x, y, size, margin } => {
            let side = i64::from(size) + 2 * i64::from(margin);
            let side = side.clamp(1, i64::from(max_side));
            let shift = (side - i64::from(size)) / 2;
            // Keep the box centred on the requested square while growing it.
            let x0 = (i64::from(x) - shift).clamp(0, i64::from(w) - side);
            let y0 = (i64::from(y) - shift).clamp(0, i64::from(h) - side);
            (x0 as u32, y0 as u32, side as u32)
        }
    }
}

/// For each output pixel along one axis: the (source index, weight) taps.
/// Area averaging when `src >= dst`, bilinear otherwise. Weights sum to 1.
pub fn axis_weights(src: u32, dst: u32) -> Vec<Vec<(usize, f32)>> {
    let (src_f, dst_f) = (f64::from(src), f64::from(dst));
    let scale = src_f / dst_f;
    (0..dst)
        .map(|i| {
            let i = f64::from(i);
            if src >= dst {
                let (a, b) = (i * scale, (i + 1.0) * scale);
                let mut taps = Vec::new();
                let mut j = a.floor() as usize;
                while (j as f64) < b && j < src as usize {
                    let overlap = b.min(j as f64 + 1.0) - a.max(j as f64);
                    if overlap > 1e-9 {
                        taps.push((j, (overlap / scale) as f32));
                    }
                    j += 1;
                }
                taps
            } else {
                let c = ((i + 0.5) * scale - 0.5).clamp(0.0, src_f - 1.0);
                let j0 = c.floor() as usize;
                let j1 = (j0 + 1).min(src as usize - 1);
                let t = (c - j0 as f64) as f32;
                if j1 == j0 || t == 0.0 {
                    vec![(j0, 1.0)]
                } else {
                    vec![(j0, 1.0 - t), (j1, t)]
                }
            }
        })
        .collect()
}

/// Crops `img` as `pre.crop` says and resamples it to `pre.res`², RGB u8,
/// row-major (`res*res*3` bytes).
pub fn preprocess_image(img: &image::RgbImage, pre: &Preprocess) -> Vec<u8> {
    crop_resampled(img, &pre.crop, (pre.res, pre.res))
}

/// Crops `img` as `crop` says and resamples it to `(width, height)` (the model's square, or an
/// output size), RGB u8, row-major.
pub fn crop_resampled(img: &image::RgbImage, crop: &Crop, (ow, oh): (u32, u32)) -> Vec<u8> {
    let (ow, oh) = (ow.max(1), oh.max(1));
    let (x0, y0, cw, ch) = crop_area(crop, img.width(), img.height());
    let mut out = vec![0u8; ow as usize * oh as usize * 3];
    if img.width() == 0 || img.height() == 0 {
        return out;
    }
    let wx = axis_weights(cw, ow);
    let wy = axis_weights(ch, oh);
    let src = img.as_raw();
    let stride = img.width() as usize * 3;
    let (x0, y0) = (x0 as usize, y0 as usize);
    // Horizontal pass over the rows of the crop: ch rows x ow columns.
    let mut tmp = vec![0f32; ch as usize * ow as usize * 3];
    for r in 0..ch as usize {
        let row = &src[(y0 + r) * stride..(y0 + r + 1) * stride];
        let dst = &mut tmp[r * ow as usize * 3..(r + 1) * ow as usize * 3];
        for (ox, taps) in wx.iter().enumerate() {
            let mut acc = [0f32; 3];
            for &(j, w) in taps {
                let p = (x0 + j) * 3;
                acc[0] += w * f32::from(row[p]);
                acc[1] += w * f32::from(row[p + 1]);
                acc[2] += w * f32::from(row[p + 2]);
            }
            dst[ox * 3..ox * 3 + 3].copy_from_slice(&acc);
        }
    }
    // Vertical pass.
    let row_len = ow as usize * 3;
    let mut acc = vec![0f32; row_len];
    for (oy, taps) in wy.iter().enumerate() {
        acc.iter_mut().for_each(|a| *a = 0.0);
        for &(j, w) in taps {
            let row = &tmp[j * row_len..(j + 1) * row_len];
            for (a, &v) in acc.iter_mut().zip(row) {
                *a += w * v;
            }
        }
        for (o, &a) in out[oy * row_len..(oy + 1) * row_len].iter_mut().zip(&acc) {
            *o = a.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_rects() {
        assert_eq!(crop_rect(&Crop::Center, 400, 300), (50, 0, 300));
        assert_eq!(crop_rect(&Crop::Center, 30, 50), (0, 10, 30));
        let b = |x, y, size, margin| Crop::Box { x, y, size, margin };
        assert_eq!(crop_rect(&b(100, 50, 100, 10), 400, 300), (90, 40, 120));
        // Pushed back inside at the edges, still square.
        assert_eq!(crop_rect(&b(0, 0, 100, 10), 400, 300), (0, 0, 120));
        assert_eq!(crop_rect(&b(350, 250, 100, 0), 400, 300), (300, 200, 100));
        // Too big: clamped to the short side.
        assert_eq!(crop_rect(&b(10, 10, 500, 20), 400, 300), (100, 0, 300));
    }

    #[test]
    fn weights_sum_to_one() {
        for (s, d) in [(300, 128), (128, 128), (100, 256), (7, 3), (1, 4)] {
            for taps in axis_weights(s, d) {
                let sum: f32 = taps.iter().map(|t| t.1).sum();
                assert!((sum - 1.0).abs() < 1e-5, "{s}->{d}: {sum}");
            }
        }
    }

    #[test]
    fn validation() {
        assert!(Preprocess::default().validate().is_ok());
        let bad = Preprocess { res: 100, ..Default::default() };
        assert!(matches!(bad.validate(), Err(VideoError::InvalidPreprocess(_))));
        let bad = Preprocess { stride: 0, ..Default::default() };
        assert!(bad.validate().is_err());
        let bad = Preprocess { range: Some((5, 2)), ..Default::default() };
        assert!(bad.validate().is_err());
    }
}
