//! The validation split that picks the checkpoint. Every
//! [`TrainConfig::validate_every`](super::TrainConfig)-th training frame is kept out of
//! training (the PCA, the batches and the flow targets never see it); during training the
//! one-step L1 ratio of its two pairs — the warp D(fᵢ, xᵢ₊₁ − xᵢ) against fᵢ₊₁ over the
//! no-warp fᵢ against fᵢ₊₁, the figure `chad eval` reports for held-out frames — is measured at
//! intervals, and the finished model keeps the decoder of the best measurement. The frames of
//! `--holdout-*` stay apart from these: they judge the model and never pick it.

use serde::{Deserialize, Serialize};

use candle_core::Tensor;

use super::eval::one_step_l1;
use super::TrainConfig;
use crate::model::init::sorted_vars;
use crate::model::{Model, ModelError};
use crate::video::{mean_abs_diff, Clip};

/// A suggested split (`--validate-every 25`): 4 % of the frames, 23 frames (46 pairs) of the
/// demo beside its `--holdout-every 10` evaluation split. Off by default (`docs/results.md`: on
/// the demo the step it picks is no better on the held-out pairs than the last step).
pub const SUGGESTED_EVERY: usize = 25;
/// Fewer validation pairs than this measure noise, not the model: train without a split (on
/// the talking man a split of a few pairs picked a step near the start, a field that had
/// learned nothing yet).
pub const MIN_PAIRS: usize = 20;
/// Validation pairs whose mean no-warp L1 is below this (a quarter of a grey level per pixel) show no
/// motion to explain: the ratio is meaningless, train without a split. (A talking head
/// differs by 0.002–0.004 between consecutive frames.)
pub const MIN_MOTION: f64 = 0.001;

/// The split and what it measured, saved with the training state.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// The validation frames (training-frame indices).
    pub frames: Vec<usize>,
    /// Why training runs without a split, when it does.
    pub skipped: Option<String>,
    /// `(step, ratio)` of every measurement.
    pub scores: Vec<(u64, f32)>,
    /// The step whose decoder the model keeps (the best measurement), once training finished.
    pub picked: Option<u64>,
}

impl Validation {
    /// The best measurement so far.
    pub fn best(&self) -> Option<(u64, f32)> {
        self.scores.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// One line for people: the split, or why there is none.
    pub fn summary(&self) -> String {
        if let Some(why) = &self.skipped {
            return format!("none ({why})");
        }
        let frames = self.frames.len();
        let kept = self.picked.map_or(String::new(), |step| format!("; the model keeps step {step}"));
        match (self.best(), self.scores.last()) {
            (Some((step, best)), Some(&(last_step, last))) => {
                format!("{frames} frames; one-step L1 ratio best {best:.3} at step {step}, {last:.3} at step {last_step}{kept}")
            }
            _ => format!("{frames} frames; not measured yet"),
        }
    }
}

/// The validation frames: training frames `i` with `i % every == every / 2` that are not
/// `excluded` (held out for evaluation) and whose two neighbours are in the same segment and
/// not excluded, so that both pairs are real consecutive motion. `Err(why)` when the clip is
/// too short or too still for a split (then training uses every frame).
pub fn choose(clip: &Clip, segments: &[u32], every: usize, excluded: impl Fn(usize) -> bool) -> Result<Vec<usize>, String> {
    let n = segments.len();
    if every < 3 {
        return Err(format!("a split needs every ≥ 3, got {every}"));
    }
    let ok = |i: usize| {
        i >= 1
            && i + 1 < n
            && !excluded(i - 1)
            && !excluded(i)
            && !excluded(i + 1)
            && segments[i - 1] == segments[i]
            && segments[i] == segments[i + 1]
    };
    let frames: Vec<usize> = (0..n).filter(|&i| i % every == every / 2 && ok(i)).collect();
    if 2 * frames.len() < MIN_PAIRS {
        return Err(format!(
            "the clip is too short for a validation split: {} frames would give {} pairs, at least {MIN_PAIRS} are needed",
            n,
            2 * frames.len()
        ));
    }
    let motion = pairs(&frames).map(|(a, b)| f64::from(mean_abs_diff(clip.frame(a), clip.frame(b))) / 255.0).sum::<f64>()
        / (2 * frames.len()) as f64;
    if motion < MIN_MOTION {
        return Err(format!(
            "the clip is too still for a validation split: consecutive frames differ by {motion:.4} on average (at least {MIN_MOTION})"
        ));
    }
    Ok(frames)
}

/// The two pairs `(i − 1, i)` and `(i, i + 1)` of every validation frame.
pub fn pairs(frames: &[usize]) -> impl Iterator<Item = (usize, usize)> + '_ {
    frames.iter().flat_map(|&i| [(i - 1, i), (i, i + 1)])
}

/// Prefix of the best decoder's tensors in a checkpoint.
pub(super) const BEST: &str = "best.";

/// A copy of the decoder's variables, by name.
pub(super) type Snapshot = Vec<(String, Tensor)>;

pub(super) fn snapshot(model: &Model) -> Result<Snapshot, ModelError> {
    Ok(sorted_vars(&model.vars).into_iter().map(|(name, v)| Ok((name, v.as_tensor().copy()?))).collect::<candle_core::Result<_>>()?)
}

pub(super) fn restore(model: &Model, snap: &Snapshot) -> Result<(), ModelError> {
    let vars = sorted_vars(&model.vars);
    for ((name, var), (saved, t)) in vars.iter().zip(snap) {
        if name != saved {
            return Err(ModelError::Data(format!("best decoder: variable {saved} where {name} was expected")));
        }
        var.set(t)?;
    }
    Ok(())
}

/// About 20 measurements over a run, at least 10 steps apart.
pub(super) fn interval(total_steps: u64) -> u64 {
    (total_steps / 20).max(10)
}

/// The validation split of a new run (or why there is none).
pub(super) fn split(clip: &Clip, cfg: &TrainConfig) -> Validation {
    if cfg.validate_every == 0 {
        return Validation { skipped: Some("switched off".into()), ..Default::default() };
    }
    match choose(clip, &clip.segments, cfg.validate_every, |i| cfg.holdout.contains(i)) {
        Ok(frames) => Validation { frames, ..Default::default() },
        Err(why) => Validation { skipped: Some(why), ..Default::default() },
    }
}

/// The one-step L1 ratio of `model`'s decoder on the validation pairs: Σ L1(D(f_a, x_b − x_a),
/// f_b) / Σ L1(f_a, f_b).
pub fn ratio(model: &Model, clip: &Clip, frames: &[usize]) -> Result<f32, ModelError> {
    let (k, res) = (model.k(), clip.res as usize);
    let hw2 = 2 * res * res;
    // Fields of each frame's neighbourhood (i − 1, i, i + 1), decoded a chunk at a time.
    let (mut warp_l1, mut base_l1) = (0f64, 0f64);
    for chunk in frames.chunks(16) {
        let codes: Vec<f32> = chunk.iter().flat_map(|&i| (i - 1..=i + 1).flat_map(|j| model.codes[j * k..(j + 1) * k].to_vec())).collect();
        let fields: Vec<f32> = model.fields(&codes)?.flatten_all()?.to_vec1()?;
        for (c, &i) in chunk.iter().enumerate() {
            for (a, b) in [(i - 1, i), (i, i + 1)] {
                let (ia, ib) = (3 * c + a + 1 - i, 3 * c + b + 1 - i);
                let (w, base) = one_step_l1(clip, a, b, &fields[ia * hw2..(ia + 1) * hw2], &fields[ib * hw2..(ib + 1) * hw2]);
                warp_l1 += w;
                base_l1 += base;
            }
        }
    }
    Ok((warp_l1 / base_l1.max(1e-12)) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 60 frames of 8² whose every pixel is `i·step` grey levels (clamped), one segment.
    fn ramp(n: usize, step: usize) -> Clip {
        let pixels = (0..n).flat_map(|i| std::iter::repeat_n((i * step).min(255) as u8, 8 * 8 * 3)).collect();
        Clip::in_memory(8, pixels, "ramp")
    }

    #[test]
    fn frames_keep_clear_of_excluded_frames_and_segment_edges() {
        let clip = ramp(60, 4);
        let mut segments = vec![0u32; 60];
        segments[30..].fill(1); // a cut between frames 29 and 30
        let excluded = |i: usize| i == 16 || i == 51;
        let every = 5; // candidates i % 5 == 2
        let got = choose(&clip, &segments, every, excluded).err();
        // 2, 7, 12, 22, 27, 32, 37, 42, 47, 57 qualify (17: neighbour 16 excluded; 52: 51
        // excluded): 10 frames, 20 pairs — exactly enough.
        assert_eq!(got, None);
        let frames = choose(&clip, &segments, every, excluded).unwrap_or_default();
        assert_eq!(frames, vec![2, 7, 12, 22, 27, 32, 37, 42, 47, 57]);
        // A cut next to a candidate drops it: 29|30 cut moves to 27|28.
        segments[28..].fill(1);
        let frames = choose(&clip, &segments, every, excluded).err().unwrap_or_default();
        assert!(frames.contains("too short") && frames.contains("18 pairs"), "{frames}");
    }

    #[test]
    fn a_still_clip_gets_no_split_and_says_why() {
        // Consecutive frames 0.2 grey levels apart on average: below a quarter level.
        let pixels: Vec<u8> = (0..60).flat_map(|i| (0..192).map(move |p| u8::from(p % 5 == 0 && i % 2 == 1))).collect();
        let clip = Clip::in_memory(8, pixels, "still");
        let why = choose(&clip, &[0; 60], 3, |_| false).err().unwrap_or_default();
        assert!(why.contains("too still"), "{why}");
        assert!(choose(&ramp(60, 1), &[0; 60], 3, |_| false).is_ok(), "one grey level per frame is motion");
    }
}
