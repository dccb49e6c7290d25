//! The warp loss (paper §3.2): for a window of consecutive frames f₀…fₙ with fields xᵢ,
//! the mean L1 error of three reconstructions of fᵢ₊₁:
//! - pairwise: D(fᵢ, xᵢ₊₁ − xᵢ);
//! - summed from the first frame: D(f₀, xᵢ₊₁ − x₀);
//! - composed: the pairwise warps applied one after another starting from f₀.
//!
//! The three terms are averaged with equal weight. Training computes them with one custom op
//! (`super::loss_op`); [`warp_loss_graph`] builds the same terms from tensor ops, the
//! reference the op is tested against.

use candle_core::{Result, Tensor};

use super::loss_op::warp_loss_terms;
use crate::model::warp_op::warp_fast as warp;

/// The three terms of the loss, each a scalar tensor.
pub struct LossTerms {
    pub pairwise: Tensor,
    pub summed: Tensor,
    pub composed: Tensor,
}

impl LossTerms {
    pub fn total(&self) -> Result<Tensor> {
        ((&self.pairwise + &self.summed)? + &self.composed)? / 3.0
    }
}

/// `frames` `(n, C, H, W)` in [0, 1] and `fields` `(n, 2, H, W)`, n ≥ 2.
pub fn warp_loss(frames: &Tensor, fields: &Tensor) -> Result<LossTerms> {
    let terms = warp_loss_terms(frames, fields)?;
    Ok(LossTerms { pairwise: terms.get(0)?, summed: terms.get(1)?, composed: terms.get(2)? })
}

/// [`warp_loss`] from tensor ops (warps, differences, `abs`, means).
pub fn warp_loss_graph(frames: &Tensor, fields: &Tensor) -> Result<LossTerms> {
    let n = frames.dim(0)?;
    if n < 2 {
        candle_core::bail!("warp loss needs at least 2 frames, got {n}");
    }
    let prev = frames.narrow(0, 0, n - 1)?;
    let next = frames.narrow(0, 1, n - 1)?;
    let steps = (fields.narrow(0, 1, n - 1)? - fields.narrow(0, 0, n - 1)?)?;
    let pairwise = (warp(&prev, &steps)? - &next)?.abs()?.mean_all()?;
    let from_first = fields.narrow(0, 1, n - 1)?.broadcast_sub(&fields.narrow(0, 0, 1)?)?;
    let summed = (warp(&frames.narrow(0, 0, 1)?, &from_first)? - &next)?.abs()?.mean_all()?;
    let mut g = frames.narrow(0, 0, 1)?;
    let mut composed_frames = Vec::with_capacity(n - 1);
    for i in 0..n - 1 {
        g = warp(&g, &steps.narrow(0, i, 1)?)?;
        composed_frames.push(g.clone());
    }
    let composed = (Tensor::cat(&composed_frames, 0)? - &next)?.abs()?.mean_all()?;
    Ok(LossTerms { pairwise, summed, composed })
}

/// Frames `(n, H, W, 3)` u8 interleaved → `(n, 3, H, W)` f32 in [0, 1].
pub fn frames_tensor(pixels: &[u8], n: usize, res: usize) -> Result<Tensor> {
    use rayon::prelude::*;
    let plane = res * res;
    if pixels.len() != n * plane * 3 {
        candle_core::bail!("frames: {} bytes for {n} frames of {res}² RGB", pixels.len());
    }
    // One pass, a frame per task (candle's conversion, scaling and strided permute were four
    // passes, the last a scalar strided copy): the values of `to_dtype`, then `affine`.
    let (mul, add) = ((1.0f64 / 255.0) as f32, 0.0f32);
    let mut out = vec![0f32; n * 3 * plane];
    out.par_chunks_mut(3 * plane).zip(pixels.par_chunks(3 * plane)).for_each(|(o, px)| {
        let (r, gb) = o.split_at_mut(plane);
        let (g, b) = gb.split_at_mut(plane);
        for (k, p) in px.chunks_exact(3).enumerate() {
            r[k] = f32::from(p[0]) * mul + add;
            g[k] = f32::from(p[1]) * mul + add;
            b[k] = f32::from(p[2]) * mul + add;
        }
    });
    Tensor::from_vec(out, (n, 3, res, res), &candle_core::Device::Cpu)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The frames tensor is candle's u8 → f32, ×1/255, HWC → CHW composition, bit for bit; a
    /// buffer of the wrong length is refused.
    #[test]
    fn frames_tensor_equals_the_candle_ops() -> Result<()> {
        let (n, res) = (3, 5);
        let px: Vec<u8> = (0..n * res * res * 3).map(|k| ((k * 97 + 13) % 256) as u8).collect();
        let want = Tensor::from_slice(&px, (n, res, res, 3), &candle_core::Device::Cpu)?
            .to_dtype(candle_core::DType::F32)?
            .affine(1.0 / 255.0, 0.0)?
            .permute((0, 3, 1, 2))?
            .contiguous()?;
        let got = frames_tensor(&px, n, res)?;
        assert_eq!(got.dims(), want.dims());
        let bits = |t: &Tensor| -> Result<Vec<u32>> { Ok(t.flatten_all()?.to_vec1::<f32>()?.iter().map(|v| v.to_bits()).collect()) };
        assert_eq!(bits(&got)?, bits(&want)?);
        assert!(frames_tensor(&px[1..], n, res).is_err());
        Ok(())
    }
}
