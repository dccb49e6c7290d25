//! Image synthesis network (paper §3.3, §4.1): a generator γ from configuration fields to
//! frames, trained adversarially against a discriminator with an L1 reconstruction term.
//!
//! Both networks keep the channel-major `(C, B, H, W)` layout of [`crate::model::conv`] between
//! layers and use its matrix-product convolutions, for the CPU speed reasons given there.

pub mod discriminator;
pub mod generator;
pub mod labels;
pub mod train;

pub use discriminator::Discriminator;
pub use generator::{Generator, GeneratorConfig};

use candle_core::{Result, Tensor};

/// 2×2 average pooling of a channel-major `(C, B, H, W)` tensor (H and W even).
pub fn down2(x: &Tensor) -> Result<Tensor> {
    let (c, b, h, w) = x.dims4()?;
    x.reshape((c, b, h / 2, 2, w / 2, 2))?.mean(5)?.mean(3)
}

/// Mean binary cross-entropy of `logits` against soft `targets` (same shape), in the stable
/// form max(x, 0) − x·y + log(1 + e^(−|x|)).
pub fn bce_with_logits(logits: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let soft = (logits.abs()?.neg()?.exp()? + 1.0)?.log()?;
    ((logits.relu()? - (logits * targets)?)? + soft)?.mean_all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn bce_matches_closed_form_and_pooling_averages() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::new(&[-3.0f64, -0.5, 0.0, 2.0, 40.0], &dev)?;
        let y = Tensor::new(&[0.05f64, 1.0, 0.5, 0.95, 0.0], &dev)?;
        let got = bce_with_logits(&x, &y)?.to_scalar::<f64>()?;
        let want: f64 = [(-3.0f64, 0.05f64), (-0.5, 1.0), (0.0, 0.5), (2.0, 0.95), (40.0, 0.0)]
            .iter()
            .map(|&(x, y)| {
                // log σ(x) = −ln(1 + e^(−x)), log(1 − σ(x)) = −x − ln(1 + e^(−x)).
                let log_p = -(-x).exp().ln_1p();
                let log_q = -x + log_p;
                -(y * log_p + (1.0 - y) * log_q)
            })
            .sum::<f64>()
            / 5.0;
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        let t = Tensor::arange(0f64, 16.0, &dev)?.reshape((1, 1, 4, 4))?;
        let p: Vec<f64> = down2(&t)?.flatten_all()?.to_vec1()?;
        assert_eq!(p, vec![2.5, 4.5, 10.5, 12.5]);
        Ok(())
    }
}
