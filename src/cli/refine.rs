//! `chad refine`: trains the in-between refiner ρ (`chad::model::refiner`) onto a model that
//! has a manifold, from the model's own clip, and writes the model with it.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use chad::inbetween::refine::{train_refiner, RefinerTraining};
use chad::inbetween::warp::WarpOptions;
use chad::keys;
use chad::model::Model;

#[derive(Debug, clap::Args)]
pub struct RefineArgs {
    /// The model to add a refiner to.
    #[arg(long)]
    pub model: PathBuf,
    /// The clip it was trained on (default: the path stored in the model).
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// Where to write the model with its refiner (default: over `--model`, atomically).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Adam steps.
    #[arg(long, default_value_t = RefinerTraining::default().steps)]
    pub steps: usize,
    /// In-betweens rendered as training samples.
    #[arg(long, default_value_t = RefinerTraining::default().samples)]
    pub samples: usize,
    /// Hidden channels.
    #[arg(long, default_value_t = RefinerTraining::default().config.width)]
    pub width: usize,
    /// Hidden 3×3 layers.
    #[arg(long, default_value_t = RefinerTraining::default().config.hidden)]
    pub hidden: usize,
    /// Adam step size.
    #[arg(long, default_value_t = RefinerTraining::default().lr)]
    pub lr: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

impl RefineArgs {
    pub fn training(&self) -> RefinerTraining {
        let d = RefinerTraining::default();
        RefinerTraining {
            seed: self.seed,
            steps: self.steps,
            samples: self.samples,
            lr: self.lr,
            config: chad::model::refiner::RefinerConfig { width: self.width, hidden: self.hidden },
            ..d
        }
    }
}

/// Trains ρ on `clip` for the default warp (the in-betweens it will correct) and attaches it to
/// `model`; `progress(step, steps, loss)` as in [`train_refiner`]. Shared by `chad refine` and
/// `chad train --refiner`.
pub(super) fn train_onto(
    model: &mut Model,
    clip: &chad::video::Clip,
    cfg: &RefinerTraining,
    progress: &mut dyn FnMut(usize, usize, f32) -> bool,
) -> anyhow::Result<()> {
    let opts = WarpOptions::default();
    let (meta, part) = train_refiner(model, clip, cfg, &opts, &opts.flow_params(), progress)?;
    model.attach_refiner(meta, part);
    Ok(())
}

pub fn run(args: &RefineArgs) -> anyhow::Result<()> {
    let (mut model, _) = Model::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    let clip = keys::training_clip(&args.model, &model, args.video.as_deref())?;
    let cfg = args.training();
    let t0 = Instant::now();
    train_onto(&mut model, &clip, &cfg, &mut |step, total, loss| {
        if step % 100 == 0 || step == total {
            eprintln!("refiner step {step}/{total}  loss {loss:.5}  elapsed {:.0} s", t0.elapsed().as_secs_f64());
        }
        true
    })
    .with_context(|| format!("training the refiner of {}", args.model.display()))?;
    let out = args.out.clone().unwrap_or_else(|| args.model.clone());
    model.save(&out, &Default::default()).with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {} (refiner trained {} steps in {:.0} s)", out.display(), cfg.steps, t0.elapsed().as_secs_f64());
    Ok(())
}
