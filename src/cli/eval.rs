//! `chad eval`: one-step warp reconstruction error of a model on its clip, on pairs seen in
//! training and on held-out pairs, against the no-warp baseline.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use chad::image_buf::warp_cpu;
use chad::keys;
use chad::model::{train::evaluate_pairs, Model};
use chad::pixels::planar_image;
use chad::synth::flow::{dis_flow, FlowParams};
use chad::video::Clip;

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
    if held.0 > 0 {
        let (n, w, b) = flow_pairs(&model, &clip);
        println!("held out, DIS    {n:>6}   {w:.5}   {b:.5}      {:.3}   (optical flow between the two true frames: the ceiling)", w / b);
    }
    Ok(())
}

/// The same one-step L1 on the held-out pairs with DIS flow between the true frames in place
/// of the learned field: `(pairs, warp L1, no-warp L1)`.
fn flow_pairs(model: &Model, clip: &Clip) -> (usize, f64, f64) {
    let res = clip.res as usize;
    let l1 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| f64::from((x - y).abs())).sum::<f64>() / a.len() as f64;
    let (mut n, mut w, mut b) = (0, 0.0, 0.0);
    for i in 0..clip.len().saturating_sub(1) {
        let unseen = model.meta.is_held_out(i) || model.meta.is_held_out(i + 1);
        if !unseen || model.meta.segments[i] != model.meta.segments[i + 1] {
            continue;
        }
        let (f0, f1) = (planar_image(clip.frame(i), res), planar_image(clip.frame(i + 1), res));
        // Backward-warping frame i into i + 1 needs the flow from i + 1 to i.
        let u = dis_flow(f1.view(), f0.view(), &FlowParams::default());
        n += 1;
        w += l1(&warp_cpu(f0.view(), &u), &f1);
        b += l1(&f0, &f1);
    }
    (n, w / n.max(1) as f64, b / n.max(1) as f64)
}
