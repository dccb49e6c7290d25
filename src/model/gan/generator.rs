//! The generator γ: x → frame (paper §3.3). Input is the decoder's field at its native
//! resolution (`2 × field_res²`, divided by the decoder's field scale): the full-size field is
//! only its bilinear upsampling, so nothing is lost. An encoder–decoder with skip connections
//! (U-Net style) works at field resolution and below, then upsampling blocks with few channels
//! bring the picture to frame size; a sigmoid gives RGB in [0, 1].

use candle_core::{Module, Result, Tensor};
use serde::{Deserialize, Serialize};

use super::down2;
use crate::model::conv::Conv3x3;
use crate::model::upsample::Upsampler;

/// Shape of γ. Stored in the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneratorConfig {
    pub field_res: usize,
    pub res: usize,
    /// Encoder channels at field_res, field_res/2, …
    pub enc: Vec<usize>,
    /// Channels of the upsampling blocks from field_res·2 up to res.
    pub up: Vec<usize>,
    /// Divides the input field (the decoder's `field_scale`).
    pub field_scale: f32,
}

impl GeneratorConfig {
    /// Default γ for a decoder's field resolution and frame resolution.
    pub fn for_res(field_res: usize, res: usize, field_scale: f32) -> Self {
        let mut up = Vec::new();
        let mut side = field_res;
        let mut c = 16;
        while side < res {
            up.push(c);
            c = (c / 2).max(8);
            side *= 2;
        }
        Self { field_res, res, enc: vec![16, 32, 64], up, field_scale }
    }

    pub fn validate(&self) -> std::result::Result<(), crate::model::ShapeError> {
        if self.enc.len() < 2 || self.field_res >> (self.enc.len() - 1) < 2 || self.field_res << self.up.len() != self.res {
            return Err(crate::model::ShapeError(format!(
                "generator: field {} with {} encoder levels and {} up blocks cannot make {}²",
                self.field_res,
                self.enc.len(),
                self.up.len(),
                self.res
            )));
        }
        Ok(())
    }
}

/// γ as a candle module: `(B, 2, field_res, field_res)` → `(B, 3, res, res)`.
#[derive(Debug, Clone)]
pub struct Generator {
    cfg: GeneratorConfig,
    enc: Vec<Conv3x3>,
    dec: Vec<(Upsampler, Conv3x3)>,
    up: Vec<(Upsampler, Conv3x3)>,
    out: Conv3x3,
}

impl Generator {
    #[allow(clippy::needless_pass_by_value, reason = "candle's convention: a module's `new` takes its VarBuilder by value")]
    pub fn new(cfg: &GeneratorConfig, vb: candle_nn::VarBuilder) -> Result<Self> {
        cfg.validate().map_err(candle_core::Error::msg)?;
        let dev = vb.device().clone();
        let e = &cfg.enc;
        let mut enc = Vec::new();
        let mut prev = 2;
        for (i, &c) in e.iter().enumerate() {
            enc.push(Conv3x3::new(prev, c, vb.pp(format!("enc{i}")))?);
            prev = c;
        }
        // Decoder: from the bottleneck back to field_res, concatenating the skip at each level.
        let mut dec = Vec::new();
        for i in (0..e.len() - 1).rev() {
            let side = cfg.field_res >> i;
            dec.push((
                Upsampler::new((side / 2, side / 2), (side, side), &dev)?,
                Conv3x3::new(prev + e[i], e[i], vb.pp(format!("dec{i}")))?,
            ));
            prev = e[i];
        }
        let mut up = Vec::new();
        let mut side = cfg.field_res;
        for (i, &c) in cfg.up.iter().enumerate() {
            up.push((Upsampler::new((side, side), (2 * side, 2 * side), &dev)?, Conv3x3::new(prev, c, vb.pp(format!("up{i}")))?));
            prev = c;
            side *= 2;
        }
        let out = Conv3x3::new(prev, 3, vb.pp("out"))?;
        Ok(Self { cfg: cfg.clone(), enc, dec, up, out })
    }

    pub fn config(&self) -> &GeneratorConfig {
        &self.cfg
    }
}

impl Module for Generator {
    fn forward(&self, field: &Tensor) -> Result<Tensor> {
        let x = (field.transpose(0, 1)?.contiguous()? / f64::from(self.cfg.field_scale))?;
        let mut skips = Vec::new();
        let mut h = x;
        for (i, conv) in self.enc.iter().enumerate() {
            if i > 0 {
                h = down2(&h)?;
            }
            h = conv.forward_leaky(&h, 0.2)?;
            skips.push(h.clone());
        }
        skips.pop();
        for (upsample, conv) in &self.dec {
            let skip = skips.pop().ok_or_else(|| candle_core::Error::msg("generator: missing skip"))?;
            h = conv.forward_leaky(&Tensor::cat(&[&upsample.forward(&h)?, &skip], 0)?, 0.2)?;
        }
        for (upsample, conv) in &self.up {
            h = conv.forward_leaky(&upsample.forward(&h)?, 0.2)?;
        }
        candle_nn::ops::sigmoid(&h.apply(&self.out)?)?.transpose(0, 1)?.contiguous()
    }
}
