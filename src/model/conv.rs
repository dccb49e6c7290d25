//! A 3×3 convolution (stride 1, zero padding 1) written as im2col plus one batched matrix
//! product, so that its backward pass is matrix products too.
//!
//! candle's CPU `conv2d` backward (a `conv_transpose2d` for the input and a batch-transposed
//! `conv2d` for the kernel) measured ~10× slower than the forward here: 4.6 s of a 5.7 s
//! training step at 128² went to the decoder's convolutions. Nine shifted views of the padded
//! input, concatenated along channels, turn the layer into one `W (O × 9C) · X (9C × B·HW)`
//! product, whose gradients are two more. To make that a single plain 2-D product without
//! transposes, the layer works on *channel-major* tensors `(C, B, H, W)`; the decoder keeps
//! that layout between its layers.

use candle_core::{CpuStorage, CustomOp1, Layout, Module, Result, Shape, Tensor};

use super::{cpu_slice, with_f32};
use candle_nn::{Init, VarBuilder};

/// 3×3 "same" convolution; `weight` is `(out, 9·in)` with column `s·in + c` for shift
/// `s = 3·ky + kx` and input channel `c`.
#[derive(Debug, Clone)]
pub struct Conv3x3 {
    weight: Tensor,
    bias: Tensor,
    in_channels: usize,
}

impl Conv3x3 {
    #[allow(clippy::needless_pass_by_value, reason = "candle's convention: a module's `new` takes its VarBuilder by value")]
    pub fn new(in_channels: usize, out_channels: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / ((9 * in_channels) as f64).sqrt();
        let weight = vb.get_with_hints((out_channels, 9 * in_channels), "weight", Init::Uniform { lo: -bound, up: bound })?;
        let bias = vb.get_with_hints(out_channels, "bias", Init::Const(0.0))?;
        Ok(Self { weight, bias, in_channels })
    }
}

/// The nine shifted copies of a channel-major `x` `(C, B, H, W)`, zero padded:
/// `(9C, B·H·W)`, row `s·C + c` for shift `s = 3·ky + kx`.
///
/// A custom op with plain loops: built from candle ops (pads, narrows, a concatenation, or
/// one `index_select`) the gather and its backward cost 5–10× more than the matrix product
/// they feed, almost all of it in allocation and scalar strided copies.
pub fn im2col3x3(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Im2Col)
}

/// Sums `cols` `(9C, B·H·W)` back onto `(C, B, H, W)`: the adjoint of [`im2col3x3`].
pub fn col2im3x3(cols: &Tensor, shape: (usize, usize, usize, usize)) -> Result<Tensor> {
    cols.contiguous()?.apply_op1_no_bwd(&Col2Im { shape })
}

struct Im2Col;
struct Col2Im {
    shape: (usize, usize, usize, usize),
}

/// Visits every run of the 3×3 im2col: `f(column-matrix start, source start, length)`, where
/// the `length` entries from each start correspond one to one (a row of one tap, clipped to the
/// image), so the callers' inner loops are plain slice copies and sums that vectorise.
fn for_each_tap(c: usize, b: usize, h: usize, w: usize, mut f: impl FnMut(usize, usize, usize)) {
    let plane = b * h * w;
    for ky in 0..3 {
        for kx in 0..3 {
            let s = 3 * ky + kx;
            // Output columns j whose source column j + kx − 1 lies inside the row.
            let (j0, j1) = (usize::from(kx == 0), if kx == 2 { w - 1 } else { w });
            if j1 <= j0 {
                continue;
            }
            for ch in 0..c {
                let row = (s * c + ch) * plane;
                for bi in 0..b {
                    let src_plane = (ch * b + bi) * h * w;
                    for i in 0..h {
                        let si = (i + ky).wrapping_sub(1);
                        if si < h {
                            f(row + (bi * h + i) * w + j0, src_plane + si * w + j0 + kx - 1, j1 - j0);
                        }
                    }
                }
            }
        }
    }
}

impl CustomOp1 for Im2Col {
    fn name(&self) -> &'static str {
        "im2col3x3"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (c, b, h, w) = layout.shape().dims4()?;
        let out_shape = Shape::from((9 * c, b * h * w));
        fn run<T: Copy + Default>(x: &[T], c: usize, b: usize, h: usize, w: usize) -> Vec<T> {
            let mut out = vec![T::default(); 9 * c * b * h * w];
            for_each_tap(c, b, h, w, |o, i, n| out[o..o + n].copy_from_slice(&x[i..i + n]));
            out
        }
        let out = match storage {
            CpuStorage::F32(v) => CpuStorage::F32(run(cpu_slice(v, layout, "im2col")?, c, b, h, w)),
            CpuStorage::F64(v) => CpuStorage::F64(run(cpu_slice(v, layout, "im2col")?, c, b, h, w)),
            _ => candle_core::bail!("im2col: only f32 and f64 are supported"),
        };
        Ok((out, out_shape))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(col2im3x3(grad_res, arg.dims4()?)?))
    }
}

impl CustomOp1 for Col2Im {
    fn name(&self) -> &'static str {
        "col2im3x3"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (c, b, h, w) = self.shape;
        if layout.shape().dims() != [9 * c, b * h * w] {
            candle_core::bail!("col2im: columns {:?} do not match {:?}", layout.shape().dims(), self.shape);
        }
        fn run<T: Copy + Default + std::ops::AddAssign>(cols: &[T], c: usize, b: usize, h: usize, w: usize) -> Vec<T> {
            let mut out = vec![T::default(); c * b * h * w];
            for_each_tap(c, b, h, w, |o, i, n| {
                for (d, v) in out[i..i + n].iter_mut().zip(&cols[o..o + n]) {
                    *d += *v;
                }
            });
            out
        }
        let out = match storage {
            CpuStorage::F32(v) => CpuStorage::F32(run(cpu_slice(v, layout, "col2im")?, c, b, h, w)),
            CpuStorage::F64(v) => CpuStorage::F64(run(cpu_slice(v, layout, "col2im")?, c, b, h, w)),
            _ => candle_core::bail!("col2im: only f32 and f64 are supported"),
        };
        Ok((out, Shape::from(self.shape)))
    }
}

impl Conv3x3 {
    /// The gradient with respect to the input of `⟨g, forward(x)⟩`, for cotangents `g`
    /// `(O, B, H, W)`: `col2im(Wᵀ g)`. The weights are taken as constants (no weight gradient).
    pub fn vjp_input(&self, g: &Tensor) -> Result<Tensor> {
        let (o, b, h, w) = g.dims4()?;
        let cols = self.weight.t()?.matmul(&g.contiguous()?.reshape((o, b * h * w))?)?;
        col2im3x3(&cols, (self.in_channels, b, h, w))
    }
}

impl Conv3x3 {
    /// `leaky_relu(forward(x), slope)` with the bias and the activation as one op: one pass
    /// over the output forward, one backward (for the product and the bias), instead of a
    /// broadcast add and the five tensor ops of `candle_nn::ops::leaky_relu`, each a fresh
    /// full-size tensor, and their backward passes.
    pub fn forward_leaky(&self, x: &Tensor, slope: f64) -> Result<Tensor> {
        let (y, shape) = self.product(x)?;
        bias_leaky(&y, &self.bias, slope)?.reshape(shape)
    }

    /// `W · im2col(x)` `(O, B·H·W)` without the bias, and the output shape `(O, B, H, W)`.
    fn product(&self, x: &Tensor) -> Result<(Tensor, (usize, usize, usize, usize))> {
        let (c, b, h, w) = x.dims4()?;
        if c != self.in_channels {
            candle_core::bail!("conv3x3: expected {} input channels, got {c}", self.in_channels);
        }
        let o = self.weight.dim(0)?;
        Ok((self.weight.matmul(&im2col3x3(x)?)?, (o, b, h, w)))
    }
}

/// `leaky_relu(y + bias[row], slope)` for `y` `(O, N)` and `bias` `(O,)`, differentiable in both.
pub fn bias_leaky(y: &Tensor, bias: &Tensor, slope: f64) -> Result<Tensor> {
    y.contiguous()?.apply_op2(&bias.contiguous()?, BiasLeaky { slope })
}

struct BiasLeaky {
    slope: f64,
}

fn bias_leaky_fwd<T: num_traits::Float + Send + Sync>(y: &[T], bias: &[T], slope: T) -> Vec<T> {
    use rayon::prelude::*;
    let n = y.len() / bias.len().max(1);
    let mut out = vec![T::zero(); y.len()];
    out.par_chunks_mut(n.max(1)).zip(y.par_chunks(n.max(1))).zip(bias.par_iter()).for_each(|((o, y), &b)| {
        for (o, &v) in o.iter_mut().zip(y) {
            let p = v + b;
            *o = if p >= T::zero() { p } else { p * slope };
        }
    });
    out
}

/// (∂/∂y, ∂/∂bias) of `⟨g, bias_leaky(y, bias)⟩`; the derivative at an input of exactly 0 is 1
/// (candle's `maximum` + `minimum` composition splits a tie and gives (1 + slope) / 2).
fn bias_leaky_bwd<T: num_traits::Float + Send + Sync>(y: &[T], bias: &[T], g: &[T], slope: T) -> (Vec<T>, Vec<T>) {
    use rayon::prelude::*;
    let n = (y.len() / bias.len().max(1)).max(1);
    let mut gy = vec![T::zero(); y.len()];
    let gb: Vec<T> = gy
        .par_chunks_mut(n)
        .zip(y.par_chunks(n))
        .zip(g.par_chunks(n))
        .zip(bias.par_iter())
        .map(|(((gy, y), g), &b)| {
            let mut sum = T::zero();
            for ((o, &v), &gv) in gy.iter_mut().zip(y).zip(g) {
                *o = if v + b >= T::zero() { gv } else { gv * slope };
                sum = sum + *o;
            }
            sum
        })
        .collect();
    (gy, gb)
}

impl candle_core::CustomOp2 for BiasLeaky {
    fn name(&self) -> &'static str {
        "bias-leaky-relu"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let (o, _) = l1.shape().dims2()?;
        if l2.shape().dims1()? != o {
            candle_core::bail!("bias-leaky: bias {:?} for output {:?}", l2.shape(), l1.shape());
        }
        let out = match (s1, s2) {
            (CpuStorage::F32(y), CpuStorage::F32(b)) => {
                CpuStorage::F32(bias_leaky_fwd(cpu_slice(y, l1, "bias-leaky")?, cpu_slice(b, l2, "bias-leaky")?, self.slope as f32))
            }
            (CpuStorage::F64(y), CpuStorage::F64(b)) => {
                CpuStorage::F64(bias_leaky_fwd(cpu_slice(y, l1, "bias-leaky")?, cpu_slice(b, l2, "bias-leaky")?, self.slope))
            }
            _ => candle_core::bail!("bias-leaky: f32 or f64, both the same"),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(&self, y: &Tensor, bias: &Tensor, _res: &Tensor, g: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let g = g.contiguous()?;
        let (gy, gb) = match y.dtype() {
            candle_core::DType::F32 => {
                let bias_v = bias.to_vec1::<f32>()?;
                let (gy, gb) = with_f32(y, |y| with_f32(&g, |g| bias_leaky_bwd(y, &bias_v, g, self.slope as f32)))??;
                (Tensor::from_vec(gy, y.shape(), y.device())?, Tensor::from_vec(gb, bias.shape(), y.device())?)
            }
            _ => {
                let (gy, gb) = bias_leaky_bwd(
                    &y.flatten_all()?.to_vec1::<f64>()?,
                    &bias.to_vec1::<f64>()?,
                    &g.flatten_all()?.to_vec1::<f64>()?,
                    self.slope,
                );
                (Tensor::from_vec(gy, y.shape(), y.device())?, Tensor::from_vec(gb, bias.shape(), y.device())?)
            }
        };
        Ok((Some(gy), Some(gb)))
    }
}

impl Module for Conv3x3 {
    /// Channel-major `(C, B, H, W)` → `(O, B, H, W)`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (y, shape) = self.product(x)?;
        y.broadcast_add(&self.bias.reshape((shape.0, 1))?)?.reshape(shape)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};

    /// Forward and both gradients agree with candle's own `conv2d` on random data.
    #[test]
    fn matches_candle_conv2d_and_its_gradients() -> Result<()> {
        let dev = Device::Cpu;
        let (b, c, o, h, w) = (2, 3, 4, 5, 6);
        let x = Var::from_tensor(&Tensor::randn(0f64, 1.0, (b, c, h, w), &dev)?)?;
        let k = Var::from_tensor(&Tensor::randn(0f64, 1.0, (o, c, 3, 3), &dev)?)?;
        let bias = Tensor::randn(0f64, 1.0, o, &dev)?;
        let reference = x.as_tensor().conv2d(k.as_tensor(), 1, 1, 1, 1)?.broadcast_add(&bias.reshape((1, o, 1, 1))?)?;
        // Our layout: column s·C + c  ←  kernel[o, c, ky, kx] with s = 3ky + kx.
        let wk = k.as_tensor().permute((0, 2, 3, 1))?.reshape((o, 9 * c))?;
        let conv = Conv3x3 { weight: wk, bias, in_channels: c };
        let ours = conv.forward(&x.as_tensor().transpose(0, 1)?.contiguous()?)?.transpose(0, 1)?;
        let diff = (&ours - &reference)?.abs()?.max_all()?.to_scalar::<f64>()?;
        assert!(diff < 1e-10, "forward differs by {diff}");
        let wts = Tensor::randn(0f64, 1.0, ours.shape(), &dev)?;
        let g_ref = reference.mul(&wts)?.sum_all()?.backward()?;
        let g_ours = ours.mul(&wts)?.sum_all()?.backward()?;
        for var in [&x, &k] {
            let a = g_ref.get(var.as_tensor()).expect("reference grad");
            let b = g_ours.get(var.as_tensor()).expect("our grad");
            let d = (a - b)?.abs()?.max_all()?.to_scalar::<f64>()?;
            assert!(d < 1e-9, "gradient differs by {d}");
        }
        let _ = DType::F64;
        Ok(())
    }

    /// The fused bias + LeakyReLU equals `broadcast_add` then `candle_nn::ops::leaky_relu`, in
    /// value and in both gradients. At an input exactly 0 the composition's derivative is
    /// (1 + slope) / 2 (`maximum` and `minimum` each pass half the gradient on a tie); the op's is 1.
    #[test]
    fn bias_leaky_matches_the_tensor_ops() -> Result<()> {
        let dev = Device::Cpu;
        for dtype in [DType::F64, DType::F32] {
            let mut yv: Vec<f64> = Tensor::randn(0f64, 1.0, (4, 9), &dev)?.flatten_all()?.to_vec1()?;
            yv[3] = -0.25; // + bias 0.25 below: an output exactly at 0
            let y = Var::from_tensor(&Tensor::from_vec(yv, (4, 9), &dev)?.to_dtype(dtype)?)?;
            let b = Var::from_tensor(&Tensor::new(&[0.25f64, -0.5, 0.0, 1.5], &dev)?.to_dtype(dtype)?)?;
            let wts = Tensor::randn(0f64, 1.0, (4, 9), &dev)?.to_dtype(dtype)?;
            let reference = candle_nn::ops::leaky_relu(&y.as_tensor().broadcast_add(&b.as_tensor().reshape((4, 1))?)?, 0.2)?;
            let ours = bias_leaky(y.as_tensor(), b.as_tensor(), 0.2)?;
            let tol = if dtype == DType::F64 { 1e-12 } else { 1e-6 };
            let d = (&ours - &reference)?.abs()?.max_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
            assert!(d < tol, "{dtype:?}: forward differs by {d}");
            let gr = reference.mul(&wts)?.sum_all()?.backward()?;
            let go = ours.mul(&wts)?.sum_all()?.backward()?;
            let grad = |g: &candle_core::backprop::GradStore, v: &Var| -> Result<Vec<f64>> {
                g.get(v.as_tensor()).expect("grad").to_dtype(DType::F64)?.flatten_all()?.to_vec1()
            };
            let w: Vec<f64> = wts.to_dtype(DType::F64)?.flatten_all()?.to_vec1()?;
            let (ry, oy) = (grad(&gr, &y)?, grad(&go, &y)?);
            assert!((ry[3] - 0.6 * w[3]).abs() < tol && (oy[3] - w[3]).abs() < tol, "at 0: {} / {} for weight {}", ry[3], oy[3], w[3]);
            for k in (0..36).filter(|&k| k != 3) {
                assert!((ry[k] - oy[k]).abs() < tol * 10.0, "{dtype:?}: ∂y[{k}] {} vs {}", ry[k], oy[k]);
            }
            let (rb, ob) = (grad(&gr, &b)?, grad(&go, &b)?);
            assert!((rb[0] + 0.4 * w[3] - ob[0]).abs() < tol * 10.0, "{dtype:?}: ∂b[0] {} vs {}", rb[0], ob[0]);
            for k in 1..4 {
                assert!((rb[k] - ob[k]).abs() < tol * 10.0, "{dtype:?}: ∂b[{k}] {} vs {}", rb[k], ob[k]);
            }
        }
        Ok(())
    }
}
