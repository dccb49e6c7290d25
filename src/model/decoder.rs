//! The decoder χ: z → x, from a manifold code to a 2-channel configuration field (paper §3.1).
//!
//! A linear layer lifts z to a `c₀ × 4 × 4` feature map; blocks of (bilinear ×2 upsample,
//! 3×3 conv, LeakyReLU) grow it to the field resolution; a last 3×3 conv gives the two field
//! channels in pixels. Displacement fields are smooth, so the net predicts them at a reduced
//! resolution (32² by default) and [`Upsampler`] brings them to the frame size with a
//! differentiable bilinear upsample. This keeps training fast on a CPU. Convolutions and
//! upsampling are written as matrix products ([`Conv3x3`], [`Upsampler`]) because candle's
//! CPU `conv2d` backward and `upsample_nearest2d` backward are several times slower.

use candle_core::{Module, Result, Tensor};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use super::conv::Conv3x3;
use super::upsample::Upsampler;

/// Shape of the decoder. Stored in the model file; a file with another shape is refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecoderConfig {
    /// Length of the input code |Z|.
    pub z_dim: usize,
    /// Frame resolution (square) the field is upsampled to.
    pub res: usize,
    /// Side of the first feature map.
    pub base_res: usize,
    /// Side of the predicted field before upsampling (`base_res · 2^blocks`).
    pub field_res: usize,
    /// Channels of the first feature map and after each upsampling block.
    pub channels: Vec<usize>,
    /// Pixels per unit of the last layer's output.
    pub field_scale: f32,
}

impl DecoderConfig {
    /// The default decoder for a frame resolution and code length.
    pub fn for_res(res: usize, z_dim: usize) -> Self {
        Self { z_dim, res, base_res: 4, field_res: 32, channels: vec![128, 64, 32, 16], field_scale: res as f32 / 16.0 }
    }

    /// Checks the shape is buildable.
    pub fn validate(&self) -> std::result::Result<(), super::ShapeError> {
        let blocks = self.channels.len().saturating_sub(1);
        if self.channels.is_empty() || self.base_res << blocks != self.field_res {
            return Err(super::ShapeError(format!("decoder: base_res {} · 2^{blocks} != field_res {}", self.base_res, self.field_res)));
        }
        if self.field_res > self.res || self.z_dim == 0 {
            return Err(super::ShapeError(format!("decoder: field_res {} > res {} or z_dim 0", self.field_res, self.res)));
        }
        Ok(())
    }
}

/// χ as a candle module. Weights are named `fc`, `up{i}`, `out`.
#[derive(Debug, Clone)]
pub struct Decoder {
    cfg: DecoderConfig,
    fc: Linear,
    ups: Vec<(Upsampler, Conv3x3)>,
    out: Conv3x3,
    upsampler: Upsampler,
}

impl Decoder {
    #[allow(clippy::needless_pass_by_value, reason = "candle's convention: a module's `new` takes its VarBuilder by value")]
    pub fn new(cfg: &DecoderConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate().map_err(candle_core::Error::msg)?;
        let c = &cfg.channels;
        let fc = linear(cfg.z_dim, c[0] * cfg.base_res * cfg.base_res, vb.pp("fc"))?;
        let ups = (0..c.len() - 1)
            .map(|i| {
                let side = cfg.base_res << i;
                Ok((
                    Upsampler::new((side, side), (2 * side, 2 * side), vb.device())?,
                    Conv3x3::new(c[i], c[i + 1], vb.pp(format!("up{i}")))?,
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        let out = Conv3x3::new(c[c.len() - 1], 2, vb.pp("out"))?;
        let upsampler = Upsampler::new((cfg.field_res, cfg.field_res), (cfg.res, cfg.res), vb.device())?;
        Ok(Self { cfg: cfg.clone(), fc, ups, out, upsampler })
    }

    pub fn config(&self) -> &DecoderConfig {
        &self.cfg
    }

    /// The field at its native resolution: `(B, z_dim)` → `(B, 2, field_res, field_res)`.
    pub fn forward_low(&self, z: &Tensor) -> Result<Tensor> {
        let b = z.dim(0)?;
        let s = self.cfg.base_res;
        // Channel-major (C, B, H, W) between layers: see `Conv3x3`.
        let mut h = z.apply(&self.fc)?.reshape((b, self.cfg.channels[0], s, s))?.transpose(0, 1)?.contiguous()?;
        h = candle_nn::ops::leaky_relu(&h, 0.2)?;
        for (up, conv) in &self.ups {
            h = candle_nn::ops::leaky_relu(&up.forward(&h)?.apply(conv)?, 0.2)?;
        }
        h.apply(&self.out)?.transpose(0, 1)?.contiguous()? * f64::from(self.cfg.field_scale)
    }

    /// Upsamples a low-resolution field to frame size.
    pub fn upsample(&self, low: &Tensor) -> Result<Tensor> {
        self.upsampler.forward(low)
    }
}

impl Module for Decoder {
    /// `(B, z_dim)` → `(B, 2, res, res)`, in pixels.
    fn forward(&self, z: &Tensor) -> Result<Tensor> {
        self.upsample(&self.forward_low(z)?)
    }
}
