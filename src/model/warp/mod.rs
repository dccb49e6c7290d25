//! The bilinear warp D(f, u) (paper §3.1).
//!
//! Convention: a field `u` has two channels, `u[0]` = horizontal and `u[1]` = vertical
//! offsets in pixels, and `D(f, u)(p) = f(p + u(p))`: every output pixel *samples* the source
//! at its own position plus the offset (a backward warp). Sample positions are clamped to the
//! image, so borders repeat. With this convention the model learns fields such that
//! `D(f_i, x(z_{i+1}) − x(z_i)) ≈ f_{i+1}`; a shape that moves by `+d` between two frames is
//! explained by the offset `−d` at its new position.
//!
//! Two implementations share the same arithmetic: [`warp`] from candle ops (differentiable in
//! both the image and the field: `floor` and `gather` have backward passes, and candle has no
//! `grid_sample`), and [`warp_cpu`], a plain loop used for inference and as the reference that
//! the candle and GPU versions are tested against.

use candle_core::{DType, Result, Tensor, D};

/// Differentiable bilinear warp of `image` `(B, C, H, W)` by `field` `(B, 2, H, W)`.
/// Either argument may have batch 1 and is then broadcast over the other's batch.
pub fn warp(image: &Tensor, field: &Tensor) -> Result<Tensor> {
    let (bi, c, h, w) = image.dims4()?;
    let (bf, two, fh, fw) = field.dims4()?;
    if two != 2 || fh != h || fw != w {
        candle_core::bail!("warp: field {:?} does not match image {:?}", field.dims(), image.dims());
    }
    if h < 2 || w < 2 {
        candle_core::bail!("warp: image must be at least 2x2, got {h}x{w}");
    }
    let b = bi.max(bf);
    let dev = image.device();
    let hw = h * w;
    let dt = field.dtype();
    let xs = Tensor::arange(0u32, w as u32, dev)?.to_dtype(dt)?.reshape((1, 1, w))?;
    let ys = Tensor::arange(0u32, h as u32, dev)?.to_dtype(dt)?.reshape((1, h, 1))?;
    let px = field.narrow(1, 0, 1)?.squeeze(1)?.broadcast_add(&xs)?;
    let py = field.narrow(1, 1, 1)?.squeeze(1)?.broadcast_add(&ys)?;
    let px = px.clamp(0f32, (w - 1) as f32)?;
    let py = py.clamp(0f32, (h - 1) as f32)?;
    // Keep x0 <= w-2 so that x0+1 is a valid column; then wx reaches 1 at the right border.
    let x0 = px.floor()?.clamp(0f32, (w - 2) as f32)?.detach();
    let y0 = py.floor()?.clamp(0f32, (h - 2) as f32)?.detach();
    let wx = (&px - &x0)?.reshape((bf, 1, hw))?;
    let wy = (&py - &y0)?.reshape((bf, 1, hw))?;
    let base = ((y0 * w as f64)? + x0)?.reshape((bf, 1, hw))?;
    let flat = image.reshape((bi, c, hw))?;
    let flat = if bi == b { flat } else { flat.broadcast_as((b, c, hw))?.contiguous()? };
    let gather = |offset: f64| -> Result<Tensor> {
        let idx = (&base + offset)?.to_dtype(DType::U32)?;
        let idx = idx.broadcast_as((b, c, hw))?.contiguous()?;
        flat.gather(&idx, D::Minus1)
    };
    let f00 = gather(0.0)?;
    let f01 = gather(1.0)?;
    let f10 = gather(w as f64)?;
    let f11 = gather(w as f64 + 1.0)?;
    // (1 − w)·a + w·b rather than a + w·(b − a): exact at both w = 0 and w = 1.
    let (ux, uy) = (wx.affine(-1.0, 1.0)?, wy.affine(-1.0, 1.0)?);
    let top = (f00.broadcast_mul(&ux)? + f01.broadcast_mul(&wx)?)?;
    let bottom = (f10.broadcast_mul(&ux)? + f11.broadcast_mul(&wx)?)?;
    let out = (top.broadcast_mul(&uy)? + bottom.broadcast_mul(&wy)?)?;
    out.reshape((b, c, h, w))
}

/// CPU reference of [`warp`] for one planar image `c × h × w` and a field `2 × h × w`.
pub fn warp_cpu(image: &[f32], c: usize, h: usize, w: usize, field: &[f32]) -> Vec<f32> {
    use rayon::prelude::*;
    assert_eq!(image.len(), c * h * w, "warp_cpu: image size");
    assert_eq!(field.len(), 2 * h * w, "warp_cpu: field size");
    let hw = h * w;
    let mut out = vec![0f32; c * hw];
    if hw == 0 || c == 0 {
        return out;
    }
    // Image row `i` of every plane: the taps and weights of the row's pixels computed first
    // (a loop that vectorises), then each channel sampled with them.
    let wide = |taps: &mut Taps, i: usize, dst: &mut [&mut [f32]]| {
        crate::simd::wide(
            #[inline(always)]
            || {
                let (fx, fy) = (&field[i * w..(i + 1) * w], &field[hw + i * w..hw + (i + 1) * w]);
                for (j, (((q, wx), wy), (&dx, &dy))) in
                    taps.q.iter_mut().zip(&mut taps.wx).zip(&mut taps.wy).zip(fx.iter().zip(fy)).enumerate()
                {
                    let px = (j as f32 + dx).clamp(0.0, (w - 1) as f32);
                    let py = (i as f32 + dy).clamp(0.0, (h - 1) as f32);
                    // Non-negative after the clamp, so truncation is the floor (and much
                    // cheaper than `floor`, a libm call without SSE4.1); through u32, which
                    // vectorises.
                    let x0 = ((px as u32) as f32).clamp(0.0, (w - 2) as f32);
                    let y0 = ((py as u32) as f32).clamp(0.0, (h - 2) as f32);
                    (*wx, *wy) = (px - x0, py - y0);
                    *q = y0 as u32 * w as u32 + x0 as u32;
                }
                for (ch, row) in dst.iter_mut().enumerate() {
                    let s = &image[ch * hw..(ch + 1) * hw];
                    for (((o, &q), &wx), &wy) in row.iter_mut().zip(&taps.q).zip(&taps.wx).zip(&taps.wy) {
                        let q = q as usize;
                        let (t, b) = (&s[q..q + 2], &s[q + w..q + w + 2]);
                        let top = (1.0 - wx) * t[0] + wx * t[1];
                        let bottom = (1.0 - wx) * b[0] + wx * b[1];
                        *o = (1.0 - wy) * top + wy * bottom;
                    }
                }
            },
        );
    };
    let mut rows = plane_rows(&mut out, c, h, w);
    // Rows are independent: in parallel where there are enough of them to pay for it.
    if c * hw >= 1 << 14 {
        rows.par_iter_mut().enumerate().for_each_init(|| Taps::new(w), |taps, (i, dst)| wide(taps, i, dst));
    } else {
        let mut taps = Taps::new(w);
        rows.iter_mut().enumerate().for_each(|(i, dst)| wide(&mut taps, i, dst));
    }
    out
}

/// One row's bilinear taps: the top-left neighbour's index and the two weights per pixel.
struct Taps {
    q: Vec<u32>,
    wx: Vec<f32>,
    wy: Vec<f32>,
}

impl Taps {
    fn new(w: usize) -> Self {
        Self { q: vec![0; w], wx: vec![0.0; w], wy: vec![0.0; w] }
    }
}

/// The rows of the planes `c × h × w` in `out`, by image row: entry `i` holds row `i` of every
/// plane, channel by channel (so that one task can fill a pixel's channels together).
fn plane_rows(out: &mut [f32], c: usize, h: usize, w: usize) -> Vec<Vec<&mut [f32]>> {
    let mut rows: Vec<Vec<&mut [f32]>> = (0..h).map(|_| Vec::with_capacity(c)).collect();
    for plane in out.chunks_mut(h * w) {
        for (r, row) in rows.iter_mut().zip(plane.chunks_mut(w)) {
            r.push(row);
        }
    }
    rows
}

/// Catmull–Rom weights of the four taps around a sample at fraction `s` ∈ [0, 1).
#[inline(always)]
fn catmull_rom(s: f32) -> [f32; 4] {
    let (s2, s3) = (s * s, s * s * s);
    [-0.5 * s3 + s2 - 0.5 * s, 1.5 * s3 - 2.5 * s2 + 1.0, -1.5 * s3 + 2.0 * s2 + 0.5 * s, 0.5 * s3 - 0.5 * s2]
}

/// [`warp_cpu`] with bicubic (Catmull–Rom) sampling, edge-clamped: sharper than bilinear at
/// fractional offsets (bilinear sampling low-passes by up to a half-pixel box), exact at
/// integer offsets and on linear ramps. Inference only (the training loss keeps bilinear).
pub fn warp_bicubic_cpu(image: &[f32], c: usize, h: usize, w: usize, field: &[f32]) -> Vec<f32> {
    assert_eq!(image.len(), c * h * w, "warp_bicubic_cpu: image size");
    assert_eq!(field.len(), 2 * h * w, "warp_bicubic_cpu: field size");
    let clamp = |k: isize, n: usize| k.clamp(0, n as isize - 1) as usize;
    sample_4x4(image, (c, h, w), field, catmull_rom, clamp)
}

/// Samples the planes `(c, h, w)` at p + field(p) (clamped into the frame) with a separable
/// four-tap kernel: `weights(s)` for the fraction s, `tap(k, n)` maps a tap index that may lie
/// outside 0..n into it (the border rule).
fn sample_4x4(
    planes: &[f32],
    (c, h, w): (usize, usize, usize),
    field: &[f32],
    weights: impl Fn(f32) -> [f32; 4] + Sync,
    tap: impl Fn(isize, usize) -> usize + Sync,
) -> Vec<f32> {
    use rayon::prelude::*;
    let hw = h * w;
    let mut out = vec![0f32; c * hw];
    if hw == 0 || c == 0 {
        return out;
    }
    // One image row per task, every channel: the taps and weights of a pixel are computed
    // once for all its channels, and the row of each plane written in place.
    let mut rows = plane_rows(&mut out, c, h, w);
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
        // Both are ≥ 0, so truncation is the floor (and much cheaper than libm's); through
        // u32, one conversion instruction (to usize it is a saturating sequence of a dozen).
        let (x0, y0) = (px as u32 as usize, py as u32 as usize);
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

/// [`warp_cpu`] with cubic B-spline *interpolation* (prefiltered coefficients, mirror
/// boundaries): exact at integer offsets like Catmull–Rom but with a much flatter frequency
/// response, so a subpixel shift keeps nearly all of the image's fine detail. Inference only.
pub fn warp_bspline_cpu(image: &[f32], c: usize, h: usize, w: usize, field: &[f32]) -> Vec<f32> {
    Bspline::new(image, c, h, w).warp(field)
}

/// An image's cubic B-spline interpolation coefficients, prefiltered once, for warping the
/// same image by many fields ([`warp_bspline_cpu`] is one `new` and one `warp`).
#[derive(Debug, Clone)]
pub struct Bspline {
    coeffs: Vec<f32>,
    shape: (usize, usize, usize),
}

impl Bspline {
    /// The coefficients of a planar `c × h × w` image.
    pub fn new(image: &[f32], c: usize, h: usize, w: usize) -> Self {
        assert_eq!(image.len(), c * h * w, "warp_bspline_cpu: image size");
        let hw = h * w;
        let mut coeffs = image.to_vec();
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
        Self { coeffs, shape: (c, h, w) }
    }

    /// The image warped by `field` (`2 × h × w`, as [`warp_cpu`]).
    pub fn warp(&self, field: &[f32]) -> Vec<f32> {
        let (_, h, w) = self.shape;
        assert_eq!(field.len(), 2 * h * w, "warp_bspline_cpu: field size");
        // Mirror a tap index into 0..n (…, 1, 0, 1, …, n − 2, n − 1, n − 2, …).
        let mirror = |k: isize, n: usize| -> usize {
            let n = n as isize;
            let k = if k < 0 { -k } else { k };
            (if k >= n { 2 * (n - 1) - k } else { k }).clamp(0, n - 1) as usize
        };
        sample_4x4(&self.coeffs, self.shape, field, bspline, mirror)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn bspline_interpolates_the_pixels_reproduces_cubics_and_is_sharper_than_catmull_rom() {
        let (c, h, w) = (2, 9, 20);
        let img = ramp(c, h, w);
        // Zero field: the pixels themselves, everywhere including the borders.
        let still = warp_bspline_cpu(&img, c, h, w, &vec![0.0; 2 * h * w]);
        for (a, b) in still.iter().zip(&img) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        // A cubic in x is reproduced at a fractional offset, away from the borders.
        let cubic = |x: f32| 0.001 * x * x * x - 0.02 * x * x + 0.1 * x;
        let poly: Vec<f32> = (0..h * w).map(|p| cubic((p % w) as f32)).collect();
        let off: Vec<f32> = [vec![0.37f32; h * w], vec![0.0; h * w]].concat();
        let out = warp_bspline_cpu(&poly, 1, h, w, &off);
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
        let mut stripe = vec![0f32; h * w];
        for i in 0..h {
            stripe[i * w + 5] = 1.0;
        }
        let half: Vec<f32> = [vec![0.5f32; h * w], vec![0.0; h * w]].concat();
        let peak = |v: &[f32]| v.iter().copied().fold(0.0, f32::max);
        assert!(peak(&warp_bspline_cpu(&stripe, 1, h, w, &half)) > peak(&warp_bicubic_cpu(&stripe, 1, h, w, &half)) + 0.02);
    }

    #[test]
    fn bicubic_is_exact_at_integer_offsets_and_on_ramps_and_sharper_than_bilinear() {
        let (c, h, w) = (2, 9, 11);
        let img = ramp(c, h, w);
        // Integer offsets (inside the frame): both samplers return the shifted pixels.
        let shift: Vec<f32> = [vec![2.0f32; h * w], vec![-1.0; h * w]].concat();
        let (cubic, linear) = (warp_bicubic_cpu(&img, c, h, w, &shift), warp_cpu(&img, c, h, w, &shift));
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
        let out = warp_bicubic_cpu(&lin, 1, h, w, &half);
        for i in 0..h {
            for j in 1..w - 3 {
                assert!((out[i * w + j] - (j as f32 + 0.3) * 0.1).abs() < 1e-5);
            }
        }
        // A one-pixel stripe sampled half a pixel off: bilinear halves its peak, bicubic less.
        let mut stripe = vec![0f32; h * w];
        for i in 0..h {
            stripe[i * w + 5] = 1.0;
        }
        let off: Vec<f32> = [vec![0.5f32; h * w], vec![0.0; h * w]].concat();
        let peak = |v: &[f32]| v.iter().copied().fold(0.0, f32::max);
        assert!(peak(&warp_bicubic_cpu(&stripe, 1, h, w, &off)) > peak(&warp_cpu(&stripe, 1, h, w, &off)) + 0.05);
    }

    fn ramp(c: usize, h: usize, w: usize) -> Vec<f32> {
        (0..c * h * w).map(|k| ((k * 37 % 101) as f32) / 101.0).collect()
    }

    #[test]
    fn zero_field_is_identity() -> Result<()> {
        let (c, h, w) = (3, 5, 7);
        let img = ramp(c, h, w);
        let t = Tensor::from_vec(img.clone(), (1, c, h, w), &Device::Cpu)?;
        let f = Tensor::zeros((1, 2, h, w), DType::F32, &Device::Cpu)?;
        let out: Vec<f32> = warp(&t, &f)?.flatten_all()?.to_vec1()?;
        assert_eq!(out, img);
        assert_eq!(warp_cpu(&img, c, h, w, &vec![0.0; 2 * h * w]), img);
        Ok(())
    }

    #[test]
    fn integer_shift_moves_pixels_exactly() -> Result<()> {
        let (c, h, w) = (1, 6, 8);
        let img = ramp(c, h, w);
        // Offset (+2, -1): out(i, j) = img(i - 1, j + 2) where inside.
        let mut field = vec![2.0f32; h * w];
        field.extend(vec![-1.0f32; h * w]);
        let t = Tensor::from_vec(img.clone(), (1, c, h, w), &Device::Cpu)?;
        let f = Tensor::from_vec(field.clone(), (1, 2, h, w), &Device::Cpu)?;
        let out: Vec<f32> = warp(&t, &f)?.flatten_all()?.to_vec1()?;
        let cpu = warp_cpu(&img, c, h, w, &field);
        for i in 0..h {
            for j in 0..w {
                let si = (i as i64 - 1).clamp(0, h as i64 - 1) as usize;
                let sj = (j + 2).min(w - 1);
                assert_eq!(out[i * w + j], img[si * w + sj], "at {i},{j}");
                assert_eq!(cpu[i * w + j], img[si * w + sj]);
            }
        }
        Ok(())
    }

    #[test]
    fn candle_matches_cpu_reference_on_random_field() -> Result<()> {
        let (c, h, w) = (3, 9, 11);
        let img = ramp(c, h, w);
        let field: Vec<f32> = (0..2 * h * w).map(|k| ((k * 53 % 97) as f32 / 97.0 - 0.5) * 6.0).collect();
        let t = Tensor::from_vec(img.clone(), (1, c, h, w), &Device::Cpu)?;
        let f = Tensor::from_vec(field.clone(), (1, 2, h, w), &Device::Cpu)?;
        let out: Vec<f32> = warp(&t, &f)?.flatten_all()?.to_vec1()?;
        let cpu = warp_cpu(&img, c, h, w, &field);
        for (a, b) in out.iter().zip(&cpu) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        Ok(())
    }

    /// d/du of sum(weights · D(f, u)) against central finite differences, in f64 so the
    /// check is sharp. Offsets stay away from integer sample positions, where the bilinear
    /// warp is not differentiable.
    #[test]
    fn field_gradient_matches_finite_differences() -> Result<()> {
        let dev = Device::Cpu;
        let (c, h, w) = (2, 6, 7);
        let img: Vec<f64> = ramp(c, h, w).into_iter().map(f64::from).collect();
        let field: Vec<f64> = (0..2 * h * w).map(|k| 0.3 + ((k * 29 % 17) as f64) / 17.0 * 0.4 - 0.2 + (k % 3) as f64).collect();
        let weights: Vec<f64> = (0..c * h * w).map(|k| ((k * 13 % 7) as f64) - 3.0).collect();
        let img_t = Tensor::from_vec(img, (1, c, h, w), &dev)?;
        let wts = Tensor::from_vec(weights, (1, c, h, w), &dev)?;
        let loss = |f: &Tensor| -> Result<f64> { warp(&img_t, f)?.mul(&wts)?.sum_all()?.to_scalar::<f64>() };
        let var = Var::from_tensor(&Tensor::from_vec(field.clone(), (1, 2, h, w), &dev)?)?;
        let grads = warp(&img_t, var.as_tensor())?.mul(&wts)?.sum_all()?.backward()?;
        let g: Vec<f64> = grads.get(var.as_tensor()).expect("grad").flatten_all()?.to_vec1()?;
        let eps = 1e-4;
        for k in (0..field.len()).step_by(5) {
            let mut plus = field.clone();
            plus[k] += eps;
            let mut minus = field.clone();
            minus[k] -= eps;
            let fp = loss(&Tensor::from_vec(plus, (1, 2, h, w), &dev)?)?;
            let fm = loss(&Tensor::from_vec(minus, (1, 2, h, w), &dev)?)?;
            let fd = (fp - fm) / (2.0 * eps);
            assert!((fd - g[k]).abs() < 1e-6, "component {k}: autograd {} vs finite difference {fd}", g[k]);
        }
        Ok(())
    }
}
