//! Interpolation between keyframes (paper §3.2): keyframes are embedded in Z, a straight
//! line z(t) = (1 − t)·z_A + t·z_B gives the fields x(t), and each in-between is the
//! t-weighted blend of both keyframes warped onto it:
//! f(t) = (1 − t)·D(f_A, x(t) − x_A) + t·D(f_B, x(t) − x_B).
//!
//! In-between k of N stands at t = k/(N + 1). [`interpolate`] is the straight line;
//! [`interpolate_codes`] takes any path (the points z and weights t come from `crate::path`).
//! Everything here is inference: plain CPU loops around the decoder's forward pass.

use std::path::{Path, PathBuf};

use image::RgbImage;

use crate::gpu::Backend;
use crate::model::{Model, ModelError};

/// A keyframe: a frame of the training source, or a picture to project with the PCA.
#[derive(Debug, Clone, PartialEq)]
pub enum Keyframe {
    /// A source frame number (file-name number for folders, 0-based index for videos).
    Frame(u32),
    /// An image file.
    Image(PathBuf),
}

impl std::str::FromStr for Keyframe {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.parse::<u32>() {
            Ok(n) => Ok(Self::Frame(n)),
            Err(_) if Path::new(s).extension().is_some() => Ok(Self::Image(PathBuf::from(s))),
            Err(_) => Err(format!("`{s}` is neither a frame number nor an image file name")),
        }
    }
}

/// A keyframe ready to interpolate: its pixels (u8 RGB, model resolution) and its code.
#[derive(Debug, Clone)]
pub struct Key {
    pub pixels: Vec<u8>,
    pub code: Vec<f32>,
}

/// u8 interleaved RGB `res × res` → planar f32 in [0, 1].
pub fn planar(pixels: &[u8], res: usize) -> Vec<f32> {
    let hw = res * res;
    let mut out = vec![0f32; 3 * hw];
    for (p, rgb) in pixels.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * hw + p] = f32::from(rgb[c]) / 255.0;
        }
    }
    out
}

/// Planar f32 in [0, 1] → an RGB image.
pub fn to_image(planar: &[f32], res: usize) -> RgbImage {
    let hw = res * res;
    RgbImage::from_fn(res as u32, res as u32, |x, y| {
        let p = y as usize * res + x as usize;
        image::Rgb([0, 1, 2].map(|c| (planar[c * hw + p].clamp(0.0, 1.0) * 255.0).round() as u8))
    })
}

/// The times of N in-betweens, optionally with both keys: k/(N + 1).
pub fn times(n: usize, include_keys: bool) -> Vec<f32> {
    let ks: Box<dyn Iterator<Item = usize>> = if include_keys { Box::new(0..=n + 1) } else { Box::new(1..=n) };
    ks.map(|k| k as f32 / (n + 1) as f32).collect()
}

/// Frames between keys `a` and `b` at times `ts` on the straight line (planar f32, model
/// resolution).
pub fn interpolate(model: &Model, a: &Key, b: &Key, ts: &[f32]) -> Result<Vec<Vec<f32>>, ModelError> {
    let mut codes = Vec::with_capacity(ts.len() * model.k());
    for &t in ts {
        codes.extend(a.code.iter().zip(&b.code).map(|(&za, &zb)| (1.0 - t) * za + t * zb));
    }
    interpolate_codes(model, a, b, &codes, ts)
}

/// Codes decoded per forward pass, so a long segment does not hold every field at once.
const DECODE_BATCH: usize = 32;

/// Frames between keys `a` and `b` at arbitrary path points: `codes` (one |Z| row per frame,
/// row-major) with blend weights `ts`: frame i = (1 − tᵢ)·D(f_A, x(zᵢ) − x_A) + tᵢ·D(f_B,
/// x(zᵢ) − x_B). A weight of exactly 0 or 1 gives that key's own pixels.
pub fn interpolate_codes(model: &Model, a: &Key, b: &Key, codes: &[f32], ts: &[f32]) -> Result<Vec<Vec<f32>>, ModelError> {
    interpolate_codes_on(model, a, b, codes, ts, &Backend::Cpu)
}

/// [`interpolate_codes`] with the warps on `backend` (the GPU when there is one).
pub fn interpolate_codes_on(
    model: &Model,
    a: &Key,
    b: &Key,
    codes: &[f32],
    ts: &[f32],
    backend: &Backend,
) -> Result<Vec<Vec<f32>>, ModelError> {
    let res = model.meta.res();
    let k = model.k();
    if codes.len() != ts.len() * k || a.code.len() != k || b.code.len() != k {
        return Err(ModelError::Data(format!("interpolation: {} codes of |Z| = {k} for {} weights", codes.len() / k.max(1), ts.len())));
    }
    let fsize = 2 * res * res;
    let keys: Vec<f32> = a.code.iter().chain(&b.code).copied().collect();
    let key_fields: Vec<f32> = model.fields(&keys)?.flatten_all()?.to_vec1()?;
    let (xa, xb) = (&key_fields[..fsize], &key_fields[fsize..2 * fsize]);
    let (fa, fb) = (planar(&a.pixels, res), planar(&b.pixels, res));
    let mut out = Vec::with_capacity(ts.len());
    for (chunk, tchunk) in codes.chunks(DECODE_BATCH * k.max(1)).zip(ts.chunks(DECODE_BATCH)) {
        let fields: Vec<f32> = model.fields(chunk)?.flatten_all()?.to_vec1()?;
        for (i, &t) in tchunk.iter().enumerate() {
            if t == 0.0 || t == 1.0 {
                out.push(if t == 0.0 { fa.clone() } else { fb.clone() });
                continue;
            }
            let xt = &fields[i * fsize..(i + 1) * fsize];
            let ua: Vec<f32> = xt.iter().zip(xa).map(|(p, q)| p - q).collect();
            let ub: Vec<f32> = xt.iter().zip(xb).map(|(p, q)| p - q).collect();
            let gpu_err = |e: crate::gpu::GpuError| ModelError::Data(format!("GPU warp: {e}"));
            let wa = backend.warp(&fa, 3, (res, res), &ua, (res, res)).map_err(gpu_err)?;
            let wb = backend.warp(&fb, 3, (res, res), &ub, (res, res)).map_err(gpu_err)?;
            out.push(wa.iter().zip(&wb).map(|(p, q)| (1.0 - t) * p + t * q).collect());
        }
    }
    Ok(out)
}

/// File names for `count` frames: `<prefix>_0001.png`…, at least 4 digits.
pub fn frame_names(prefix: &str, count: usize) -> Vec<String> {
    let digits = count.to_string().len().max(4);
    (1..=count).map(|i| format!("{prefix}_{i:0digits$}.png")).collect()
}

/// Writes `frames` as PNGs into `dir`, each atomically; on any error the files written so far
/// are removed again. Returns the paths written.
pub fn write_frames(dir: &Path, prefix: &str, frames: &[Vec<f32>], res: usize) -> Result<Vec<PathBuf>, ModelError> {
    std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    let mut written = Vec::new();
    for (name, frame) in frame_names(prefix, frames.len()).iter().zip(frames) {
        let path = dir.join(name);
        let result = encode_png(&to_image(frame, res)).and_then(|bytes| crate::model::file::write_atomic(&path, &bytes));
        if let Err(e) = result {
            for p in &written {
                let _ = std::fs::remove_file(p);
            }
            return Err(e);
        }
        written.push(path);
    }
    Ok(written)
}

/// An RGB image as PNG bytes.
pub(crate) fn encode_png(img: &RgbImage) -> Result<Vec<u8>, ModelError> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| ModelError::Data(format!("PNG encoding: {e}")))?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_have_at_least_four_digits_and_grow() {
        assert_eq!(frame_names("f", 3), vec!["f_0001.png", "f_0002.png", "f_0003.png"]);
        assert_eq!(frame_names("f", 12345)[0], "f_00001.png");
        assert_eq!(times(3, false), vec![0.25, 0.5, 0.75]);
        assert_eq!(times(1, true), vec![0.0, 0.5, 1.0]);
    }

    #[test]
    fn planar_round_trips() {
        let px: Vec<u8> = (0..4 * 4 * 3).map(|i| (i * 5) as u8).collect();
        let img = to_image(&planar(&px, 4), 4);
        assert_eq!(img.into_raw(), px);
    }

    #[test]
    fn keyframe_parsing() {
        assert_eq!("12".parse::<Keyframe>(), Ok(Keyframe::Frame(12)));
        assert_eq!("a/b.png".parse::<Keyframe>(), Ok(Keyframe::Image("a/b.png".into())));
        assert!("abc".parse::<Keyframe>().is_err());
    }
}
