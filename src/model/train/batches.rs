//! One training batch: a window of consecutive frames, its codes (with noise when asked) and
//! the loss of their decoded fields, the paper's warp loss plus the terms the settings turn on.
//!
//! What every batch reads is computed once per run ([`Batches::new`]); each step then draws
//! its noise from the run's generator in the same order, so the same seed gives the same
//! model.

use std::ops::Range;
use std::path::Path;

use candle_core::{Device, Tensor};

use super::{distill, loss, pyramid, schedule, smooth, TrainConfig};
use crate::model::{Model, ModelError};
use crate::rng::SplitMix64;
use crate::video::Clip;

/// What the batches of one training run share.
pub(super) struct Batches<'a> {
    clip: &'a Clip,
    cfg: &'a TrainConfig,
    /// The runs of consecutive frames the windows are drawn from.
    pub runs: Vec<Range<usize>>,
    /// The flow-distillation targets, when [`TrainConfig::distill`] is on.
    targets: Option<distill::FlowTargets>,
    /// Every frame's code over the model's code scale, `(n, k)`.
    codes: Tensor,
    /// Each code component's spread over the training frames, when [`TrainConfig::z_noise`] is on.
    code_std: Vec<f32>,
}

impl<'a> Batches<'a> {
    /// # Errors
    /// No two consecutive training frames, or flow targets that cannot be cached beside `out`.
    pub fn new(clip: &'a Clip, cfg: &'a TrainConfig, model: &Model, out: &Path) -> Result<Self, ModelError> {
        let n = clip.len();
        let unseen = |i: usize| model.meta.is_held_out(i) || model.meta.is_validation(i);
        let runs = schedule::runs(&model.meta.segments, unseen);
        if runs.iter().all(|r| r.len() < 2) {
            return Err(ModelError::Data(
                "no two consecutive training frames: the clip is too short or every frame is a held frame".into(),
            ));
        }
        let targets = if cfg.distill > 0.0 { Some(flow_targets(clip, model, out)?) } else { None };
        let codes = Tensor::from_slice(&model.codes, (n, model.k()), &Device::Cpu)?;
        let codes = (codes / f64::from(model.meta.z_scale))?;
        let code_std: Vec<f32> = if cfg.z_noise > 0.0 { component_std(&model.codes, model.k(), |i| !unseen(i)) } else { Vec::new() };
        Ok(Self { clip, cfg, runs, targets, codes, code_std })
    }

    /// The training loss of `model` on the frames `window` (a scalar tensor, still on the
    /// graph); code noise is drawn from `rng`.
    pub fn loss(&self, model: &Model, window: &Range<usize>, rng: &mut SplitMix64) -> Result<Tensor, ModelError> {
        let (clip, cfg) = (self.clip, self.cfg);
        let frames = loss::frames_tensor(
            &clip.pixels[window.start * clip.frame_len()..window.end * clip.frame_len()],
            window.len(),
            clip.res as usize,
        )?;
        let mut z = self.codes.narrow(0, window.start, window.len())?;
        if cfg.z_noise > 0.0 {
            let k = model.k();
            let noise: Vec<f32> =
                (0..window.len() * k).map(|j| rng.normal() as f32 * cfg.z_noise * self.code_std[j % k] / model.meta.z_scale).collect();
            z = (z + Tensor::from_vec(noise, (window.len(), k), &Device::Cpu)?)?;
        }
        let low = model.decoder.forward_low(&z)?;
        let fields = model.decoder.upsample(&low)?;
        let mut total = loss::warp_loss(&frames, &fields)?.total()?;
        let m = window.len() - 1;
        let steps = (low.narrow(0, 1, m)? - low.narrow(0, 0, m)?)?;
        if let Some(t) = &self.targets {
            let (flows, weights) = t.window(window.start, window.len())?;
            total = (total + (distill::loss(&steps, &flows, &weights)? * f64::from(cfg.distill))?)?;
        }
        if cfg.pyramid > 0.0 {
            total = (total + (pyramid::loss(&frames, &fields, pyramid::LEVELS)? * f64::from(cfg.pyramid))?)?;
        }
        if cfg.edge_smooth > 0.0 {
            let first = &clip.pixels[window.start * clip.frame_len()..(window.start + m) * clip.frame_len()];
            let (wx, wy) = smooth::edge_weights(first, m, clip.res as usize, cfg.field_res)?;
            total = (total + (smooth::loss(&steps, &wx, &wy)? * f64::from(cfg.edge_smooth))?)?;
        }
        Ok(total)
    }
}

/// Standard deviation of each code component over the frames `used`.
fn component_std(codes: &[f32], k: usize, used: impl Fn(usize) -> bool) -> Vec<f32> {
    let rows: Vec<&[f32]> = codes.chunks_exact(k.max(1)).enumerate().filter(|(i, _)| used(*i)).map(|(_, r)| r).collect();
    let n = rows.len().max(1) as f64;
    (0..k)
        .map(|j| {
            let mean = rows.iter().map(|r| f64::from(r[j])).sum::<f64>() / n;
            (rows.iter().map(|r| (f64::from(r[j]) - mean).powi(2)).sum::<f64>() / n).sqrt() as f32
        })
        .collect()
}

/// The flow targets of the training pairs: from the cache beside `out` when it belongs to this
/// clip, else computed (both cores) and cached.
fn flow_targets(clip: &Clip, model: &Model, out: &Path) -> Result<distill::FlowTargets, ModelError> {
    let field_res = model.meta.decoder.field_res;
    let cache = distill::FlowTargets::cache_path(out);
    if let Some(t) = distill::FlowTargets::load(&cache, clip, field_res) {
        return Ok(t);
    }
    let threads = std::thread::available_parallelism().map_or(2, std::num::NonZero::get);
    let t = distill::FlowTargets::compute(clip, field_res, &|i| !model.meta.is_held_out(i) && !model.meta.is_validation(i), threads);
    t.save(&cache, clip)?;
    Ok(t)
}
