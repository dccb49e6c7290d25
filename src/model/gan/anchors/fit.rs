//! Fitting γ's settings: how many candidates, how fast their weights fall, one weight each or
//! one per pixel, chosen by drawing training frames from anchors away from them in time.

use super::{AnchorConfig, Anchors};
use crate::model::{Model, ModelError};
use crate::video::Clip;

/// Spreads the fit tries, smallest (the nearest anchor alone) first.
pub const SPREADS: [f32; 8] = [0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2, 12.8];

/// Candidate counts the fit tries.
pub const NEIGHBOURS: [usize; 3] = [2, 6, 12];

/// What fitting γ reports after each sampled frame.
#[derive(Debug, Clone)]
pub struct FitProgress {
    pub step: u64,
    pub total_steps: u64,
    /// Mean L1 of the best spread so far, over the frames drawn so far.
    pub l1: f32,
}

/// Frames (training-frame indices) closer in time than this to a sampled frame, in its
/// segment, are not its anchors while fitting: an in-between's nearest real frames are not its
/// own neighbours in the footage.
pub const FIT_EXCLUDE: usize = 4;

/// At most this many training frames are drawn to fit the spread.
pub const FIT_SAMPLES: usize = 160;

/// Fits γ's candidate count and spread on `clip` (the model's training clip): draws up to
/// [`FIT_SAMPLES`] training frames, evenly spaced, from anchors at least [`FIT_EXCLUDE`] frames
/// away, at each of [`NEIGHBOURS`] × [`SPREADS`], and keeps the pair of the least mean L1.
/// Returns γ and the mean L1 of each pair (row-major, neighbours by spreads). `progress`
/// returning `false` cancels.
///
/// # Errors
/// [`ModelError::Cancelled`], a clip that is not the model's, decoder failures.
pub fn fit(
    model: &Model,
    clip: &Clip,
    cfg: AnchorConfig,
    progress: &mut dyn FnMut(&FitProgress) -> bool,
) -> Result<(Anchors, Vec<f32>), ModelError> {
    if clip.len() != model.meta.numbers.len() || clip.res as usize != cfg.res {
        return Err(ModelError::Data(format!(
            "generator: the clip has {} frames at {}², the model {} at {}²",
            clip.len(),
            clip.res,
            model.meta.numbers.len(),
            cfg.res
        )));
    }
    let res = cfg.res;
    let mut anchors = Anchors::new(model, cfg)?;
    let row = anchors.row();
    let n = anchors.frames.len();
    let samples: Vec<usize> = (0..n.min(FIT_SAMPLES)).map(|s| s * n / n.min(FIT_SAMPLES)).collect();
    let most = NEIGHBOURS.iter().copied().max().unwrap_or(1);
    let radii = [0, res / 16];
    let grid: Vec<(usize, f32, usize)> =
        radii.iter().flat_map(|&r| NEIGHBOURS.iter().flat_map(move |&k| SPREADS.iter().map(move |&s| (k, s, r)))).collect();
    let mut sums = vec![0f64; grid.len()];
    let mut done = 0usize;
    for (step, &s) in samples.iter().enumerate() {
        let frame = anchors.frames[s];
        let x = anchors.fields(model)?[s * row..(s + 1) * row].to_vec();
        let near = near_in_time(model, frame);
        let candidates = anchors.candidates(model, &x, most, near)?;
        if candidates.is_empty() {
            continue;
        }
        let truth = crate::pixels::planar(clip.frame(frame), res);
        let z = model.code(frame);
        let l1: Vec<f64> = {
            use rayon::prelude::*;
            let anchors = &anchors;
            grid.par_iter()
                .map(|&(k, spread, radius)| {
                    let out = anchors.compose(&candidates[..k.min(candidates.len())], z, spread, radius);
                    out.iter().zip(&truth).map(|(a, b)| f64::from((a - b).abs())).sum::<f64>() / truth.len() as f64
                })
                .collect()
        };
        sums.iter_mut().zip(l1).for_each(|(s, l)| *s += l);
        done += 1;
        let best = sums.iter().copied().fold(f64::INFINITY, f64::min) / done as f64;
        let p = FitProgress { step: step as u64 + 1, total_steps: samples.len() as u64, l1: best as f32 };
        if !progress(&p) {
            return Err(ModelError::Cancelled);
        }
    }
    let means: Vec<f32> = sums.iter().map(|s| (s / done.max(1) as f64) as f32).collect();
    let best = means.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(i, _)| i);
    (anchors.cfg.neighbours, anchors.cfg.spread, anchors.cfg.radius) = grid[best];
    Ok((anchors, means))
}

/// Whether a training frame lies within [`FIT_EXCLUDE`] of `frame` in its segment: the frames
/// the fit leaves out of `frame`'s anchors (and a bench out of the anchors of a pose whose
/// answer is `frame`).
pub fn near_in_time(model: &Model, frame: usize) -> impl Fn(usize) -> bool + '_ {
    let seg = model.meta.segments[frame];
    move |f: usize| model.meta.segments[f] == seg && f.abs_diff(frame) < FIT_EXCLUDE
}
