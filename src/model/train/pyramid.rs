//! The warp loss at coarser scales (a photometric loss that sees past one
//! pixel). The L1 terms of [`super::loss`] see a displacement only through the image
//! gradient at the pixel it lands on, so a step that is off by more than an edge's width gets
//! no pull back. At level l the frames and the fields are averaged over 2^l × 2^l blocks (an
//! area pyramid, as the flow's), the fields divided by 2^l (offsets in that level's pixels), and
//! the same three L1 terms computed there: a level-l pixel sees 2^l full-resolution pixels of
//! motion.

use candle_core::{Result, Tensor};

use super::loss_op::warp_loss_terms;

/// Levels below full resolution: 64², 32², 16² for a 128² clip.
pub const LEVELS: usize = 3;

/// The mean over levels 1…`levels` of the mean of the three warp-loss terms of `frames`
/// `(n, C, H, W)` warped by `fields` `(n, 2, H, W)`, both averaged to that level; levels whose
/// side would fall below 4 pixels are skipped. A scalar differentiable in `fields`; 0 when no
/// level fits.
pub fn loss(frames: &Tensor, fields: &Tensor, levels: usize) -> Result<Tensor> {
    let (mut f, mut x) = (frames.clone(), fields.clone());
    let mut terms = Vec::with_capacity(levels);
    for _ in 0..levels {
        let (h, w) = (f.dim(2)?, f.dim(3)?);
        if h < 8 || w < 8 || h % 2 == 1 || w % 2 == 1 {
            break;
        }
        f = f.avg_pool2d(2)?;
        x = (x.avg_pool2d(2)? * 0.5)?;
        terms.push((warp_loss_terms(&f, &x)?.sum_all()? / 3.0)?);
    }
    if terms.is_empty() {
        return Tensor::zeros((), fields.dtype(), fields.device());
    }
    let k = terms.len() as f64;
    Tensor::stack(&terms, 0)?.sum_all()? / k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::train::loss::warp_loss_graph;
    use candle_core::{Device, Var};

    /// Level 1 of the pyramid equals the graph-built warp loss of the 2×2-averaged frames by
    /// the 2×2-averaged, halved fields, value and gradient (built by hand here, independently
    /// of the pooling in [`loss`]).
    #[test]
    fn one_level_is_the_warp_loss_of_the_halved_clip() -> Result<()> {
        let (n, c, h, w) = (3, 2, 8, 12);
        let dev = Device::Cpu;
        let frames: Vec<f32> = (0..n * c * h * w).map(|i| ((i * 37 % 101) as f32 / 101.0).sin().abs()).collect();
        let fields: Vec<f32> = (0..n * 2 * h * w).map(|i| ((i * 53 % 97) as f32 / 97.0 - 0.5) * 3.0).collect();
        let frames = Tensor::from_vec(frames, (n, c, h, w), &dev)?;
        let fields = Var::from_tensor(&Tensor::from_vec(fields, (n, 2, h, w), &dev)?)?;
        let got = loss(&frames, fields.as_tensor(), 1)?;
        let g_got = got.backward()?.get(fields.as_tensor()).cloned().ok_or_else(|| candle_core::Error::Msg("no grad".into()))?;
        // 2×2 means by hand: sum of the four strided samples.
        let half = |t: &Tensor| -> Result<Tensor> {
            let (b, ch, hh, ww) = t.dims4()?;
            let t = t.reshape((b, ch, hh / 2, 2, ww / 2, 2))?;
            t.sum(5)?.sum(3)? / 4.0
        };
        let want = warp_loss_graph(&half(&frames)?, &(half(fields.as_tensor())? * 0.5)?)?.total()?;
        let g_want = want.backward()?.get(fields.as_tensor()).cloned().ok_or_else(|| candle_core::Error::Msg("no grad".into()))?;
        let (a, b) = (got.to_scalar::<f32>()?, want.to_scalar::<f32>()?);
        assert!((a - b).abs() < 1e-6, "value {a} vs {b}");
        let diff = (g_got - &g_want)?.abs()?.max_all()?.to_scalar::<f32>()?;
        let scale = g_want.abs()?.max_all()?.to_scalar::<f32>()?;
        assert!(scale > 0.0 && diff < 1e-6 * scale.max(1.0), "gradient differs by {diff} (scale {scale})");
        // More levels than fit: 8×12 → 4×6 only, the same value.
        let capped = loss(&frames, fields.as_tensor(), 5)?.to_scalar::<f32>()?;
        assert!((capped - a).abs() < 1e-7, "levels past 4 px were not skipped: {capped} vs {a}");
        Ok(())
    }

    /// A thin line moved by 3 px and a first guess of half a pixel: at full resolution the warp
    /// loss has no gradient at the line's new place (it samples flat black there); levels 1–2
    /// see the line and pull the step towards −3 px.
    #[test]
    fn coarse_levels_pull_a_step_that_is_off_by_more_than_an_edge() -> Result<()> {
        let (h, w) = (16, 32);
        let dev = Device::Cpu;
        // A 1-px-wide bright column at x = 10 in frame 0 and x = 13 in frame 1.
        let mut px = vec![0f32; 2 * h * w];
        for y in 0..h {
            px[y * w + 10] = 1.0;
            px[h * w + y * w + 13] = 1.0;
        }
        let frames = Tensor::from_vec(px, (2, 1, h, w), &dev)?;
        let mut guess = vec![0f32; 2 * 2 * h * w];
        guess[2 * h * w..3 * h * w].fill(-0.5);
        let fields = Var::from_tensor(&Tensor::from_vec(guess, (2, 2, h, w), &dev)?)?;
        // The step x1 − x0 should become −3 (frame 1 at x samples frame 0 at x − 3): the
        // gradient on x1's horizontal channel at the new column should be positive (descent
        // lowers it).
        let grad_at_new_column = |t: &Tensor| -> Result<f32> {
            let g = t.backward()?.get(fields.as_tensor()).cloned().ok_or_else(|| candle_core::Error::Msg("no grad".into()))?;
            let g = g.narrow(0, 1, 1)?.narrow(1, 0, 1)?.flatten_all()?.to_vec1::<f32>()?;
            Ok((0..h).map(|y| g[y * w + 13]).sum())
        };
        let full = grad_at_new_column(&warp_loss_graph(&frames, fields.as_tensor())?.total()?)?;
        let coarse = grad_at_new_column(&loss(&frames, fields.as_tensor(), 2)?)?;
        assert!(full.abs() < 1e-9, "full resolution sees the far shape: {full}");
        assert!(coarse > 0.0, "the pyramid does not pull the step towards −3 px: {coarse}");
        Ok(())
    }
}
