//! Differentiable bilinear upsampling as two fixed matrix products.
//!
//! candle's `upsample_bilinear2d` has no backward pass; `U_h · F · U_wᵀ` with constant
//! interpolation matrices does, and costs little at the field sizes used here. The weights
//! follow the half-pixel convention (`align_corners = false`): output sample `o` reads the
//! source at `(o + ½)·n_in/n_out − ½`, clamped to the edge.

use candle_core::{Device, Result, Tensor};

/// The `n_out × n_in` bilinear interpolation matrix (rows sum to 1).
pub fn bilinear_matrix(n_out: usize, n_in: usize) -> Vec<f32> {
    let mut m = vec![0f32; n_out * n_in];
    for o in 0..n_out {
        let src = ((o as f64 + 0.5) * n_in as f64 / n_out as f64 - 0.5).clamp(0.0, (n_in - 1) as f64);
        let i0 = src.floor() as usize;
        let i1 = (i0 + 1).min(n_in - 1);
        let w = (src - i0 as f64) as f32;
        m[o * n_in + i0] += 1.0 - w;
        m[o * n_in + i1] += w;
    }
    m
}

/// Upsamples `(N, C, h, w)` to `(N, C, out_h, out_w)` bilinearly, differentiably, as two
/// plain 2-D matrix products (the leading dimensions are folded into the rows).
#[derive(Debug, Clone)]
pub struct Upsampler {
    rows_t: Tensor,
    cols_t: Tensor,
    out_hw: (usize, usize),
}

impl Upsampler {
    pub fn new(in_hw: (usize, usize), out_hw: (usize, usize), dev: &Device) -> Result<Self> {
        let rows = Tensor::from_vec(bilinear_matrix(out_hw.0, in_hw.0), (out_hw.0, in_hw.0), dev)?;
        let cols = Tensor::from_vec(bilinear_matrix(out_hw.1, in_hw.1), (out_hw.1, in_hw.1), dev)?;
        Ok(Self { rows_t: rows.t()?.contiguous()?, cols_t: cols.t()?.contiguous()?, out_hw })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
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

/// CPU reference: upsample one `c × h × w` planar image.
pub fn upsample_cpu(x: &[f32], c: usize, in_hw: (usize, usize), out_hw: (usize, usize)) -> Vec<f32> {
    let r = bilinear_matrix(out_hw.0, in_hw.0);
    let q = bilinear_matrix(out_hw.1, in_hw.1);
    let (h, w) = in_hw;
    let (oh, ow) = out_hw;
    let mut out = vec![0f32; c * oh * ow];
    for ch in 0..c {
        let src = &x[ch * h * w..(ch + 1) * h * w];
        // rows first: tmp = R · src  (oh × w)
        let mut tmp = vec![0f32; oh * w];
        for o in 0..oh {
            for i in 0..h {
                let a = r[o * h + i];
                if a != 0.0 {
                    for j in 0..w {
                        tmp[o * w + j] += a * src[i * w + j];
                    }
                }
            }
        }
        for o in 0..oh {
            for p in 0..ow {
                out[ch * oh * ow + o * ow + p] = (0..w).map(|j| tmp[o * w + j] * q[p * w + j]).sum();
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
