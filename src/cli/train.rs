//! `chad train`: decode and preprocess a clip, then train and save a model.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use chad::inbetween::refine::RefinerTraining;
use chad::model::gan::train::GanConfig;
use chad::model::holdout::Holdout;
use chad::model::pipeline::{stored_source_path, train_model, Phase};
use chad::model::train::TrainConfig;
use chad::model::Model;
use chad::video::{self, Clip, OnTruncated, Preprocess, VideoError};

pub use super::clip_args::{parse_crop, parse_range};

#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// The clip: a video file (MP4/H.264 built in; other formats through ffmpeg), a GIF, a
    /// folder of numbered PNG/JPEG frames, or a takes file (`.takes`). Given more than once,
    /// several takes of one character trained as one model: they are listed in a takes file
    /// beside the model (`<MODEL>.takes`), and keys name a take and a frame (`2:120`).
    #[arg(long = "video", required = true)]
    pub videos: Vec<PathBuf>,
    /// The clip trained on: the one --video, or the takes file listing several.
    #[arg(skip)]
    pub video: PathBuf,
    /// Where to write the model (e.g. `actor.chad`). A checkpoint `<MODEL>.ckpt` is kept beside
    /// it while training runs.
    #[arg(long)]
    pub out: PathBuf,
    /// Model resolution: 128 or 256.
    #[arg(long, default_value_t = Preprocess::default().res)]
    pub res: u32,
    /// `full` (the whole frame, as the editor's default: the model sees it resampled to its
    /// square, `interpolate` draws it at its own shape), `center` (the largest centred square),
    /// `X,Y,SIZE[,MARGIN]` (a square box in source pixels, grown by MARGIN on every side) or
    /// `X,Y,WxH` (any rectangle).
    #[arg(long, default_value = "full")]
    pub crop: String,
    /// Source frame range `FIRST:LAST` (inclusive).
    #[arg(long)]
    pub range: Option<String>,
    /// Keep every N-th source frame.
    #[arg(long, default_value_t = Preprocess::default().stride)]
    pub stride: u32,
    /// Keep repeated (held) frames instead of dropping them.
    #[arg(long)]
    pub keep_held: bool,
    /// Train on the readable part of a file cut short (a copy or download that stopped early)
    /// instead of refusing it.
    #[arg(long)]
    pub allow_truncated: bool,
    /// Size of the code |Z| (clamped to the number of frames − 1).
    #[arg(long, default_value_t = TrainConfig::default().z_dim)]
    pub z: usize,
    /// Random seed: the same seed, clip and options give the same model.
    #[arg(long, default_value_t = TrainConfig::default().seed)]
    pub seed: u64,
    /// Adam learning rate.
    #[arg(long, default_value_t = TrainConfig::default().lr)]
    pub lr: f64,
    /// The learning rate falls along a cosine to this fraction of --lr over the last stage of
    /// the curriculum (1: constant).
    #[arg(long, default_value_t = TrainConfig::default().lr_floor)]
    pub lr_floor: f64,
    /// Frames per batch (sequential).
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    pub batch: usize,
    /// Curriculum: frames in the first stage.
    #[arg(long, default_value_t = TrainConfig::default().start_frames)]
    pub start_frames: usize,
    /// Curriculum: frames added per stage.
    #[arg(long, default_value_t = TrainConfig::default().grow_frames)]
    pub grow_frames: usize,
    /// Curriculum: epochs per stage before the set grows.
    #[arg(long, default_value_t = TrainConfig::default().epochs_per_stage)]
    pub epochs_per_stage: usize,
    /// Epochs once every frame is in.
    #[arg(long, default_value_t = TrainConfig::default().final_epochs)]
    pub final_epochs: usize,
    /// Write a checkpoint every N steps.
    #[arg(long, default_value_t = TrainConfig::default().checkpoint_every)]
    pub checkpoint_every: u64,
    /// Hold every N-th frame out of training (to evaluate on unseen pairs with `chad eval`).
    #[arg(long)]
    pub holdout_every: Option<usize>,
    /// Hold out the inner frames of gaps `A:B,C:D` (training-frame indices, after held frames
    /// are dropped); A and B stay in and serve as keyframes when evaluating in-betweens.
    #[arg(long)]
    pub holdout_gaps: Option<String>,
    /// Weight of the flow-distillation term: DIS flows between consecutive training frames as a
    /// target for the learned steps (0: the paper's warp loss alone).
    #[arg(long, default_value_t = TrainConfig::default().distill)]
    pub distill: f32,
    /// Weight of the edge-aware second-order smoothness of the learned steps (their second
    /// differences, weighted by exp(−150·|∇I|) of the frame: bends only at edges); 0: off.
    #[arg(long, default_value_t = TrainConfig::default().edge_smooth)]
    pub edge_smooth: f32,
    /// Weight of the warp loss on three coarser levels of an area pyramid (each level's pixel
    /// sees 2, 4, 8 pixels of motion; the full-resolution L1 sees one); 0: off.
    #[arg(long, default_value_t = TrainConfig::default().pyramid)]
    pub pyramid: f32,
    /// Noise on the codes during training, as a fraction of each component's spread (0: none).
    #[arg(long, default_value_t = TrainConfig::default().z_noise)]
    pub z_noise: f32,
    /// How many leading code components the decoder reads (0, or --z or more: all of them).
    #[arg(long, default_value_t = TrainConfig::default().decoder_inputs)]
    pub decoder_inputs: usize,
    /// Keep every N-th training frame out of training as a validation split: the finished model
    /// keeps the decoder of the step that explained those frames' motion best (0: no split, the
    /// last step's decoder). Clips too short or too still for a split train without one.
    #[arg(long, default_value_t = TrainConfig::default().validate_every)]
    pub validate_every: usize,
    /// Resolution of the predicted field before upsampling (a power of two ≥ 4).
    #[arg(long, default_value_t = TrainConfig::default().field_res)]
    pub field_res: usize,
    /// Also fit the generator γ (for `--method gan` and detail transfer on γ's frame): seconds
    /// after the manifold.
    #[arg(long, conflicts_with = "no_gan")]
    pub gan: bool,
    /// Skip the generator γ (the default; kept for scripts written when γ was trained by default).
    #[arg(long, hide = true)]
    pub no_gan: bool,
    /// Also train the in-between refiner ρ (`chad refine`): minutes more training for a gain
    /// within noise on held-out gaps (`docs/methods.md`), so off by default.
    #[arg(long)]
    pub refiner: bool,
    /// Refiner training: Adam steps.
    #[arg(long, default_value_t = RefinerTraining::default().steps)]
    pub refiner_steps: usize,
    /// Continue from the checkpoint beside `--out` (or train only γ when `--out` holds a
    /// finished model without one).
    #[arg(long)]
    pub resume: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl TrainArgs {
    fn preprocess(&self) -> anyhow::Result<Preprocess> {
        let crop = parse_crop(&self.crop, &self.video)?;
        let range = self.range.as_deref().map(parse_range).transpose()?;
        anyhow::ensure!(self.res == 128 || self.res == 256, "--res must be 128 or 256, got {}", self.res);
        anyhow::ensure!(self.stride >= 1, "--stride must be at least 1");
        Ok(Preprocess { crop, res: self.res, range, stride: self.stride })
    }

    fn refiner_training(&self) -> RefinerTraining {
        RefinerTraining { steps: self.refiner_steps, seed: self.seed, ..RefinerTraining::default() }
    }

    fn config(&self) -> anyhow::Result<TrainConfig> {
        Ok(TrainConfig {
            z_dim: self.z,
            seed: self.seed,
            lr: self.lr,
            lr_floor: self.lr_floor,
            batch: self.batch,
            start_frames: self.start_frames,
            grow_frames: self.grow_frames,
            epochs_per_stage: self.epochs_per_stage,
            final_epochs: self.final_epochs,
            checkpoint_every: self.checkpoint_every,
            holdout: Holdout {
                every: self.holdout_every,
                gaps: self.holdout_gaps.as_deref().map(Holdout::parse_gaps).transpose().map_err(anyhow::Error::msg)?.unwrap_or_default(),
            },
            field_res: self.field_res,
            distill: self.distill,
            edge_smooth: self.edge_smooth,
            pyramid: self.pyramid,
            z_noise: self.z_noise,
            decoder_inputs: self.decoder_inputs,
            validate_every: self.validate_every,
            poison_step: None,
        })
    }
}

/// The validation line of a model's training record (see `chad info`).
pub fn validation_summary(training: &serde_json::Value) -> String {
    match serde_json::from_value::<chad::model::train::validate::Validation>(training["validation"].clone()) {
        Ok(v) if training.get("validation").is_some() => v.summary(),
        _ => "none (trained before validation splits existed)".into(),
    }
}

/// The clip to train on: the one `--video`, or a takes file beside the model listing them all.
fn clip_path(args: &TrainArgs) -> anyhow::Result<PathBuf> {
    match &args.videos[..] {
        [one] => Ok(one.clone()),
        takes => {
            let list = args.out.with_extension(video::TAKES_EXT);
            video::write_takes(&list, takes).with_context(|| format!("writing the takes file {}", list.display()))?;
            eprintln!("{} takes, listed in {} (keys name a take and a frame: 2:120)", takes.len(), list.display());
            Ok(list)
        }
    }
}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let args = &TrainArgs { video: clip_path(args)?, ..args.clone() };
    let pre = args.preprocess()?;
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(0) };
    bar.set_style(ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {per_sec} ETA {eta}")?.progress_chars("=> "));
    bar.set_message("decoding");
    let clip = load_clip(args, &pre, &bar)?;
    bar.set_message("fitting PCA");
    bar.set_style(ProgressStyle::with_template("{msg:>24} [{bar:40}] {pos}/{len} ETA {eta}")?.progress_chars("=> "));
    let cfg = args.config()?;
    let source = stored_source_path(&args.video, &args.out);
    let plain = !args.quiet && !std::io::stderr().is_terminal();
    let gcfg = GanConfig::default();
    let mut shown = PhaseProgress { bar: &bar, plain, phase_started: false, in_gan: false };
    let mut model = train_model(&clip, &source, &cfg, args.gan.then_some(&gcfg), &args.out, args.resume, &mut |phase| shown.show(&phase))
        .with_context(|| format!("training on {}", args.video.display()))?;
    if args.refiner && model.refiner.is_none() {
        train_refiner(args, &mut model, &clip, &bar, plain)?;
    }
    report(args, &model, &clip, pre.res, &bar);
    Ok(())
}

/// Decodes and preprocesses `args.video` with a progress bar, and says what was read.
fn load_clip(args: &TrainArgs, pre: &Preprocess, bar: &ProgressBar) -> anyhow::Result<Clip> {
    let on_truncated = if args.allow_truncated { OnTruncated::UseReadable } else { OnTruncated::Refuse };
    let clip = video::load_clip_with(&args.video, pre, !args.keep_held, on_truncated, &mut |done, total| {
        if let Some(t) = total {
            bar.set_length(t as u64);
        }
        bar.set_position(done as u64);
        true
    })
    .map_err(|e| match e {
        VideoError::CutShort { truncation, .. } if truncation.readable > 0 => {
            anyhow::anyhow!("{e}; or pass --allow-truncated to train on the {} readable frames", truncation.readable)
        }
        e => e.into(),
    })
    .with_context(|| format!("reading {}", args.video.display()))?;
    if let Some(t) = clip.source.truncation {
        // A warning, so shown with --quiet too.
        bar.suspend(|| eprintln!("warning: {}: {t}; training on the readable part (--allow-truncated)", args.video.display()));
    }
    bar.println(format!(
        "{}: {} frames read, {} distinct after dropping held frames, {} segment(s)",
        args.video.display(),
        clip.held_to_kept.len(),
        clip.len(),
        clip.segment_ranges().len()
    ));
    Ok(clip)
}

/// Shows training progress on the bar, restarting it when the generator's phase begins.
struct PhaseProgress<'a> {
    bar: &'a ProgressBar,
    /// Without a terminal (a log file, CI) the bar is invisible: print a line now and then.
    plain: bool,
    phase_started: bool,
    in_gan: bool,
}

impl PhaseProgress<'_> {
    /// Shows one step; always asks training to go on.
    fn show(&mut self, phase: &Phase<'_>) -> bool {
        let (step, total, elapsed, message, line) = match phase {
            // The PCA fitted: no step yet.
            Phase::Fitted(_) => return true,
            Phase::Manifold(p) => (
                p.step,
                p.total_steps,
                p.elapsed_secs,
                format!("loss {:.5} ({} fr)", p.loss, p.active_frames),
                format!(
                    "step {}/{}  loss {:.5}  frames {}{}",
                    p.step,
                    p.total_steps,
                    p.loss,
                    p.active_frames,
                    p.validation.map_or(String::new(), |r| format!("  validation {r:.3}"))
                ),
            ),
            Phase::Generator(p) => {
                if !self.in_gan {
                    self.in_gan = true;
                    self.phase_started = false;
                }
                (
                    p.step,
                    p.total_steps,
                    p.elapsed_secs,
                    format!("γ: L1 {:.4}", p.l1),
                    format!("γ fit {}/{}  L1 {:.5}", p.step, p.total_steps, p.l1),
                )
            }
        };
        if !self.phase_started {
            self.bar.reset();
            self.phase_started = true;
        }
        self.bar.set_length(total);
        self.bar.set_position(step);
        self.bar.set_message(message);
        let validated = matches!(phase, Phase::Manifold(p) if p.validation.is_some());
        if self.plain && (step % 50 == 0 || step == total || validated) {
            let eta = elapsed / step as f64 * (total - step) as f64;
            eprintln!("{line}  elapsed {elapsed:.0} s  ETA {eta:.0} s");
        }
        true
    }
}

/// Trains the in-between refiner ρ onto `model` and writes the model again.
fn train_refiner(args: &TrainArgs, model: &mut Model, clip: &Clip, bar: &ProgressBar, plain: bool) -> anyhow::Result<()> {
    let rcfg = args.refiner_training();
    bar.reset();
    bar.set_length(rcfg.steps as u64);
    bar.set_message("refiner: rendering samples");
    let t0 = std::time::Instant::now();
    super::refine::train_onto(model, clip, &rcfg, &mut |step, total, loss| {
        bar.set_position(step as u64);
        bar.set_message(format!("refiner: loss {loss:.4}"));
        if plain && (step % 100 == 0 || step == total) {
            eprintln!("refiner step {step}/{total}  loss {loss:.5}  elapsed {:.0} s", t0.elapsed().as_secs_f64());
        }
        true
    })
    .context("training the in-between refiner")?;
    model.save(&args.out, &Default::default()).with_context(|| format!("writing {}", args.out.display()))
}

/// The closing summary: what each part of the model was trained on and for how long.
fn report(args: &TrainArgs, model: &Model, clip: &Clip, res: u32, bar: &ProgressBar) {
    let record = &model.meta.training;
    bar.println(format!(
        "manifold: {} frames at {}², |Z| = {}, {} steps, final loss {:.5}",
        clip.len(),
        res,
        model.k(),
        record["step"],
        record["losses"].as_array().and_then(|l| l.last()).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN)
    ));
    bar.println(format!("validation: {}", validation_summary(record)));
    bar.finish_and_clear();
    let gan_line = model.meta.gan.as_ref().map_or(String::from("no generator"), |g| {
        format!("generator γ fitted in {:.0} s", g.training["wall_secs"].as_f64().unwrap_or(0.0))
    });
    let refiner_line = model.meta.refiner.as_ref().map_or(String::from("no refiner"), |r| {
        format!("refiner trained {} steps in {:.0} s", r.training["steps"], r.training["wall_secs"].as_f64().unwrap_or(0.0))
    });
    println!(
        "wrote {} (manifold trained {:.0} s; {gan_line}; {refiner_line})",
        args.out.display(),
        model.meta.training["wall_secs"].as_f64().unwrap_or(0.0)
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        args: TrainArgs,
    }

    #[test]
    fn flag_defaults_are_the_library_defaults() {
        let Cmd { args } = Cmd::parse_from(["chad", "--video", "clip.mp4", "--out", "m.chad"]);
        // The crop's default is the whole frame (`full`, read from the clip); the library's
        // default is the centre square.
        assert_eq!(args.crop, "full");
        let Cmd { args } = Cmd::parse_from(["chad", "--video", "clip.mp4", "--out", "m.chad", "--crop", "center"]);
        assert_eq!(args.config().unwrap(), TrainConfig::default());
        assert_eq!(args.refiner_training(), RefinerTraining::default());
        assert_eq!(args.preprocess().unwrap(), Preprocess::default());
    }
}
