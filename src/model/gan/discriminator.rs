//! The discriminator (paper §4.1): the generator's encoder architecture applied to an RGB
//! frame — 3×3 convs with 2×2 average pooling down to field resolution and below — then a
//! global average and one logit. In this codebase's convention a logit near 0 probability
//! means "real" (real labels ~ U[0, 0.1]).

use candle_core::{Module, Result, Tensor};
use candle_nn::{linear, Linear, VarBuilder};

use super::{down2, GeneratorConfig};
use crate::model::conv::Conv3x3;

/// `(B, 3, res, res)` → `(B,)` logits.
#[derive(Debug, Clone)]
pub struct Discriminator {
    convs: Vec<Conv3x3>,
    head: Linear,
}

impl Discriminator {
    /// Mirrors γ: the up-block channels in reverse from full resolution to field resolution,
    /// then the encoder's.
    #[allow(clippy::needless_pass_by_value, reason = "candle's convention: a module's `new` takes its VarBuilder by value")]
    pub fn new(cfg: &GeneratorConfig, vb: VarBuilder) -> Result<Self> {
        let mut chans: Vec<usize> = cfg.up.iter().rev().copied().collect();
        chans.extend(cfg.enc.iter().copied());
        let mut convs = Vec::new();
        let mut prev = 3;
        for (i, &c) in chans.iter().enumerate() {
            convs.push(Conv3x3::new(prev, c, vb.pp(format!("conv{i}")))?);
            prev = c;
        }
        let head = linear(prev, 1, vb.pp("head"))?;
        Ok(Self { convs, head })
    }
}

impl Module for Discriminator {
    fn forward(&self, frames: &Tensor) -> Result<Tensor> {
        let mut h = frames.transpose(0, 1)?.contiguous()?;
        for (i, conv) in self.convs.iter().enumerate() {
            if i > 0 {
                h = down2(&h)?;
            }
            h = conv.forward_leaky(&h, 0.2)?;
        }
        // (C, B, h, w) → (B, C) by global averaging.
        let pooled = h.mean(3)?.mean(2)?.t()?;
        pooled.apply(&self.head)?.squeeze(1)
    }
}
