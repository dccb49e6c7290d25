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
    /// How many leading components of the code (the PCA's, by variance) the decoder reads;
    /// `None`: all `z_dim` (files written before this option).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<usize>,
}

impl DecoderConfig {
    /// The default decoder for a frame resolution and code length.
    pub fn for_res(res: usize, z_dim: usize) -> Self {
        Self { z_dim, res, base_res: 4, field_res: 32, channels: vec![128, 64, 32, 16], field_scale: res as f32 / 16.0, inputs: None }
    }

    /// The number of code components the decoder reads.
    pub fn inputs(&self) -> usize {
        self.inputs.unwrap_or(self.z_dim).min(self.z_dim)
    }

    /// Checks the shape is buildable.
    pub fn validate(&self) -> std::result::Result<(), super::ShapeError> {
        let blocks = self.channels.len().saturating_sub(1);
        if self.channels.is_empty() || self.base_res << blocks != self.field_res {
            return Err(super::ShapeError(format!("decoder: base_res {} · 2^{blocks} != field_res {}", self.base_res, self.field_res)));
        }
        if self.inputs == Some(0) {
            return Err(super::ShapeError("decoder: reads no code component (inputs 0)".into()));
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
        let fc = linear(cfg.inputs(), c[0] * cfg.base_res * cfg.base_res, vb.pp("fc"))?;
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

    /// The leading components the decoder reads: `(B, z_dim)` → `(B, inputs)`.
    fn read(&self, z: &Tensor) -> Result<Tensor> {
        let m = self.cfg.inputs();
        if m < z.dim(1)? {
            z.narrow(1, 0, m)
        } else {
            Ok(z.clone())
        }
    }

    /// The field at its native resolution: `(B, z_dim)` → `(B, 2, field_res, field_res)`.
    pub fn forward_low(&self, z: &Tensor) -> Result<Tensor> {
        let b = z.dim(0)?;
        let z = self.read(z)?;
        let s = self.cfg.base_res;
        // Channel-major (C, B, H, W) between layers: see `Conv3x3`.
        let mut h = z.apply(&self.fc)?.reshape((b, self.cfg.channels[0], s, s))?.transpose(0, 1)?.contiguous()?;
        h = candle_nn::ops::leaky_relu(&h, 0.2)?;
        for (up, conv) in &self.ups {
            h = conv.forward_leaky(&up.forward(&h)?, 0.2)?;
        }
        h.apply(&self.out)?.transpose(0, 1)?.contiguous()? * f64::from(self.cfg.field_scale)
    }

    /// Vector–Jacobian products of the low-resolution field at one code: for scaled code `z`
    /// `(1, z_dim)` and cotangents `g` `(B, 2, field_res, field_res)`: the field
    /// `forward_low(z)` and `(B, z_dim)` whose row b is `∂⟨g_b, forward_low(z)⟩/∂z`. One forward pass at batch 1, then the
    /// layers' input gradients for all B cotangents at once; the weights are constants, so
    /// none of their gradients is computed (candle's autograd would compute them all). With the
    /// rows of a Jacobian as cotangents this gives that Jacobian (the pose solver).
    pub fn vjp_low(&self, z: &Tensor, g: &Tensor) -> Result<(Tensor, Tensor)> {
        let s = self.cfg.base_res;
        let c0 = self.cfg.channels[0];
        let slope = |pre: &Tensor| -> Result<Tensor> { (pre.ge(0.0)?.to_dtype(pre.dtype())? * 0.8)? + 0.2 };
        // Forward at batch 1, keeping each LeakyReLU's slope (C, 1, H, W).
        let h0 = self.read(z)?.apply(&self.fc)?.reshape((1, c0, s, s))?.transpose(0, 1)?.contiguous()?;
        let mut slopes = vec![slope(&h0)?];
        let mut h = candle_nn::ops::leaky_relu(&h0, 0.2)?;
        for (up, conv) in &self.ups {
            let pre = up.forward(&h)?.apply(conv)?;
            slopes.push(slope(&pre)?);
            h = candle_nn::ops::leaky_relu(&pre, 0.2)?;
        }
        let field = (h.apply(&self.out)?.transpose(0, 1)?.contiguous()? * f64::from(self.cfg.field_scale))?;
        // Backward for the B cotangents, channel-major (C, B, H, W) like the forward.
        let mut g = (g.transpose(0, 1)?.contiguous()? * f64::from(self.cfg.field_scale))?;
        g = self.out.vjp_input(&g)?;
        for ((up, conv), slope) in self.ups.iter().zip(&slopes[1..]).rev() {
            g = conv.vjp_input(&g.broadcast_mul(slope)?)?;
            g = up.vjp(&g)?;
        }
        let g = g.broadcast_mul(&slopes[0])?;
        let b = g.dim(1)?;
        let g = g.transpose(0, 1)?.contiguous()?.reshape((b, c0 * s * s))?;
        let gz = g.matmul(self.fc.weight())?;
        // The components the decoder does not read have no effect: zero gradient.
        let rest = z.dim(1)?.saturating_sub(gz.dim(1)?);
        let gz = if rest > 0 { Tensor::cat(&[gz.clone(), Tensor::zeros((b, rest), gz.dtype(), gz.device())?], 1)? } else { gz };
        Ok((field, gz))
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

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::VarMap;

    /// The vector–Jacobian products equal candle's autograd gradients, row by row: reading the
    /// whole code, and reading its first 3 components only (the others then change nothing and
    /// have zero gradient, as autograd through the narrowed input also finds).
    #[test]
    fn vjp_matches_autograd() -> Result<()> {
        let dev = Device::Cpu;
        for inputs in [None, Some(3)] {
            let vars = VarMap::new();
            let cfg = DecoderConfig { z_dim: 5, res: 16, base_res: 2, field_res: 8, channels: vec![8, 4, 4], field_scale: 1.5, inputs };
            let dec = Decoder::new(&cfg, VarBuilder::from_varmap(&vars, DType::F32, &dev))?;
            for (name, var) in crate::model::init::sorted_vars(&vars) {
                // Non-zero biases, so that some LeakyReLU inputs are negative and some positive.
                if name.ends_with("bias") {
                    var.set(&Tensor::randn(0f32, 0.5, var.shape(), &dev)?)?;
                }
            }
            let z = Var::from_tensor(&Tensor::randn(0f32, 1.0, (1, 5), &dev)?)?;
            let g = Tensor::randn(0f32, 1.0, (3, 2, 8, 8), &dev)?;
            let (field, ours) = dec.vjp_low(z.as_tensor(), &g)?;
            assert_eq!(ours.dims(), &[3, 5]);
            let forward = dec.forward_low(z.as_tensor())?;
            assert!((&field - &forward)?.abs()?.max_all()?.to_scalar::<f32>()? < 1e-6);
            for b in 0..3 {
                let grads = forward.broadcast_mul(&g.narrow(0, b, 1)?)?.sum_all()?.backward()?;
                let want = grads.get(z.as_tensor()).ok_or_else(|| candle_core::Error::msg("no gradient"))?;
                let got = ours.narrow(0, b, 1)?;
                let scale = want.abs()?.max_all()?.to_scalar::<f32>()?.max(1e-3);
                let d = (got - want)?.abs()?.max_all()?.to_scalar::<f32>()?;
                assert!(d < 1e-4 * scale, "{inputs:?}, row {b}: differs by {d} (scale {scale})");
            }
            if inputs.is_some() {
                let tail = ours.narrow(1, 3, 2)?.abs()?.max_all()?.to_scalar::<f32>()?;
                assert_eq!(tail, 0.0);
                let moved = (z.as_tensor() + Tensor::new(&[[0f32, 0.0, 0.0, 2.0, -3.0]], &dev)?)?;
                let d = (dec.forward_low(&moved)? - &forward)?.abs()?.max_all()?.to_scalar::<f32>()?;
                assert_eq!(d, 0.0, "components past the first 3 changed the field");
            }
        }
        Ok(())
    }
}
