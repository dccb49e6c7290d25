//! The bilinear warp D(f, u) as one candle custom op with a hand-written backward pass.
//!
//! Same arithmetic and conventions as [`super::warp::warp`] (sampling offsets in pixels,
//! clamped borders, `(1 − w)·a + w·b` interpolation), but forward and backward are single
//! loops over the pixels instead of some 40 tensor ops with four `gather`s and their
//! `scatter_add`s. Training uses this one; its values are tested against the CPU reference
//! and its gradients against the candle-ops warp and finite differences.

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use num_traits::Float;

use super::cpu_slice;

/// Differentiable bilinear warp of `image` `(B, C, H, W)` by `field` `(B, 2, H, W)`; either
/// may have batch 1 and is then broadcast.
pub fn warp_fast(image: &Tensor, field: &Tensor) -> Result<Tensor> {
    image.contiguous()?.apply_op2(&field.contiguous()?, WarpOp)
}

struct WarpOp;

#[derive(Clone, Copy)]
struct Dims {
    bi: usize,
    bf: usize,
    b: usize,
    c: usize,
    h: usize,
    w: usize,
}

fn dims(image: &Shape, field: &Shape) -> Result<Dims> {
    let (bi, c, h, w) = image.dims4()?;
    let (bf, two, fh, fw) = field.dims4()?;
    if two != 2 || fh != h || fw != w || (bi != bf && bi != 1 && bf != 1) {
        candle_core::bail!("warp: field {:?} does not match image {:?}", field.dims(), image.dims());
    }
    if h < 2 || w < 2 {
        candle_core::bail!("warp: image must be at least 2x2, got {h}x{w}");
    }
    Ok(Dims { bi, bf, b: bi.max(bf), c, h, w })
}

/// Sample geometry at one pixel: the top-left source index, the weights, and whether the
/// unclamped position lies inside (where the position has a derivative).
pub(crate) struct Tap<T> {
    pub q: usize,
    pub wx: T,
    pub wy: T,
    pub inside_x: bool,
    pub inside_y: bool,
}

/// An `f32` or `f64` the warps run on, with the two conversions the taps need as plain casts
/// (`num_traits`' checked ones are branches the compiler cannot vectorise).
pub(crate) trait Sample: Float + Send + Sync {
    /// Truncation of a non-negative value (the floor, after the clamp to the image).
    fn index(self) -> usize;
    fn of(i: usize) -> Self;
}

impl Sample for f32 {
    #[inline(always)]
    fn index(self) -> usize {
        crate::simd::floor_index(self)
    }
    #[inline(always)]
    fn of(i: usize) -> Self {
        // Through u32 (exact for any image index): a conversion the compiler vectorises, where
        // u64 → f32 has no vector instruction.
        i as u32 as f32
    }
}

impl Sample for f64 {
    #[inline(always)]
    fn index(self) -> usize {
        // Through u32, as for f32 (f64 as usize is the same saturating sequence).
        self as u32 as usize
    }
    #[inline(always)]
    fn of(i: usize) -> Self {
        f64::from(i as u32)
    }
}

/// The tap of pixel `(i, j)` of an `h × w` image displaced by `(ux, uy)`.
#[inline(always)]
pub(crate) fn tap<T: Sample>(h: usize, w: usize, i: usize, j: usize, ux: T, uy: T) -> Tap<T> {
    let (wmax, hmax) = (T::of(w - 1), T::of(h - 1));
    let rx = T::of(j) + ux;
    let ry = T::of(i) + uy;
    let px = rx.max(T::zero()).min(wmax);
    let py = ry.max(T::zero()).min(hmax);
    // Non-negative after the clamp, so truncation is the floor (and much cheaper than `floor`,
    // a libm call on the baseline x86-64 target).
    let (xi, yi) = (px.index().min(w - 2), py.index().min(h - 2));
    Tap {
        q: yi * w + xi,
        wx: px - T::of(xi),
        wy: py - T::of(yi),
        inside_x: rx >= T::zero() && rx <= wmax,
        inside_y: ry >= T::zero() && ry <= hmax,
    }
}

fn forward<T: Sample>(d: Dims, img: &[T], field: &[T]) -> Vec<T> {
    let hw = d.h * d.w;
    let mut out = vec![T::zero(); d.b * d.c * hw];
    for b in 0..d.b {
        let f = &field[(if d.bf == 1 { 0 } else { b }) * 2 * hw..][..2 * hw];
        let src = &img[(if d.bi == 1 { 0 } else { b }) * d.c * hw..][..d.c * hw];
        for i in 0..d.h {
            for j in 0..d.w {
                let p = i * d.w + j;
                let t = tap(d.h, d.w, i, j, f[p], f[hw + p]);
                let (ux, uy) = (T::one() - t.wx, T::one() - t.wy);
                for ch in 0..d.c {
                    let s = &src[ch * hw..];
                    let top = ux * s[t.q] + t.wx * s[t.q + 1];
                    let bottom = ux * s[t.q + d.w] + t.wx * s[t.q + d.w + 1];
                    out[(b * d.c + ch) * hw + p] = uy * top + t.wy * bottom;
                }
            }
        }
    }
    out
}

/// Gradients with respect to the image and the field, summed over broadcast batches.
fn backward<T: Sample>(d: Dims, img: &[T], field: &[T], grad: &[T]) -> (Vec<T>, Vec<T>) {
    let hw = d.h * d.w;
    let mut g_img = vec![T::zero(); d.bi * d.c * hw];
    let mut g_field = vec![T::zero(); d.bf * 2 * hw];
    for b in 0..d.b {
        let fb = if d.bf == 1 { 0 } else { b };
        let ib = if d.bi == 1 { 0 } else { b };
        for i in 0..d.h {
            for j in 0..d.w {
                let p = i * d.w + j;
                let t = tap(d.h, d.w, i, j, field[fb * 2 * hw + p], field[fb * 2 * hw + hw + p]);
                let (ux, uy) = (T::one() - t.wx, T::one() - t.wy);
                let (mut gx, mut gy) = (T::zero(), T::zero());
                for ch in 0..d.c {
                    let g = grad[(b * d.c + ch) * hw + p];
                    let base = (ib * d.c + ch) * hw;
                    let s = &img[base..base + hw];
                    let (a, bb, c, dd) = (s[t.q], s[t.q + 1], s[t.q + d.w], s[t.q + d.w + 1]);
                    gx = gx + g * (uy * (bb - a) + t.wy * (dd - c));
                    gy = gy + g * ((ux * c + t.wx * dd) - (ux * a + t.wx * bb));
                    let gi = &mut g_img[base..base + hw];
                    gi[t.q] = gi[t.q] + g * ux * uy;
                    gi[t.q + 1] = gi[t.q + 1] + g * t.wx * uy;
                    gi[t.q + d.w] = gi[t.q + d.w] + g * ux * t.wy;
                    gi[t.q + d.w + 1] = gi[t.q + d.w + 1] + g * t.wx * t.wy;
                }
                if t.inside_x {
                    g_field[fb * 2 * hw + p] = g_field[fb * 2 * hw + p] + gx;
                }
                if t.inside_y {
                    g_field[fb * 2 * hw + hw + p] = g_field[fb * 2 * hw + hw + p] + gy;
                }
            }
        }
    }
    (g_img, g_field)
}

impl CustomOp2 for WarpOp {
    fn name(&self) -> &'static str {
        "bilinear-warp"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = dims(l1.shape(), l2.shape())?;
        let out = match (s1, s2) {
            (CpuStorage::F32(a), CpuStorage::F32(f)) => CpuStorage::F32(forward(d, cpu_slice(a, l1, "warp")?, cpu_slice(f, l2, "warp")?)),
            (CpuStorage::F64(a), CpuStorage::F64(f)) => CpuStorage::F64(forward(d, cpu_slice(a, l1, "warp")?, cpu_slice(f, l2, "warp")?)),
            _ => candle_core::bail!("warp: image and field must both be f32 or both f64"),
        };
        Ok((out, Shape::from((d.b, d.c, d.h, d.w))))
    }

    fn bwd(&self, image: &Tensor, field: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let d = dims(image.shape(), field.shape())?;
        let grad = grad.contiguous()?;
        let dev = image.device();
        let (gi, gf) = match image.dtype() {
            candle_core::DType::F32 => {
                let (gi, gf) = backward(
                    d,
                    &image.flatten_all()?.to_vec1::<f32>()?,
                    &field.flatten_all()?.to_vec1::<f32>()?,
                    &grad.flatten_all()?.to_vec1::<f32>()?,
                );
                (Tensor::from_vec(gi, image.shape(), dev)?, Tensor::from_vec(gf, field.shape(), dev)?)
            }
            _ => {
                let (gi, gf) = backward(
                    d,
                    &image.flatten_all()?.to_vec1::<f64>()?,
                    &field.flatten_all()?.to_vec1::<f64>()?,
                    &grad.flatten_all()?.to_vec1::<f64>()?,
                );
                (Tensor::from_vec(gi, image.shape(), dev)?, Tensor::from_vec(gf, field.shape(), dev)?)
            }
        };
        Ok((Some(gi), Some(gf)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image_buf::warp_cpu;
    use crate::model::warp::warp;
    use candle_core::{Device, Var};

    fn data(n: usize, seed: usize, scale: f64, offset: f64) -> Vec<f64> {
        (0..n).map(|k| ((k * 37 + seed * 11) % 101) as f64 / 101.0 * scale + offset).collect()
    }

    #[test]
    fn values_match_cpu_reference() -> Result<()> {
        let (c, h, w) = (3, 7, 9);
        let img: Vec<f32> = data(c * h * w, 1, 1.0, 0.0).into_iter().map(|v| v as f32).collect();
        let field: Vec<f32> = data(2 * h * w, 2, 8.0, -4.0).into_iter().map(|v| v as f32).collect();
        let t = Tensor::from_vec(img.clone(), (1, c, h, w), &Device::Cpu)?;
        let f = Tensor::from_vec(field.clone(), (1, 2, h, w), &Device::Cpu)?;
        let ours: Vec<f32> = warp_fast(&t, &f)?.flatten_all()?.to_vec1()?;
        assert_eq!(ours, warp_cpu(crate::image_buf::PlanarRef::new(&img, c, h, w), &field).into_vec());
        Ok(())
    }

    /// Both gradients equal the candle-ops warp's, with broadcasting on either side.
    #[test]
    fn gradients_match_candle_ops_warp() -> Result<()> {
        let dev = Device::Cpu;
        let (c, h, w) = (2, 6, 8);
        for (bi, bf) in [(3, 3), (1, 3), (3, 1)] {
            let img = Var::from_tensor(&Tensor::from_vec(data(bi * c * h * w, bi, 1.0, 0.0), (bi, c, h, w), &dev)?)?;
            // Offsets avoid integer positions, where the warp has no derivative.
            let fld: Vec<f64> = data(bf * 2 * h * w, bf, 5.0, -2.5).into_iter().map(|v| v + 0.013).collect();
            let field = Var::from_tensor(&Tensor::from_vec(fld, (bf, 2, h, w), &dev)?)?;
            let b = bi.max(bf);
            let wts = Tensor::from_vec(data(b * c * h * w, 7, 2.0, -1.0), (b, c, h, w), &dev)?;
            let ga = warp(img.as_tensor(), field.as_tensor())?.mul(&wts)?.sum_all()?.backward()?;
            let gb = warp_fast(img.as_tensor(), field.as_tensor())?.mul(&wts)?.sum_all()?.backward()?;
            for v in [&img, &field] {
                let (x, y) = (ga.get(v.as_tensor()).expect("grad"), gb.get(v.as_tensor()).expect("grad"));
                let diff = (x - y)?.abs()?.max_all()?.to_scalar::<f64>()?;
                assert!(diff < 1e-10, "({bi}, {bf}): gradients differ by {diff}");
            }
        }
        Ok(())
    }

    #[test]
    fn field_gradient_matches_finite_differences() -> Result<()> {
        let dev = Device::Cpu;
        let (c, h, w) = (2, 5, 6);
        let img = Tensor::from_vec(data(c * h * w, 3, 1.0, 0.0), (1, c, h, w), &dev)?;
        let fld: Vec<f64> = data(2 * h * w, 4, 3.0, -1.5).into_iter().map(|v| v + 0.021).collect();
        let wts = Tensor::from_vec(data(c * h * w, 5, 2.0, -1.0), (1, c, h, w), &dev)?;
        let loss = |f: Vec<f64>| -> Result<f64> {
            warp_fast(&img, &Tensor::from_vec(f, (1, 2, h, w), &dev)?)?.mul(&wts)?.sum_all()?.to_scalar::<f64>()
        };
        let var = Var::from_tensor(&Tensor::from_vec(fld.clone(), (1, 2, h, w), &dev)?)?;
        let g: Vec<f64> = warp_fast(&img, var.as_tensor())?
            .mul(&wts)?
            .sum_all()?
            .backward()?
            .get(var.as_tensor())
            .expect("grad")
            .flatten_all()?
            .to_vec1()?;
        let eps = 1e-5;
        for k in 0..fld.len() {
            let (mut p, mut m) = (fld.clone(), fld.clone());
            p[k] += eps;
            m[k] -= eps;
            let fd = (loss(p)? - loss(m)?) / (2.0 * eps);
            assert!((fd - g[k]).abs() < 1e-6, "component {k}: {} vs {fd}", g[k]);
        }
        Ok(())
    }
}
