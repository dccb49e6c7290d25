//! `chad interpolate`: in-betweens from one keyframe to another, written as PNGs.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use chad::interp::{self, Keyframe};
use chad::keys;
use chad::model::Model;

#[derive(Debug, Args)]
pub struct InterpolateArgs {
    /// The model file written by `chad train`.
    #[arg(long)]
    pub model: PathBuf,
    /// First keyframe: a source frame number (the number in the file name for a folder of
    /// frames, the 0-based frame index for a video) or an image file.
    #[arg(long)]
    pub from: Keyframe,
    /// Last keyframe, as for --from.
    #[arg(long)]
    pub to: Keyframe,
    /// Number of in-betweens (keyframes excluded).
    #[arg(long)]
    pub frames: usize,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// File-name prefix: files are `<PREFIX>_0001.png`, … in time order.
    #[arg(long, default_value = "frame")]
    pub prefix: String,
    /// Also write both keyframes (first and last file).
    #[arg(long)]
    pub include_keys: bool,
    /// The training clip, if it is not where the model file says.
    #[arg(long)]
    pub video: Option<PathBuf>,
}

pub fn run(args: &InterpolateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.frames >= 1 || args.include_keys, "--frames must be at least 1");
    let (model, _) = Model::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    let keys =
        keys::resolve(&model, &[args.from.clone(), args.to.clone()], || keys::source_path(&args.model, &model, args.video.as_deref()))
            .context("resolving keyframes")?;
    let ts = interp::times(args.frames, args.include_keys);
    let frames = interp::interpolate(&model, &keys[0], &keys[1], &ts).context("interpolating")?;
    let written = interp::write_frames(&args.out, &args.prefix, &frames, model.meta.res())
        .with_context(|| format!("writing frames to {}", args.out.display()))?;
    println!("wrote {} frames to {}", written.len(), args.out.display());
    Ok(())
}
