//! `chad eval`: one-step warp reconstruction error of a model on its clip, on pairs seen in
//! training and on held-out pairs, against the no-warp baseline.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use chad::keys;
use chad::model::{train::evaluate_pairs, Model};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The model file.
    #[arg(long)]
    pub model: PathBuf,
    /// The training clip, if it is not where the model file says.
    #[arg(long)]
    pub video: Option<PathBuf>,
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let (model, _) = Model::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    let clip = keys::training_clip(&args.model, &model, args.video.as_deref())?;
    let [seen, held] = evaluate_pairs(&model, &clip)?;
    println!("pairs            count   warp L1   no-warp L1   ratio");
    for (name, (n, w, b)) in [("seen in training", seen), ("held out", held)] {
        if n > 0 {
            println!("{name:<16} {n:>6}   {w:.5}   {b:.5}      {:.3}", w / b);
        }
    }
    Ok(())
}
