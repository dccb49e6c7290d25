//! `chad bench <what>`: figures measured outside the test suite, each with its command
//! (`docs/results.md` holds the current ones). Kept apart from `cli`, which holds the user's
//! commands; both are the binary's application edge (clap, `anyhow`). One subcommand, so that
//! `chad --help` lists the artist's commands.
//! - [`step`]: `chad bench step|interp|memory|flow`, timings on synthetic data;
//! - [`paths`]: `chad bench paths`, path kinds on keys far apart;
//! - [`far`]: `chad bench far`, far keys against the clip's own footage;
//! - [`synth`]: `chad bench synth`, methods on held-out gaps, and synthesis stage by stage;
//!   [`numbering`]: its `--numbering-gaps`, the default path on gaps that are numbering gaps;
//! - [`pose`]: `chad bench pose`, the pose solver;
//! - [`view`]: `chad bench view`, a key edit to the frames on screen, at both sizes;
//! - [`report`]: prose or one JSON object per figure; [`stats`]: means, errors, percentiles.

pub mod far;
pub mod gamma;
pub mod numbering;
pub mod paths;
pub mod pose;
pub mod report;
pub mod stats;
pub mod step;
pub mod synth;
pub mod view;

use std::path::PathBuf;

use chad::rng::SplitMix64;
use chad::video::Clip;

use clap::{Args, Subcommand};

/// What `chad bench` measures.
#[derive(Debug, Subcommand)]
pub enum Bench {
    /// Training-step time of the default decoder and loss on synthetic frames (batch 32).
    Step(step::BenchArgs),
    /// Time to interpolate 30 frames (decoder and warps; PNG writing excluded).
    Interp(step::BenchArgs),
    /// Time and peak memory of the PCA, the codes and training set-up on a long clip.
    Memory(step::BenchArgs),
    /// DIS optical flow on pairs of a real clip's frames (with `--pairs-out` for OpenCV's).
    Flow(step::BenchArgs),
    /// Compare motion-path kinds on random keyframe pairs of a model's clip.
    Paths(paths::BenchPathsArgs),
    /// Compare in-between methods and paths on keys far apart in the clip, against its footage.
    Far(far::BenchFarArgs),
    /// Compare in-between methods on held-out gaps, and time synthesis stage by stage.
    Synth(synth::BenchSynthArgs),
    /// Measure the pose solver on frame pairs of a model's clip.
    Pose(pose::BenchPoseArgs),
    /// The generator γ on a model's held-out frames, against the PCA's reconstruction.
    Gamma(gamma::BenchGammaArgs),
    /// Time from a key edit to the in-betweens at the model's size and at the viewer's.
    View(view::BenchViewArgs),
}

/// Runs one `chad bench` subcommand.
pub fn run(bench: &Bench) -> anyhow::Result<()> {
    match bench {
        Bench::Step(args) => step::run(step::What::Step, args),
        Bench::Interp(args) => step::run(step::What::Interp, args),
        Bench::Memory(args) => step::run(step::What::Memory, args),
        Bench::Flow(args) => step::run(step::What::Flow, args),
        Bench::Paths(args) => paths::run(args),
        Bench::Far(args) => far::run(args),
        Bench::Synth(args) => synth::run(args),
        Bench::Pose(args) => pose::run(args),
        Bench::View(args) => view::run(args),
        Bench::Gamma(args) => gamma::run(args),
    }
}

/// The names the benches had before they were gathered under `chad bench`
/// (`chad bench far` is `chad bench far`), so that scripts and notes that use them still run.
pub fn old_name(arg: &str) -> Option<[&'static str; 2]> {
    ["paths", "far", "synth", "pose"].into_iter().find(|w| arg.strip_prefix("bench-") == Some(w)).map(|w| ["bench", w])
}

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
    /// Least distance between the two keys, in source frames (`bench far`: at most half the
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
