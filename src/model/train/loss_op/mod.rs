//! The warp loss of a window (see [`super::loss`]) as one candle custom op: the three L1 terms
//! computed in single passes over the pixels, and their gradient with respect to the fields
//! written directly, instead of ~20 full-resolution tensor ops (warps, differences, `abs`,
//! means, a `cat` of the composed frames) whose intermediates the graph keeps for backward.
//!
//! Same arithmetic as the graph: the bilinear warp of [`crate::model::warp_op`] (clamped
//! borders, no derivative where the unclamped position leaves the image), `abs`'s derivative
//! +1 at 0 as candle's, each term the mean over `(n − 1)·C·H·W` values. The pairwise and
//! summed terms of different frames run in parallel, beside the composed chain (sequential by
//! nature: each warp samples the previous one). When the fields are tracked, the forward pass
//! also makes the pairwise and summed terms' gradients (at unit scale, in the same pass as
//! their values), so the backward pass only scales them and runs the composed chain back, each
//! of its warps cut into bands of rows made side by side. Frames are data: no gradient flows
//! to them. The loops over each image run a row at a time ([`super::warp_rows`]).

mod passes;
#[cfg(test)]
mod tests;

use candle_core::{CpuStorage, CustomOp2, DType, Layout, Result, Shape, Tensor};

use crate::model::{cpu_slice, with_f32};

/// The three terms `[pairwise, summed, composed]` of the warp loss of `frames` `(n, C, H, W)`
/// by `fields` `(n, 2, H, W)`, as a `(3,)` tensor differentiable in `fields`.
pub fn warp_loss_terms(frames: &Tensor, fields: &Tensor) -> Result<Tensor> {
    let op = WarpLossOp { gradients: fields.track_op(), ..WarpLossOp::default() };
    frames.contiguous()?.apply_op2(&fields.contiguous()?, op)
}

/// What the forward pass keeps for the backward pass, which otherwise computes it again (see
/// [`Kept`]); `gradients`: whether to make the direct terms' gradients (the fields are
/// tracked, so a backward pass may follow).
#[derive(Default)]
struct WarpLossOp {
    gradients: bool,
    kept32: std::sync::Mutex<Option<Kept<f32>>>,
    kept64: std::sync::Mutex<Option<Kept<f64>>>,
}

/// The forward pass's by-products: `chain`, the composed chain's frames g₁ … gₙ₋₁ (31
/// sequential warps of a batch of 32); `direct`, when made, per frame i of n − 1 the gradients
/// of the pairwise and then of the summed term's Σ|D − target| with respect to their steps
/// (2 × HW each).
struct Kept<T> {
    chain: Vec<T>,
    direct: Option<Vec<T>>,
}

#[derive(Clone, Copy)]
pub(super) struct Dims {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
}

impl Dims {
    fn hw(self) -> usize {
        self.h * self.w
    }

    /// Number of values each term averages.
    fn count(self) -> f64 {
        ((self.n - 1) * self.c * self.hw()) as f64
    }
}

fn dims(frames: &Shape, fields: &Shape) -> Result<Dims> {
    let (n, c, h, w) = frames.dims4()?;
    let (nf, two, fh, fw) = fields.dims4()?;
    if nf != n || two != 2 || fh != h || fw != w {
        candle_core::bail!("warp loss: fields {:?} do not match frames {:?}", fields.dims(), frames.dims());
    }
    if n < 2 || h < 2 || w < 2 {
        candle_core::bail!("warp loss needs at least 2 frames of at least 2x2, got {:?}", frames.dims());
    }
    Ok(Dims { n, c, h, w })
}

impl CustomOp2 for WarpLossOp {
    fn name(&self) -> &'static str {
        "warp-loss"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = dims(l1.shape(), l2.shape())?;
        let out = match (s1, s2) {
            (CpuStorage::F32(a), CpuStorage::F32(f)) => {
                let (terms, kept) = passes::forward(d, cpu_slice(a, l1, "warp loss")?, cpu_slice(f, l2, "warp loss")?, self.gradients);
                *self.kept32.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))? = Some(kept);
                CpuStorage::F32(terms.map(|v| v as f32).to_vec())
            }
            (CpuStorage::F64(a), CpuStorage::F64(f)) => {
                let (terms, kept) = passes::forward(d, cpu_slice(a, l1, "warp loss")?, cpu_slice(f, l2, "warp loss")?, self.gradients);
                *self.kept64.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))? = Some(kept);
                CpuStorage::F64(terms.to_vec())
            }
            _ => candle_core::bail!("warp loss: frames and fields must both be f32 or both f64"),
        };
        Ok((out, Shape::from(3)))
    }

    fn bwd(&self, frames: &Tensor, fields: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let d = dims(frames.shape(), fields.shape())?;
        let g = match frames.dtype() {
            DType::F32 => {
                let gr: Vec<f32> = grad.to_vec1()?;
                let kept = self.kept32.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))?;
                let out = with_f32(frames, |frames| {
                    with_f32(fields, |fields| passes::backward(d, frames, fields, [gr[0], gr[1], gr[2]], kept.as_ref()))
                })??;
                Tensor::from_vec(out, fields.shape(), fields.device())?
            }
            _ => {
                let gr: Vec<f64> = grad.to_vec1()?;
                let kept = self.kept64.lock().map_err(|_| candle_core::Error::msg("warp loss: poisoned cache"))?;
                let out = passes::backward(
                    d,
                    &frames.flatten_all()?.to_vec1::<f64>()?,
                    &fields.flatten_all()?.to_vec1::<f64>()?,
                    [gr[0], gr[1], gr[2]],
                    kept.as_ref(),
                );
                Tensor::from_vec(out, fields.shape(), fields.device())?
            }
        };
        Ok((None, Some(g)))
    }
}
