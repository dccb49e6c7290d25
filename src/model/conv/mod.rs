//! A 3×3 convolution (stride 1, zero padding 1) on channel-major tensors `(C, B, H, W)`,
//! written as one matrix product per layer so that its backward pass is matrix products too.
//!
//! candle's CPU `conv2d` backward (a `conv_transpose2d` for the input and a batch-transposed
//! `conv2d` for the kernel) was many times slower than the forward here, and most of a
//! training step went to the decoder's convolutions. The layer is computed taps
//! first: `P = T · x`, the `(9·O × C)` tap weights times the input `(C × B·H·W)`, gives every
//! tap's O output channels at every input pixel, and a shifted sum ([`col2im3x3`]) adds each
//! tap's rows in at its offset, zero outside the image. That is `W · im2col(x)` summed in
//! another order, without building the 9·C rows of im2col: the decoder's layers all narrow
//! (O ≤ C/2), so P is a half to an eighth of those rows, and the product's inner dimension is
//! the short C, so the default decoder's forward is quicker this way than through im2col. The
//! product, the shifted sum, the bias and the LeakyReLU are one op (`layer`), so candle's
//! autograd keeps one full-size gradient per layer. The decoder keeps the channel-major layout
//! between its layers, so no layer transposes.

mod cols;
mod layer;
#[cfg(test)]
mod tests;

pub use cols::{col2im3x3, im2col3x3};

use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// 3×3 "same" convolution; `weight` is `(out, 9·in)` with column `s·in + c` for shift
/// `s = 3·ky + kx` and input channel `c` (the layout of the model files).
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

    /// `leaky_relu(forward(x), slope)`, the bias and the activation in the layer's one op.
    pub fn forward_leaky(&self, x: &Tensor, slope: f64) -> Result<Tensor> {
        let c = x.dim(0)?;
        if c != self.in_channels {
            candle_core::bail!("conv3x3: expected {} input channels, got {c}", self.in_channels);
        }
        layer::layer(x, &self.tap_weights()?, &self.bias, slope)
    }

    /// The weights as `(9·O, C)`: row block `s` holds tap `8 − s`, the mirrored tap (col2im
    /// adds the rows of block `s` at offset `(1 − ky, 1 − kx)`; im2col reads at
    /// `(ky − 1, kx − 1)`). Differentiable: the weights' gradient comes back through it.
    fn tap_weights(&self) -> Result<Tensor> {
        let (o, c) = (self.weight.dim(0)?, self.in_channels);
        let mirrored = Tensor::new(&[8u32, 7, 6, 5, 4, 3, 2, 1, 0], self.weight.device())?;
        self.weight.reshape((o, 9, c))?.transpose(0, 1)?.contiguous()?.index_select(&mirrored, 0)?.reshape((9 * o, c))
    }

    /// The gradient with respect to the input of `⟨g, forward(x)⟩`, for cotangents `g`
    /// `(O, B, H, W)`: `col2im(Wᵀ g)`. The weights are taken as constants (no weight gradient).
    pub fn vjp_input(&self, g: &Tensor) -> Result<Tensor> {
        let (o, b, h, w) = g.dims4()?;
        let cols = self.weight.t()?.matmul(&g.contiguous()?.reshape((o, b * h * w))?)?;
        col2im3x3(&cols, (self.in_channels, b, h, w))
    }
}

impl Module for Conv3x3 {
    /// Channel-major `(C, B, H, W)` → `(O, B, H, W)`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_leaky(x, 1.0)
    }
}
