//! Four-tap (4 × 4) resampling for inference: bicubic Catmull–Rom and cubic B-spline
//! interpolation, sharper than the bilinear warp at fractional offsets, with the same field
//! convention as [`warp_cpu`](super::warp_cpu).

use super::warp::plane_rows;
use super::{Planar, PlanarRef};

/// Catmull–Rom weights of the four taps around a sample at fraction `s` ∈ [0, 1).
#[inline(always)]
fn catmull_rom(s: f32) -> [f32; 4] {
    let (s2, s3) = (s * s, s * s * s);
    [-0.5 * s3 + s2 - 0.5 * s, 1.5 * s3 - 2.5 * s2 + 1.0, -1.5 * s3 + 2.0 * s2 + 0.5 * s, 0.5 * s3 - 0.5 * s2]
}

/// [`warp_cpu`](super::warp_cpu) with bicubic (Catmull–Rom) sampling, edge-clamped: sharper than bilinear at
/// fractional offsets (bilinear sampling low-passes by up to a half-pixel box), exact at
/// integer offsets and on linear ramps. Inference only (the training loss keeps bilinear).
pub fn warp_bicubic_cpu(image: PlanarRef<'_>, field: &[f32]) -> Planar {
    assert_eq!(field.len(), 2 * image.hw(), "warp_bicubic_cpu: field size");
    let clamp = |k: isize, n: usize| k.clamp(0, n as isize - 1) as usize;
    sample_4x4(image, field, catmull_rom, clamp)
}

/// Samples the planes `(c, h, w)` at p + field(p) (clamped into the frame) with a separable
/// four-tap kernel: `weights(s)` for the fraction s, `tap(k, n)` maps a tap index that may lie
/// outside 0..n into it (the border rule).
fn sample_4x4(
    planes: PlanarRef<'_>,
    field: &[f32],
    weights: impl Fn(f32) -> [f32; 4] + Sync,
    tap: impl Fn(isize, usize) -> usize + Sync,
) -> Planar {
    use rayon::prelude::*;
    let (c, h, w) = (planes.c(), planes.h(), planes.w());
    let planes = planes.data();
    let hw = h * w;
    let mut out = Planar::zeros(c, h, w);
    if hw == 0 || c == 0 {
        return out;
    }
    // One image row per task, every channel: the taps and weights of a pixel are computed
    // once for all its channels, and the row of each plane written in place.
    let mut rows = plane_rows(out.data_mut(), c, h, w);
    rows.par_iter_mut().enumerate().for_each(|(i, dst)| {
        crate::simd::wide(
            #[inline(always)]
            || sample_row(planes, (h, w), field, &weights, &tap, i, dst),
        );
    });
    out
}

/// Row `i` of [`sample_4x4`]'s output, every channel, into `dst`.
#[inline(always)]
fn sample_row(
    planes: &[f32],
    (h, w): (usize, usize),
    field: &[f32],
    weights: &impl Fn(f32) -> [f32; 4],
    tap: &impl Fn(isize, usize) -> usize,
    i: usize,
    dst: &mut [&mut [f32]],
) {
    let hw = h * w;
    for j in 0..w {
        let p = i * w + j;
        let px = (j as f32 + field[p]).clamp(0.0, (w - 1) as f32);
        let py = (i as f32 + field[hw + p]).clamp(0.0, (h - 1) as f32);
        // Both are ≥ 0, so truncation is the floor (and much cheaper than libm's).
        let (x0, y0) = (crate::simd::floor_index(px), crate::simd::floor_index(py));
        let (wx, wy) = (weights(px - x0 as f32), weights(py - y0 as f32));
        if x0 >= 1 && x0 + 2 < w && y0 >= 1 && y0 + 2 < h {
            // All 16 taps inside: four runs of four neighbours, the four columns weighted
            // down the rows side by side (one vector of four), then across.
            let at = (y0 - 1) * w + x0 - 1;
            for (ch, row) in dst.iter_mut().enumerate() {
                let s = &planes[ch * hw + at..ch * hw + at + 3 * w + 4];
                let mut cols = [0f32; 4];
                for (ky, &wy) in wy.iter().enumerate() {
                    let r: &[f32; 4] = s[ky * w..ky * w + 4].try_into().unwrap_or(&[0.0; 4]);
                    for (col, &v) in cols.iter_mut().zip(r) {
                        *col += wy * v;
                    }
                }
                row[j] = wx[0] * cols[0] + wx[1] * cols[1] + wx[2] * cols[2] + wx[3] * cols[3];
            }
        } else {
            let xs = [-1, 0, 1, 2].map(|k| tap(x0 as isize + k, w));
            let ys = [-1, 0, 1, 2].map(|k| tap(y0 as isize + k, h));
            for (ch, row) in dst.iter_mut().enumerate() {
                let s = &planes[ch * hw..(ch + 1) * hw];
                let mut cols = [0f32; 4];
                for (ky, &y) in ys.iter().enumerate() {
                    let r = &s[y * w..(y + 1) * w];
                    for (col, &x) in cols.iter_mut().zip(&xs) {
                        *col += wy[ky] * r[x];
                    }
                }
                row[j] = wx[0] * cols[0] + wx[1] * cols[1] + wx[2] * cols[2] + wx[3] * cols[3];
            }
        }
    }
}

/// The pole of the cubic B-spline's interpolation prefilter, √3 − 2.
const BSPLINE_POLE: f32 = -0.267_949_2;

/// Cubic B-spline interpolation coefficients of `line` in place (Unser's recursive prefilter,
/// mirror boundaries): sampling them with B-spline weights gives back `line` at the integer
/// positions exactly.
fn bspline_prefilter(line: &mut [f32]) {
    let n = line.len();
    if n < 2 {
        return;
    }
    let z = BSPLINE_POLE;
    // Gain (1 − z)(1 − 1/z) = 6.
    line.iter_mut().for_each(|v| *v *= 6.0);
    // Causal initial value: Σ zᵏ s[k] over the mirrored line, truncated where zᵏ < 1e-7.
    let horizon = n.min(13);
    let (mut sum, mut zk) = (line[0], z);
    for &v in &line[1..horizon] {
        sum += zk * v;
        zk *= z;
    }
    line[0] = sum;
    for k in 1..n {
        line[k] += z * line[k - 1];
    }
    line[n - 1] = (z / (z * z - 1.0)) * (line[n - 1] + z * line[n - 2]);
    for k in (0..n - 1).rev() {
        line[k] = z * (line[k + 1] - line[k]);
    }
}

/// Cubic B-spline weights of the four taps around a sample at fraction `s` ∈ [0, 1).
#[inline(always)]
fn bspline(s: f32) -> [f32; 4] {
    let (s2, s3) = (s * s, s * s * s);
    let t = 1.0 - s;
    [t * t * t / 6.0, (4.0 - 6.0 * s2 + 3.0 * s3) / 6.0, (1.0 + 3.0 * s + 3.0 * s2 - 3.0 * s3) / 6.0, s3 / 6.0]
}

/// [`warp_cpu`](super::warp_cpu) with cubic B-spline *interpolation* (prefiltered coefficients, mirror
/// boundaries): exact at integer offsets like Catmull–Rom but with a much flatter frequency
/// response, so a subpixel shift keeps nearly all of the image's fine detail. Inference only.
pub fn warp_bspline_cpu(image: PlanarRef<'_>, field: &[f32]) -> Planar {
    Bspline::new(image).warp(field)
}

/// An image's cubic B-spline interpolation coefficients, prefiltered once, for warping the
/// same image by many fields ([`warp_bspline_cpu`] is one `new` and one `warp`).
#[derive(Debug, Clone)]
pub struct Bspline {
    coeffs: Planar,
}

impl Bspline {
    /// The coefficients of a planar `c × h × w` image.
    pub fn new(image: PlanarRef<'_>) -> Self {
        let (c, h, w) = (image.c(), image.h(), image.w());
        let hw = h * w;
        let mut planes = image.to_planar();
        let coeffs = planes.data_mut();
        let mut column = vec![0f32; h];
        for ch in 0..c {
            let plane = &mut coeffs[ch * hw..(ch + 1) * hw];
            plane.chunks_exact_mut(w).for_each(bspline_prefilter);
            for x in 0..w {
                (0..h).for_each(|y| column[y] = plane[y * w + x]);
                bspline_prefilter(&mut column);
                (0..h).for_each(|y| plane[y * w + x] = column[y]);
            }
        }
        Self { coeffs: planes }
    }

    /// The image warped by `field` (`2 × h × w`, as [`warp_cpu`](super::warp_cpu)).
    pub fn warp(&self, field: &[f32]) -> Planar {
        assert_eq!(field.len(), 2 * self.coeffs.hw(), "warp_bspline_cpu: field size");
        // Mirror a tap index into 0..n (…, 1, 0, 1, …, n − 2, n − 1, n − 2, …).
        let mirror = |k: isize, n: usize| -> usize {
            let n = n as isize;
            let k = if k < 0 { -k } else { k };
            (if k >= n { 2 * (n - 1) - k } else { k }).clamp(0, n - 1) as usize
        };
        sample_4x4(self.coeffs.view(), field, bspline, mirror)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image_buf::warp_cpu;

    #[test]
    fn bspline_interpolates_the_pixels_reproduces_cubics_and_is_sharper_than_catmull_rom() {
        let (c, h, w) = (2, 9, 20);
        let img = ramp(c, h, w);
        // Zero field: the pixels themselves, everywhere including the borders.
        let still = warp_bspline_cpu(PlanarRef::new(&img, c, h, w), &vec![0.0; 2 * h * w]);
        for (a, b) in still.iter().zip(&img) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        // A cubic in x is reproduced at a fractional offset, away from the borders.
        let cubic = |x: f32| 0.001 * x * x * x - 0.02 * x * x + 0.1 * x;
        let poly: Vec<f32> = (0..h * w).map(|p| cubic((p % w) as f32)).collect();
        let off: Vec<f32> = [vec![0.37f32; h * w], vec![0.0; h * w]].concat();
        let out = warp_bspline_cpu(PlanarRef::new(&poly, 1, h, w), &off);
        for i in 0..h {
            for j in 6..w - 7 {
                assert!(
                    (out[i * w + j] - cubic(j as f32 + 0.37)).abs() < 2e-3,
                    "x = {j}: {} vs {}",
                    out[i * w + j],
                    cubic(j as f32 + 0.37)
                );
            }
        }
        // A one-pixel stripe half a pixel off: more of its peak survives than with Catmull–Rom.
        assert!(stripe_peak_half_off(h, w, warp_bspline_cpu) > stripe_peak_half_off(h, w, warp_bicubic_cpu) + 0.02);
    }

    #[test]
    fn bicubic_is_exact_at_integer_offsets_and_on_ramps_and_sharper_than_bilinear() {
        let (c, h, w) = (2, 9, 11);
        let img = ramp(c, h, w);
        // Integer offsets (inside the frame): both samplers return the shifted pixels.
        let shift: Vec<f32> = [vec![2.0f32; h * w], vec![-1.0; h * w]].concat();
        let (cubic, linear) = (warp_bicubic_cpu(PlanarRef::new(&img, c, h, w), &shift), warp_cpu(PlanarRef::new(&img, c, h, w), &shift));
        for i in 1..h {
            for j in 0..w - 2 {
                for ch in 0..c {
                    let p = ch * h * w + i * w + j;
                    assert!((cubic[p] - linear[p]).abs() < 1e-6 && (cubic[p] - img[ch * h * w + (i - 1) * w + j + 2]).abs() < 1e-6);
                }
            }
        }
        // A linear ramp in x is reproduced exactly at a fractional offset, away from the edges.
        let lin: Vec<f32> = (0..h * w).map(|p| (p % w) as f32 * 0.1).collect();
        let half: Vec<f32> = [vec![0.3f32; h * w], vec![0.0; h * w]].concat();
        let out = warp_bicubic_cpu(PlanarRef::new(&lin, 1, h, w), &half);
        for i in 0..h {
            for j in 1..w - 3 {
                assert!((out[i * w + j] - (j as f32 + 0.3) * 0.1).abs() < 1e-5);
            }
        }
        // A one-pixel stripe sampled half a pixel off: bilinear halves its peak, bicubic less.
        assert!(stripe_peak_half_off(h, w, warp_bicubic_cpu) > stripe_peak_half_off(h, w, warp_cpu) + 0.05);
    }

    /// A CPU warp: (image, displacement) → the warped image.
    type Sampler = fn(PlanarRef<'_>, &[f32]) -> Planar;

    /// What is left of the peak of a one-pixel stripe (1 at x = 5, 0 elsewhere) when `sample`
    /// reads the `h × w` image half a pixel to the right.
    fn stripe_peak_half_off(h: usize, w: usize, sample: Sampler) -> f32 {
        let stripe: Vec<f32> = (0..h * w).map(|p| if p % w == 5 { 1.0 } else { 0.0 }).collect();
        let half: Vec<f32> = [vec![0.5f32; h * w], vec![0.0; h * w]].concat();
        sample(PlanarRef::new(&stripe, 1, h, w), &half).iter().copied().fold(0.0, f32::max)
    }

    fn ramp(c: usize, h: usize, w: usize) -> Vec<f32> {
        (0..c * h * w).map(|k| ((k * 37 % 101) as f32) / 101.0).collect()
    }
}
