//! `chad` (no subcommand) and `chad edit [PATH]`: open the editor window.

use std::path::PathBuf;

use clap::Args;

use chad::editor::{Automation, BenchKind, EditorOptions};

#[derive(Debug, Args)]
pub struct EditArgs {
    /// A project (`.chad` JSON), a model (`.chad`), or a video to train a model on. Without
    /// one the editor opens the built-in demo.
    pub path: Option<PathBuf>,
    /// Wait until the project is on screen, write a screenshot (PNG) here and exit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Measure UI frame times while scrubbing, playing, training or changing λ, print them as
    /// JSON and exit: scrub, play, train or lambda; or, with a video, `first`: the seconds from
    /// the crop being chosen to the first in-between on screen.
    #[arg(long)]
    pub bench: Option<BenchKind>,
    /// Frames to measure with --bench.
    #[arg(long, default_value_t = 300)]
    pub bench_frames: usize,
    /// Warps and blends on the GPU: auto (a real GPU, not a CPU renderer), on, off.
    #[arg(long, value_enum, default_value_t = GpuChoice::Auto)]
    pub gpu: GpuChoice,
    /// Present frames as fast as they are drawn instead of at the display's rate (for --bench).
    #[arg(long)]
    pub no_vsync: bool,
    /// Keep recent files and the autosave here (default: ~/.config/chad-studio).
    #[arg(long)]
    pub config_dir: Option<PathBuf>,
}

pub use super::interpolate::GpuChoice;

pub fn run(args: &EditArgs) -> anyhow::Result<()> {
    let gpu = match args.gpu {
        GpuChoice::Auto => None,
        GpuChoice::On => Some(true),
        GpuChoice::Off => Some(false),
    };
    let automation = (args.screenshot.is_some() || args.bench.is_some())
        .then(|| Automation::new(args.screenshot.clone(), args.bench, args.bench_frames, std::env::temp_dir().join("chad-bench")));
    // Scripted runs leave the artist's recent files and autosave alone.
    let config_dir =
        if automation.is_some() { args.config_dir.clone() } else { args.config_dir.clone().or_else(chad::editor::config::default_dir) };
    chad::editor::run(EditorOptions { open: args.path.clone(), config_dir, automation, gpu, no_vsync: args.no_vsync })
}
