//! The progressive curriculum (paper §4.1) and the sampler of sequential batches.
//!
//! Training starts on the first `start_frames` training frames and grows the set by
//! `grow_frames` every `epochs_per_stage` epochs until every frame is in, then trains
//! `final_epochs` more. An epoch is `⌈active / batch⌉` batches. A batch is a window of up to
//! `batch` consecutive training frames that never crosses a segment boundary (a gap in the
//! numbering, or a held-out frame).

use std::ops::Range;

use crate::rng::SplitMix64;

/// One stage of the curriculum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stage {
    pub active: usize,
    pub steps: u64,
}

/// The whole plan: stages in order.
pub fn plan(n: usize, batch: usize, start: usize, grow: usize, epochs_per_stage: usize, final_epochs: usize) -> Vec<Stage> {
    let mut stages = Vec::new();
    let mut active = start.clamp(2.min(n), n);
    loop {
        let full = active >= n;
        let epochs = if full { final_epochs } else { epochs_per_stage };
        let steps = (epochs * active.div_ceil(batch.max(1))) as u64;
        stages.push(Stage { active, steps });
        if full {
            return stages;
        }
        active = (active + grow.max(1)).min(n);
    }
}

/// Total steps of a plan.
pub fn total_steps(stages: &[Stage]) -> u64 {
    stages.iter().map(|s| s.steps).sum()
}

/// The stage that step `step` (0-based) belongs to.
pub fn stage_at(stages: &[Stage], step: u64) -> Option<Stage> {
    let mut end = 0;
    for s in stages {
        end += s.steps;
        if step < end {
            return Some(*s);
        }
    }
    None
}

/// The step-size factor at `step`: 1 until the last stage (every frame in), then a cosine
/// from 1 down to `floor` over that stage (`floor` ≥ 1: constant). Adam at a constant step size
/// ends wherever its last few batches left it; the decay lets the run settle.
pub fn lr_factor(stages: &[Stage], step: u64, floor: f64) -> f64 {
    let (Some(last), total) = (stages.last(), total_steps(stages)) else { return 1.0 };
    let start = total - last.steps;
    if floor >= 1.0 || step < start || last.steps == 0 {
        return 1.0;
    }
    let progress = ((step - start) as f64 / last.steps as f64).min(1.0);
    floor + (1.0 - floor) * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
}

/// Maximal runs of trainable frames: `segments` split at every change of id and at every
/// frame for which `excluded` is true (held-out frames).
pub fn runs(segments: &[u32], excluded: impl Fn(usize) -> bool) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut start: Option<usize> = None;
    for i in 0..=segments.len() {
        let breaks = i == segments.len() || excluded(i) || start.is_some_and(|s| segments[s] != segments[i]);
        if breaks {
            if let Some(s) = start.take() {
                out.push(s..i);
            }
        }
        if i < segments.len() && !excluded(i) && start.is_none() {
            start = Some(i);
        }
    }
    out
}

/// Draws a batch window among the first `active` frames: runs are clipped to `0..active`,
/// those shorter than 2 frames dropped, and a start chosen uniformly over all valid starts.
pub fn sample_window(runs: &[Range<usize>], active: usize, batch: usize, rng: &mut SplitMix64) -> Option<Range<usize>> {
    let clipped: Vec<Range<usize>> = runs.iter().map(|r| r.start..r.end.min(active)).filter(|r| r.end >= r.start + 2).collect();
    let starts = |r: &Range<usize>| r.len().saturating_sub(batch) + 1;
    let total: usize = clipped.iter().map(starts).sum();
    if total == 0 {
        return None;
    }
    let mut pick = rng.below(total);
    for r in &clipped {
        let n = starts(r);
        if pick < n {
            let s = r.start + pick;
            return Some(s..(s + batch).min(r.end));
        }
        pick -= n;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_grows_until_every_frame_is_in() {
        let p = plan(250, 32, 100, 100, 2, 5);
        assert_eq!(p.iter().map(|s| s.active).collect::<Vec<_>>(), vec![100, 200, 250]);
        assert_eq!(p[0].steps, 2 * 4);
        assert_eq!(p[2].steps, 5 * 8);
        assert_eq!(stage_at(&p, 7).map(|s| s.active), Some(100));
        assert_eq!(stage_at(&p, 8).map(|s| s.active), Some(200));
        assert_eq!(stage_at(&p, total_steps(&p)), None);
        assert_eq!(plan(50, 32, 100, 100, 2, 3).len(), 1);
    }

    #[test]
    fn the_step_size_decays_over_the_last_stage_only() {
        let p = plan(250, 32, 100, 100, 2, 5); // 8 + 14 + 40 steps
        assert!((lr_factor(&p, 0, 0.1) - 1.0).abs() < 1e-12);
        assert!((lr_factor(&p, 21, 0.1) - 1.0).abs() < 1e-12);
        assert!((lr_factor(&p, 22, 0.1) - 1.0).abs() < 1e-12, "the last stage starts at full size");
        assert!((lr_factor(&p, 42, 0.1) - 0.55).abs() < 1e-12, "halfway: the mean of 1 and the floor");
        assert!(lr_factor(&p, 61, 0.1) > 0.1 && lr_factor(&p, 61, 0.1) < 0.102);
        let decaying: Vec<f64> = (22..62).map(|s| lr_factor(&p, s, 0.1)).collect();
        assert!(decaying.windows(2).all(|w| w[1] < w[0]));
        assert!((lr_factor(&p, 42, 1.0) - 1.0).abs() < 1e-12, "floor 1: constant");
    }

    #[test]
    fn windows_never_cross_segments_or_held_out_frames() {
        let segs = [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1];
        let r = runs(&segs, |i| i == 8);
        assert_eq!(r, vec![0..5, 5..8, 9..12]);
        let mut rng = SplitMix64::new(1);
        for _ in 0..200 {
            let w = sample_window(&r, 12, 4, &mut rng).expect("window");
            assert!(r.iter().any(|run| run.start <= w.start && w.end <= run.end), "{w:?}");
            assert!(w.len() >= 2 && w.len() <= 4);
        }
        // Only the first 4 frames active: windows stay inside them.
        for _ in 0..50 {
            let w = sample_window(&r, 4, 32, &mut rng).expect("window");
            assert_eq!(w, 0..4);
        }
    }
}
