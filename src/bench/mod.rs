//! The `chad bench*` commands: figures measured outside the test suite, each with its command
//! (`docs/results.md` holds the current ones). Kept apart from `cli`, which holds the user's
//! commands; both are the binary's application edge (clap, `anyhow`).
//! - [`step`]: `chad bench step|interp|memory|flow`, timings on synthetic data;
//! - [`paths`]: `chad bench-paths`, path kinds on keys far apart;
//! - [`far`]: `chad bench-far`, far keys against the clip's own footage;
//! - [`synth`]: `chad bench-synth`, methods on held-out gaps, and synthesis stage by stage;
//!   [`numbering`]: its `--numbering-gaps`, the default path on gaps that are numbering gaps;
//! - [`pose`]: `chad bench-pose`, the pose solver;
//! - [`report`]: prose or one JSON object per figure; [`stats`]: means, errors, percentiles.

pub mod far;
pub mod numbering;
pub mod paths;
pub mod pose;
pub mod report;
pub mod stats;
pub mod step;
pub mod synth;

use std::path::PathBuf;

use chad::model::rng::SplitMix64;
use chad::video::Clip;

use clap::Args;

/// The model a bench measures, and its training clip.
#[derive(Debug, Args)]
pub struct ModelArgs {
    /// The model file.
    #[arg(long, default_value = "assets/demo.chad")]
    pub model: PathBuf,
    /// The training clip, if it is not where the model file says.
    #[arg(long)]
    pub video: Option<PathBuf>,
}

/// Random pairs of keys far apart in the clip, and the in-betweens between them.
#[derive(Debug, Args)]
pub struct PairArgs {
    /// Number of random key pairs.
    #[arg(long, default_value_t = 20)]
    pub pairs: usize,
    /// In-betweens per pair.
    #[arg(long, default_value_t = 32)]
    pub frames: usize,
    /// Least distance between the two keys, in source frames (bench-far: at most half the
    /// clip's span).
    #[arg(long, default_value_t = 100)]
    pub min_gap: u32,
    /// Random seed for the pairs.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// `count` random pairs of training frames at least `min_gap` source frames apart.
pub(crate) fn far_pairs(clip: &Clip, count: usize, min_gap: u32, seed: u64) -> anyhow::Result<Vec<(usize, usize)>> {
    let mut rng = SplitMix64::new(seed);
    let mut pairs = Vec::new();
    for _ in 0..100_000 {
        if pairs.len() == count {
            break;
        }
        let (a, b) = (rng.below(clip.len()), rng.below(clip.len()));
        if clip.numbers[a].abs_diff(clip.numbers[b]) >= min_gap {
            pairs.push((a, b));
        }
    }
    anyhow::ensure!(pairs.len() == count, "the clip has too few frames {min_gap} apart");
    Ok(pairs)
}

/// `count` random pairs of training frames in different stretches (takes) of the clip.
pub(crate) fn across_pairs(clip: &Clip, count: usize, seed: u64) -> anyhow::Result<Vec<(usize, usize)>> {
    let mut rng = SplitMix64::new(seed);
    let pairs: Vec<(usize, usize)> = (0..100_000)
        .map(|_| (rng.below(clip.len()), rng.below(clip.len())))
        .filter(|&(a, b)| clip.segments[a] != clip.segments[b])
        .take(count)
        .collect();
    anyhow::ensure!(pairs.len() == count, "the clip has one stretch only: no pair lies in different stretches");
    Ok(pairs)
}
