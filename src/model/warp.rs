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
//! `grid_sample`), and [`crate::image_buf::warp_cpu`], a plain loop used for inference and as
//! the reference that the candle and GPU versions are tested against (a pure image operation,
//! so it lives with the image types, beside the sharper four-tap samplers).

use candle_core::{DType, Result, Tensor, D};

#[cfg(test)]
use crate::image_buf::{warp_cpu, PlanarRef};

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

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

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
        assert_eq!(warp_cpu(PlanarRef::new(&img, c, h, w), &vec![0.0; 2 * h * w]).into_vec(), img);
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
        let cpu = warp_cpu(PlanarRef::new(&img, c, h, w), &field);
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
        let cpu = warp_cpu(PlanarRef::new(&img, c, h, w), &field);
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
