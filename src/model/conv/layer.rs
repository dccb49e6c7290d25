//! A whole 3×3 layer — the product, the shifted sum, the bias and the LeakyReLU — as one
//! custom op with one backward pass.
//!
//! candle's autograd gives every node of the graph a gradient of its full size, allocated as
//! zeros and then added to (`GradStore::or_insert` + `add`), so each elementwise step between
//! the product and the next layer costs two more full passes over memory in the backward
//! pass. One op per layer leaves one node: its input.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::cols::{col2im, im2col3x3};
use crate::model::{cpu_slice, with_f32};

/// `leaky(Σ_s shift_s(T_s · x) + bias, slope)` for a channel-major `x` `(C, B, H, W)`, the tap
/// weights `taps` `(9·O, C)` (row block `s` is applied at col2im's offset of tap `s`) and
/// `bias` `(O,)`: `(O, B, H, W)`. `slope` 1 is no activation; it must be positive, so that the
/// output's sign is the pre-activation's and the backward pass needs nothing else kept.
pub(super) fn layer(x: &Tensor, taps: &Tensor, bias: &Tensor, slope: f64) -> Result<Tensor> {
    if slope <= 0.0 || slope.is_nan() {
        candle_core::bail!("conv3x3: the activation's slope must be positive, got {slope}");
    }
    x.contiguous()?.apply_op3(&taps.contiguous()?, &bias.contiguous()?, Layer { slope })
}

struct Layer {
    slope: f64,
}

/// The shifted sum of the taps' products `p` `(9·O, B·H·W)`, then bias and activation in place.
fn finish<T: num_traits::Float + Default + std::ops::AddAssign + Send + Sync>(
    p: &[T],
    bias: &[T],
    dims: (usize, usize, usize, usize),
    slope: T,
) -> Vec<T> {
    let (o, b, h, w) = dims;
    let mut out = col2im(p, o, b, h, w);
    out.par_chunks_mut((b * h * w).max(1)).zip(bias.par_iter()).for_each(|(ch, &bias)| {
        for v in ch {
            let pre = *v + bias;
            *v = if pre >= T::zero() { pre } else { pre * slope };
        }
    });
    out
}

/// The gradient before the activation, from the output's sign, and its sum per channel (the
/// bias gradient); at a pre-activation of exactly 0 the derivative is 1.
fn activation_bwd<T: num_traits::Float + Send + Sync>(y: &[T], g: &[T], o: usize, slope: T) -> (Vec<T>, Vec<T>) {
    let n = (y.len() / o.max(1)).max(1);
    let mut gpre = vec![T::zero(); y.len()];
    let gbias = gpre
        .par_chunks_mut(n)
        .zip(y.par_chunks(n))
        .zip(g.par_chunks(n))
        .map(|((gp, y), g)| {
            let mut sum = T::zero();
            for ((d, &v), &gv) in gp.iter_mut().zip(y).zip(g) {
                *d = if v >= T::zero() { gv } else { gv * slope };
                sum = sum + *d;
            }
            sum
        })
        .collect();
    (gpre, gbias)
}

impl CustomOp3 for Layer {
    fn name(&self) -> &'static str {
        "conv3x3-layer"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (c, b, h, w) = l1.shape().dims4()?;
        let (k, c2) = l2.shape().dims2()?;
        let o = k / 9;
        if c2 != c || k != 9 * o || l3.shape().dims1()? != o {
            candle_core::bail!("conv3x3: input {:?}, taps {:?} and bias {:?} do not fit", l1.shape(), l2.shape(), l3.shape());
        }
        if !l1.is_contiguous() {
            candle_core::bail!("conv3x3: input must be contiguous");
        }
        let n = b * h * w;
        let p = s2.matmul(s1, (1, k, n, c), l2, &Layout::contiguous_with_offset((c, n), l1.start_offset()))?;
        let out = match (&p, s3) {
            (CpuStorage::F32(p), CpuStorage::F32(bias)) => {
                CpuStorage::F32(finish(p, cpu_slice(bias, l3, "conv3x3")?, (o, b, h, w), self.slope as f32))
            }
            (CpuStorage::F64(p), CpuStorage::F64(bias)) => {
                CpuStorage::F64(finish(p, cpu_slice(bias, l3, "conv3x3")?, (o, b, h, w), self.slope))
            }
            _ => candle_core::bail!("conv3x3: f32 or f64, all the same"),
        };
        Ok((out, Shape::from((o, b, h, w))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        taps: &Tensor,
        bias: &Tensor,
        res: &Tensor,
        g: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (o, b, h, w) = res.dims4()?;
        let (c, n) = (x.dim(0)?, b * h * w);
        let g = g.contiguous()?;
        let (gpre, gbias) = match res.dtype() {
            DType::F32 => {
                let (gp, gb) = with_f32(res, |y| with_f32(&g, |g| activation_bwd(y, g, o, self.slope as f32)))??;
                (Tensor::from_vec(gp, res.shape(), res.device())?, Tensor::from_vec(gb, bias.shape(), res.device())?)
            }
            _ => {
                let (y, gv) =
                    (res.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?, g.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?);
                let (gp, gb) = activation_bwd(&y, &gv, o, self.slope);
                (
                    Tensor::from_vec(gp, res.shape(), res.device())?.to_dtype(res.dtype())?,
                    Tensor::from_vec(gb, bias.shape(), res.device())?.to_dtype(res.dtype())?,
                )
            }
        };
        // The taps' products' gradient is the im2col of the output's: (9·O, N).
        let gp = im2col3x3(&gpre)?;
        let xf = x.reshape((c, n))?;
        let gtaps = over_pixels(&gp, &xf)?;
        let gx = taps.t()?.matmul(&gp)?.reshape((c, b, h, w))?;
        Ok((Some(gx), Some(gtaps), Some(gbias)))
    }
}

/// Pixels per block of [`over_pixels`]' split, at least.
const PIXELS_PER_BLOCK: usize = 4096;

/// `a · bᵀ` for `a` `(M, N)` and `b` `(C, N)` over a long N (the pixels of a batch): `(M, C)`.
/// Quick with its larger side as the rows of the result (`g · colsᵀ` with few rows was many
/// times slower than its transpose). The result is small and N long, so the product's own
/// threads find little to split in it: N is cut into one block per thread of the pool, the
/// blocks' products made side by side and summed in order (the same sum every run).
fn over_pixels(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    let n = a.dim(1)?;
    over_pixels_in(a, b, rayon::current_num_threads().min(n / PIXELS_PER_BLOCK).max(1))
}

/// [`over_pixels`] in `blocks` blocks of N.
pub(super) fn over_pixels_in(a: &Tensor, b: &Tensor, blocks: usize) -> Result<Tensor> {
    let (m, n) = a.dims2()?;
    let c = b.dim(0)?;
    let product = |a: &Tensor, b: &Tensor| -> Result<Tensor> {
        if m >= c {
            a.matmul(&b.t()?)
        } else {
            b.matmul(&a.t()?)?.t()?.contiguous()
        }
    };
    let blocks = blocks.clamp(1, n.max(1));
    if blocks == 1 {
        return product(a, b);
    }
    let parts: Vec<Result<Tensor>> = (0..blocks)
        .into_par_iter()
        .map(|i| {
            let (start, end) = (i * n / blocks, (i + 1) * n / blocks);
            product(&a.narrow(1, start, end - start)?, &b.narrow(1, start, end - start)?)
        })
        .collect();
    let mut parts = parts.into_iter();
    let first = parts.next().ok_or_else(|| candle_core::Error::Msg("over_pixels: no block".into()))??;
    parts.try_fold(first, |sum, part| sum + part?)
}
