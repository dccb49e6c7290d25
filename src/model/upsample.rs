//! Differentiable bilinear upsampling as two fixed matrix products.
//!
//! candle's `upsample_bilinear2d` has no backward pass; `U_h · F · U_wᵀ` with constant
//! interpolation matrices does, and costs little at the field sizes used here. The weights
//! follow the half-pixel convention (`align_corners = false`): output sample `o` reads the
//! source at `(o + ½)·n_in/n_out − ½`, clamped to the edge.

use std::sync::Arc;

use candle_core::Device;
use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

use super::cpu_slice;
use crate::image_buf::resample::{bilinear_matrix, taps, Taps};

/// Upsamples `(N, C, h, w)` to `(N, C, out_h, out_w)` bilinearly, differentiably, as two
/// plain 2-D matrix products (the leading dimensions are folded into the rows).
#[derive(Debug, Clone)]
pub struct Upsampler {
    rows_t: Tensor,
    cols_t: Tensor,
    out_hw: (usize, usize),
    taps: Arc<Taps>,
}

/// `(N, C, h, w)` → `(N, C, oh, ow)` through the taps, one plane at a time in parallel:
/// along each row into `h × ow`, then along each column. No transposes, no products with
/// mostly-zero matrices.
struct UpsampleOp(Arc<Taps>);

impl CustomOp1 for UpsampleOp {
    fn name(&self) -> &'static str {
        "bilinear-upsample"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (n, c, h, w) = l.shape().dims4()?;
        if (h, w) != self.0.in_hw {
            candle_core::bail!("upsample: input {h}×{w}, planned for {:?}", self.0.in_hw);
        }
        let CpuStorage::F32(x) = s else { candle_core::bail!("upsample: f32 only") };
        let (oh, ow) = self.0.out_hw;
        Ok((CpuStorage::F32(self.0.forward(cpu_slice(x, l, "upsample")?)), Shape::from((n, c, oh, ow))))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        let g: Vec<f32> = g.contiguous()?.flatten_all()?.to_vec1()?;
        Ok(Some(Tensor::from_vec(self.0.backward(&g), x.shape(), x.device())?))
    }
}

impl Upsampler {
    pub fn new(in_hw: (usize, usize), out_hw: (usize, usize), dev: &Device) -> Result<Self> {
        let rows = Tensor::from_vec(bilinear_matrix(out_hw.0, in_hw.0), (out_hw.0, in_hw.0), dev)?;
        let cols = Tensor::from_vec(bilinear_matrix(out_hw.1, in_hw.1), (out_hw.1, in_hw.1), dev)?;
        let taps = Arc::new(Taps { in_hw, out_hw, rows: taps(out_hw.0, in_hw.0), cols: taps(out_hw.1, in_hw.1) });
        Ok(Self { rows_t: rows.t()?.contiguous()?, cols_t: cols.t()?.contiguous()?, out_hw, taps })
    }

    /// Upsamples `x` `(N, C, h, w)`: f32 through the direct op (training and inference), other
    /// types through the matrix products.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        if x.dtype() == candle_core::DType::F32 && x.device().is_cpu() {
            return x.contiguous()?.apply_op1(UpsampleOp(self.taps.clone()));
        }
        self.forward_products(x)
    }

    /// [`Upsampler::forward`] as the two matrix products.
    fn forward_products(&self, x: &Tensor) -> Result<Tensor> {
        let (n, c, h, w) = x.dims4()?;
        let (oh, ow) = self.out_hw;
        // Columns: (N·C·h, w) · (w, ow); then rows on the transposed result.
        let y = x.contiguous()?.reshape((n * c * h, w))?.matmul(&self.cols_t)?.reshape((n, c, h, ow))?;
        let y = y.transpose(2, 3)?.contiguous()?.reshape((n * c * ow, h))?.matmul(&self.rows_t)?;
        y.reshape((n, c, ow, oh))?.transpose(2, 3)?.contiguous()
    }
}

impl Upsampler {
    /// The adjoint of [`Upsampler::forward`]: `(N, C, out_h, out_w)` cotangents back to
    /// `(N, C, h, w)` (the transposed interpolation matrices).
    pub fn vjp(&self, g: &Tensor) -> Result<Tensor> {
        let (n, c, oh, ow) = g.dims4()?;
        let h = self.rows_t.dim(0)?;
        let w = self.cols_t.dim(0)?;
        let y = g.transpose(2, 3)?.contiguous()?.reshape((n * c * ow, oh))?.matmul(&self.rows_t.t()?)?;
        let y = y.reshape((n, c, ow, h))?.transpose(2, 3)?.contiguous()?.reshape((n * c * h, ow))?.matmul(&self.cols_t.t()?)?;
        y.reshape((n, c, h, w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image_buf::resample::upsample_cpu;

    #[test]
    fn constant_and_linear_fields_are_reproduced() -> Result<()> {
        // A linear ramp stays linear in the interior under half-pixel bilinear upsampling.
        let (h, w) = (4, 5);
        let x: Vec<f32> = (0..h * w).map(|k| (k % w) as f32 * 2.0 + 1.0).collect();
        let up = Upsampler::new((h, w), (8, 10), &Device::Cpu)?;
        let t = Tensor::from_vec(x.clone(), (1, 1, h, w), &Device::Cpu)?;
        let out: Vec<f32> = up.forward(&t)?.flatten_all()?.to_vec1()?;
        assert_eq!(out, upsample_cpu(&x, 1, (h, w), (8, 10)));
        for row in out.chunks_exact(10) {
            for (p, &got) in row.iter().enumerate().take(9).skip(1) {
                let want = ((p as f32 + 0.5) * 0.5 - 0.5) * 2.0 + 1.0;
                assert!((got - want).abs() < 1e-5, "{got} vs {want}");
            }
        }
        for row in bilinear_matrix(13, 4).chunks_exact(4) {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
        Ok(())
    }

    /// The direct op equals the matrix products in value and gradient (upsampling ×2, to a
    /// non-multiple, and the identity size), on several planes.
    #[test]
    fn direct_op_matches_the_matrix_products() -> Result<()> {
        let dev = Device::Cpu;
        for ((h, w), (oh, ow)) in [((4, 4), (8, 8)), ((3, 5), (7, 11)), ((6, 6), (6, 6)), ((2, 2), (16, 16))] {
            let up = Upsampler::new((h, w), (oh, ow), &dev)?;
            let x = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, (2, 3, h, w), &dev)?)?;
            let wts = Tensor::randn(0f32, 1.0, (2, 3, oh, ow), &dev)?;
            let (a, b) = (up.forward(x.as_tensor())?, up.forward_products(x.as_tensor())?);
            let d = (&a - &b)?.abs()?.max_all()?.to_scalar::<f32>()?;
            assert!(d < 1e-5, "{h}×{w} → {oh}×{ow}: values differ by {d}");
            let ga = a.mul(&wts)?.sum_all()?.backward()?;
            let gb = b.mul(&wts)?.sum_all()?.backward()?;
            let (ga, gb) = (ga.get(x.as_tensor()).expect("grad"), gb.get(x.as_tensor()).expect("grad"));
            let d = (ga - gb)?.abs()?.max_all()?.to_scalar::<f32>()?;
            assert!(d < 1e-4, "{h}×{w} → {oh}×{ow}: gradients differ by {d}");
            // And the adjoint the pose solver uses agrees with the op's backward.
            let gv = up.vjp(&wts)?;
            let d = (&gv - &ga.clone())?.abs()?.max_all()?.to_scalar::<f32>()?;
            assert!(d < 1e-4, "{h}×{w} → {oh}×{ow}: vjp differs by {d}");
        }
        Ok(())
    }
}
