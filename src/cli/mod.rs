//! The command line: `chad` / `chad edit` (the editor), `chad train`, `chad interpolate`, `chad info`, `chad eval`, `chad bench`,
//! `chad bench-paths`, `chad bench-synth`, `chad bench-far`, `chad pose`, `chad bench-pose`, `chad refine`, `chad model`
//! (the `bench*` commands live in the binary's `bench` module).
//! Each subcommand lives in its own file; this one holds the clap definitions and dispatch.
//! This is the application edge: errors become `anyhow` with context here and nowhere else.

mod edit;
mod eval;
mod info;
mod interpolate;
mod model;
mod pose;
mod refine;
mod train;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::bench;

/// CHAD Studio: learn how one character moves from a single video, then animate it from a few
/// keyframes.
#[derive(Debug, Parser)]
#[command(name = "chad", version, about, long_about = None, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// Without a subcommand the editor opens (on the built-in demo), with the options of
    /// `chad edit`.
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub edit: edit::EditArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Open the editor: a project, a model, or a video to train a model on (default: the demo).
    Edit(edit::EditArgs),
    /// Learn a configuration manifold (PCA encoder + decoder) and a generator from one clip.
    Train(train::TrainArgs),
    /// Write in-between frames through two or more keyframes as PNGs.
    Interpolate(interpolate::InterpolateArgs),
    /// Summarise a clip (video, GIF, folder of frames) or a model file.
    Info {
        /// A video file, GIF, folder of numbered frames, or a `.chad` model.
        path: PathBuf,
    },
    /// Work on model files (`chad model rewrite IN OUT`: give an old file a checksum).
    Model(model::ModelArgs),
    /// Measure a model's one-step warp error against the no-warp baseline on its clip.
    Eval(eval::EvalArgs),
    /// Time training steps and interpolation on synthetic data (and measure memory).
    Bench(bench::step::BenchArgs),
    /// Compare motion-path kinds on random keyframe pairs of a model's clip (figures).
    BenchPaths(bench::paths::BenchPathsArgs),
    /// Compare in-between methods and paths on keys far apart in the clip, against its footage (figures).
    BenchFar(bench::far::BenchFarArgs),
    /// Compare in-between methods on held-out gaps, and time synthesis stage by stage (figures).
    BenchSynth(bench::synth::BenchSynthArgs),
    /// Make a keyframe by dragging points of a reference frame (a pose), solved on the manifold.
    Pose(pose::PoseArgs),
    /// Measure the pose solver on frame pairs of a model's clip (figures).
    BenchPose(bench::pose::BenchPoseArgs),
    /// Train the in-between refiner onto a model (from its own clip).
    Refine(refine::RefineArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command.unwrap_or(Command::Edit(cli.edit)) {
        Command::Edit(args) => edit::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Interpolate(args) => interpolate::run(&args),
        Command::Info { path } => info::run(&path),
        Command::Model(args) => model::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Bench(args) => bench::step::run(&args),
        Command::BenchPaths(args) => bench::paths::run(&args),
        Command::BenchSynth(args) => bench::synth::run(&args),
        Command::BenchFar(args) => bench::far::run(&args),
        Command::Pose(args) => pose::run(&args),
        Command::BenchPose(args) => bench::pose::run(&args),
        Command::Refine(args) => refine::run(&args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edit_args(args: &[&str]) -> edit::EditArgs {
        let cli = Cli::parse_from(args);
        match cli.command.unwrap_or(Command::Edit(cli.edit)) {
            Command::Edit(e) => e,
            other => panic!("not the editor: {other:?}"),
        }
    }

    #[test]
    fn the_editor_options_work_with_and_without_edit() {
        let bare = edit_args(&["chad", "--screenshot", "shot.png", "--gpu", "off"]);
        let sub = edit_args(&["chad", "edit", "--screenshot", "shot.png", "--gpu", "off"]);
        assert_eq!(bare.screenshot, Some(PathBuf::from("shot.png")));
        assert_eq!((bare.gpu, sub.gpu), (edit::GpuChoice::Off, edit::GpuChoice::Off));
        assert_eq!(bare.screenshot, sub.screenshot);
        assert_eq!(edit_args(&["chad", "clip.mp4"]).path, Some(PathBuf::from("clip.mp4")));
        assert_eq!(edit_args(&["chad"]).gpu, edit::GpuChoice::Auto);
        assert!(matches!(Cli::parse_from(["chad", "info", "x.mp4"]).command, Some(Command::Info { .. })));
    }
}
