//! The command line: `chad` / `chad edit` (the editor), `chad train`, `chad interpolate`,
//! `chad info`, `chad eval`, `chad pose`, `chad refine`, `chad model`, and `chad bench <what>`
//! (which lives in the binary's `bench` module).
//! Each subcommand lives in its own file; this one holds the clap definitions and dispatch.
//! This is the application edge: errors become `anyhow` with context here and nowhere else.

mod clip_args;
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
    /// Learn a configuration manifold (PCA encoder + decoder) from one clip; with `--gan`, the generator γ too.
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
    /// Figures for developers: speed, paths, far keys, held-out gaps, the pose solver.
    #[command(subcommand)]
    Bench(bench::Bench),
    /// Make a keyframe by dragging points of a reference frame (a pose), solved on the manifold.
    Pose(pose::PoseArgs),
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
        Command::Bench(what) => bench::run(&what),
        Command::Pose(args) => pose::run(&args),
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
