//! The in-between refiner ρ (after Texler et al. 2020's patch-trained
//! networks): a small fully convolutional network that looks at the two keys as the warp placed
//! them on an in-between, `W_A` and `W_B`, and at t, and corrects their blend:
//!
//! `ρ(W_A, W_B, t) = W_A + σ(logit t + m)·(W_B − W_A) + r`,
//!
//! where the network's four output channels are a per-pixel mask offset `m` (which key to
//! trust where they disagree: a sharp choice instead of a ghosting average) and an RGB residual
//! `r`. Its last layer starts at zero, so an untrained ρ is exactly the warp's (1 − t, t)
//! blend.
//!
//! Measured on the demo's held-out gaps (`docs/methods.md`): within noise of the plain blend, so
//! it is an option, not the default. A variant that also saw the keys warped by the manifold
//! alone (before the flow refinement) learned to trust them — on training frames the manifold is
//! accurate — and failed badly on a held-out gap whose motion the manifold never saw. It is
//! trained on the clip itself (random 32-px patches of in-betweens of training frames,
//! `crate::inbetween::refine`), so it learns this character's appearance, not a generic prior.
//! Layers keep the channel-major `(C, B, H, W)` layout of [`crate::model::conv`].

use candle_core::{DType, Device, Module, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::model::conv::Conv3x3;

/// Shape of ρ. Stored in the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefinerConfig {
    /// Channels of the hidden layers.
    pub width: usize,
    /// Hidden 3×3 layers (the receptive field is 2·(hidden + 1) + 1 pixels).
    pub hidden: usize,
}

impl Default for RefinerConfig {
    fn default() -> Self {
        Self { width: 24, hidden: 3 }
    }
}

impl RefinerConfig {
    pub fn validate(&self) -> std::result::Result<(), crate::model::ShapeError> {
        if self.width == 0 || self.width > 256 || self.hidden > 16 {
            return Err(crate::model::ShapeError(format!(
                "refiner: width {} and {} hidden layers (width 1–256, at most 16 layers)",
                self.width, self.hidden
            )));
        }
        Ok(())
    }
}

/// Input channels: W_A, W_B (RGB each), t.
const INPUTS: usize = 7;
/// Output channels: m, r (RGB).
const OUTPUTS: usize = 4;

/// ρ as a candle module on channel-major tensors: `(7, B, H, W)` → `(3, B, H, W)`.
#[derive(Debug, Clone)]
pub struct Refiner {
    layers: Vec<Conv3x3>,
    out: Conv3x3,
}

impl Refiner {
    #[allow(clippy::needless_pass_by_value, reason = "candle's convention: a module's `new` takes its VarBuilder by value")]
    pub fn new(cfg: &RefinerConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate().map_err(candle_core::Error::msg)?;
        let mut layers = Vec::new();
        let mut prev = INPUTS;
        for i in 0..=cfg.hidden {
            layers.push(Conv3x3::new(prev, cfg.width, vb.pp(format!("layer{i}")))?);
            prev = cfg.width;
        }
        let out = Conv3x3::new(prev, OUTPUTS, vb.pp("out"))?;
        Ok(Self { layers, out })
    }

    /// Builds ρ on a fresh `VarMap`, seeded, with its output layer at zero (the identity blend).
    pub fn seeded(cfg: &RefinerConfig, seed: u64) -> Result<(VarMap, Self)> {
        let vars = VarMap::new();
        let net = Self::new(cfg, VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu))?;
        crate::model::init::seed_vars(&vars, seed, &["out."], 0.0)?;
        Ok((vars, net))
    }

    /// Runs ρ on channel-major inputs `(3, B, H, W)` and weights `t` (one per batch item, in
    /// (0, 1)).
    pub fn refine(&self, wa: &Tensor, wb: &Tensor, t: &[f32]) -> Result<Tensor> {
        let (_, b, h, w) = wa.dims4()?;
        if t.len() != b {
            candle_core::bail!("refiner: {} weights for a batch of {b}", t.len());
        }
        let dev = wa.device();
        let tt = Tensor::from_vec(t.iter().flat_map(|&t| std::iter::repeat_n(t, h * w)).collect::<Vec<f32>>(), (1, b, h, w), dev)?;
        let logit: Vec<f32> = t.iter().map(|&t| (t.clamp(1e-4, 1.0 - 1e-4) / (1.0 - t.clamp(1e-4, 1.0 - 1e-4))).ln()).collect();
        let logit = Tensor::from_vec(logit, (1, b, 1, 1), dev)?;
        let mut x = Tensor::cat(&[wa, wb, &tt], 0)?;
        for layer in &self.layers {
            x = layer.forward_leaky(&x, 0.2)?;
        }
        let o = self.out.forward(&x)?;
        let mask = candle_nn::ops::sigmoid(&o.narrow(0, 0, 1)?.broadcast_add(&logit)?)?;
        (wa + mask.broadcast_mul(&(wb - wa)?)?)? + o.narrow(0, 1, 3)?
    }

    /// Refines one in-between: planar `3 × res × res` keys as the warp placed them, weight t;
    /// the result is clamped to [0, 1].
    pub fn refine_frame(&self, wa: &[f32], wb: &[f32], t: f32, res: usize) -> Result<Vec<f32>> {
        let dev = Device::Cpu;
        let (a, b) = (Tensor::from_slice(wa, (3, 1, res, res), &dev)?, Tensor::from_slice(wb, (3, 1, res, res), &dev)?);
        let out: Vec<f32> = self.refine(&a, &b, &[t])?.flatten_all()?.to_vec1()?;
        Ok(out.into_iter().map(|v| v.clamp(0.0, 1.0)).collect())
    }
}

/// 2×2 average pooling of `(C, B, H, W)` (H and W even) and its nearest-neighbour expansion.
fn down_up(x: &Tensor) -> Result<(Tensor, Tensor)> {
    let (c, b, h, w) = x.dims4()?;
    let down = x.reshape((c, b, h / 2, 2, w / 2, 2))?.mean(5)?.mean(3)?;
    let up = down.reshape((c, b, h / 2, 1, w / 2, 1))?.repeat((1, 1, 1, 2, 1, 2))?.reshape((c, b, h, w))?;
    Ok((down, up))
}

/// Mean L1 plus the mean L1 of every band of a Laplacian pyramid (`levels` bands, each octave
/// weighted equally, the last band the low-pass residual): `(C, B, H, W)`, H and W divisible
/// by 2^levels.
pub fn pyramid_l1(out: &Tensor, target: &Tensor, levels: usize) -> Result<Tensor> {
    let mut loss = (out - target)?.abs()?.mean_all()?;
    let (mut a, mut b) = (out.clone(), target.clone());
    for _ in 0..levels {
        let (da, ua) = down_up(&a)?;
        let (db, ub) = down_up(&b)?;
        let band = ((&a - &ua)? - (&b - &ub)?)?.abs()?.mean_all()?;
        loss = (loss + band)?;
        (a, b) = (da, db);
    }
    loss + (a - b)?.abs()?.mean_all()?
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untrained_refiner_is_the_blend_and_pyramid_loss_is_zero_on_equal_images() -> Result<()> {
        let (_, net) = Refiner::seeded(&RefinerConfig::default(), 3)?;
        let res = 8;
        let a: Vec<f32> = (0..3 * res * res).map(|i| (i % 7) as f32 / 7.0).collect();
        let b: Vec<f32> = (0..3 * res * res).map(|i| (i % 5) as f32 / 5.0).collect();
        let got = net.refine_frame(&a, &b, 0.3, res)?;
        for ((g, p), q) in got.iter().zip(&a).zip(&b) {
            assert!((g - (0.7 * p + 0.3 * q)).abs() < 1e-5, "{g} vs {}", 0.7 * p + 0.3 * q);
        }
        let t = Tensor::from_slice(&a, (3, 1, res, res), &Device::Cpu)?;
        assert!(pyramid_l1(&t, &t, 3)?.to_scalar::<f32>()?.abs() < 1e-9);
        // A constant offset of 0.1 is in the L1 term and in the low-pass residual only.
        let u = (&t + 0.1)?;
        let l = pyramid_l1(&u, &t, 3)?.to_scalar::<f32>()?;
        assert!((l - 0.2).abs() < 1e-5, "{l}");
        Ok(())
    }
}
