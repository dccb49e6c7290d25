//! `chad bench paths`: the figures for motion paths, measured outside the test
//! suite. For random keyframe pairs far apart in the training clip and each path kind, prints
//! (a) how far the in-betweens' codes are from the training codes (mean nearest-training-code
//! distance ÷ the median nearest-neighbour distance between training codes: about 1 means "as
//! close to the data as the data is to itself"), (b) the largest change between consecutive
//! output frames, keys included (mean abs pixel difference ÷ the clip's 99th percentile of
//! consecutive training-frame differences: above 1 is a jump the video never makes) and
//! (c) the in-betweens' sharpness (variance of the Laplacian of the grey image) ÷ the mean
//! of the two keyframes' (below 1: blur or ghosting) and (d) the first and last steps (key to
//! first in-between, last in-between to key) ÷ the clip's mean consecutive-frame difference
//! (near 1: the motion leaves and reaches the keys at the video's own pace) and (e) the same
//! steps ÷ the clip's mean *motion* step: the change that moving each frame's pixels onto the
//! next (DIS flow, bilinear warp) makes, without the part no motion explains (sensor noise,
//! compression, light), which a warp in-between cannot make either.

use std::time::Instant;

use anyhow::Context;
use clap::Args;

use chad::hash::fingerprint;
use chad::image_buf::warp_cpu;
use chad::inbetween::warp::{FlowMotion, Motion, WarpOptions};
use chad::inbetween::{DetailParams, Method};
use chad::keys::{self, Key};
use chad::model::Model;
use chad::path::graph::sq_dist;
use chad::path::{self, Ease, HopCost, ManifoldOptions, PathKind, Segment, TimedKey};
use chad::pixels;
use chad::rng::SplitMix64;
use chad::synth::flow::{dis_flow, FlowParams};
use chad::synth::metrics;
use chad::video::{self, mean_abs_diff};

use super::report::Report;
use super::stats::percentile;

#[derive(Debug, Args)]
pub struct BenchPathsArgs {
    #[command(flatten)]
    pub clip: super::ModelArgs,
    #[command(flatten)]
    pub keys: super::PairArgs,
    /// Manifold smoothing strengths to compare (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0,1,4")]
    pub smooth: Vec<f64>,
    /// Neighbours per training code in the manifold graph.
    #[arg(long, default_value_t = path::DEFAULT_NEIGHBOURS)]
    pub neighbours: usize,
    /// In-between methods to render every path with (comma-separated; `gan` needs a generator).
    #[arg(long, value_delimiter = ',', default_value = "warp")]
    pub methods: Vec<Method>,
    /// λ for `--methods detail`.
    #[arg(long, default_value_t = DetailParams::default().lambda)]
    pub lambda: f32,
    /// The flow motion's fallback towards the dissolve where the keys' flow is not borne out
    /// (as `chad interpolate --fallback`).
    #[arg(long, action = clap::ArgAction::Set, default_value_t = FlowMotion::default().fallback)]
    pub fallback: bool,
    /// One JSON object per figure on standard output (the prose goes to standard error).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &BenchPathsArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.keys.pairs >= 1 && args.keys.frames >= 1, "--pairs and --frames must be at least 1");
    let out = Report::new("bench-paths", args.json);
    let (model, _) = Model::load(&args.clip.model).with_context(|| format!("loading {}", args.clip.model.display()))?;
    let src = keys::source_path(&args.clip.model, &model.meta, args.clip.video.as_deref())?;
    let detect_held = model.meta.held_to_kept.len() != model.meta.numbers.len();
    let clip = video::load_clip(&src, &model.meta.preprocess, detect_held, &mut |_, _| true)
        .with_context(|| format!("reading {}", src.display()))?;
    let same = clip.len() == model.meta.hashes.len() && (0..clip.len()).all(|i| fingerprint(clip.frame(i)) == model.meta.hashes[i]);
    anyhow::ensure!(same, "{} is not the clip this model was trained on", src.display());
    let (n, k, res) = (clip.len(), model.k(), model.meta.res());

    let t0 = Instant::now();
    let graph = path::model_graph(&model, args.neighbours);
    let graph_s = t0.elapsed().as_secs_f64();
    let nn: Vec<f64> = (0..n).map(|i| nearest(&model, model.code(i), Some(i))).collect();
    let median_nn = percentile(&nn, 0.5);
    // Consecutive frames of one segment: frame i − 1 and frame i.
    let pairs: Vec<usize> = (1..n).filter(|&i| clip.segments[i] == clip.segments[i - 1]).collect();
    let steps: Vec<f64> = pairs.iter().map(|&i| f64::from(mean_abs_diff(clip.frame(i - 1), clip.frame(i)))).collect();
    let p99 = percentile(&steps, 0.99);
    let mean_step = steps.iter().sum::<f64>() / steps.len().max(1) as f64;
    let (motion_step, residual) = motion_steps(&clip, &pairs, res);
    out.say(format!(
        "{}: {n} training frames, |Z| = {k}, {res}²; kNN graph (k = {}) built in {graph_s:.3} s; median NN code distance {median_nn:.2}; \
         p99 consecutive-frame MAD {p99:.2}, mean {mean_step:.2}: motion {motion_step:.2} (a frame warped onto the next by DIS; \
         {residual:.2} of it left unexplained)",
        args.clip.model.display(),
        args.neighbours
    ));

    let mut rng = SplitMix64::new(args.keys.seed);
    let mut pairs = Vec::new();
    while pairs.len() < args.keys.pairs {
        let (a, b) = (rng.below(n), rng.below(n));
        if clip.numbers[a].abs_diff(clip.numbers[b]) >= args.keys.min_gap {
            pairs.push((a, b));
        }
    }
    let opts = |smooth: f64, cost: HopCost| ManifoldOptions { neighbours: args.neighbours, smooth, cost, ..ManifoldOptions::default() };
    let mut kinds: Vec<(String, PathKind, ManifoldOptions)> = vec![
        ("linear".into(), PathKind::Linear, ManifoldOptions::default()),
        ("spline".into(), PathKind::Spline, ManifoldOptions::default()),
    ];
    for cost in [HopCost::Distance, HopCost::Squared] {
        kinds.extend(args.smooth.iter().map(|&s| (format!("manifold {} s={s}", cost.name()), PathKind::Manifold, opts(s, cost))));
    }
    out.say(format!(
        "{} pairs ≥ {} frames apart, {} in-betweens each (seed {})\n",
        args.keys.pairs, args.keys.min_gap, args.keys.frames, args.keys.seed
    ));
    out.say(
        "path                       (a) code→data   (b) max step: mean   worst   (c) sharpness   (d) first, last step   (e) ÷ motion step   time/pair",
    );
    let last = u32::try_from(args.keys.frames + 1).context("--frames is too large")?;
    let bench = PathBench { model: &model, clip: &clip, graph: &graph, pairs: &pairs, last, median_nn, p99, mean_step, motion_step };
    for &method in &args.methods {
        let how = path::Render {
            method,
            detail: DetailParams { lambda: args.lambda, ..DetailParams::default() },
            clip: Some(&clip),
            warp: WarpOptions {
                motion: Motion::Flow(FlowMotion { fallback: args.fallback, ..FlowMotion::default() }),
                ..WarpOptions::default()
            },
            ..path::Render::default()
        };
        if args.methods.len() > 1 {
            out.say(format!("method {}:", method.name()));
        }
        for (name, kind, opts) in &kinds {
            bench.row(&out, &how, name, *kind, opts)?;
        }
    }
    Ok(())
}

/// What every row of the bench shares: the model, its clip and graph, the pairs, and the
/// clip's scales the figures are measured in.
struct PathBench<'a> {
    model: &'a Model,
    clip: &'a video::Clip,
    graph: &'a path::KnnGraph,
    pairs: &'a [(usize, usize)],
    /// The time of the second key (in-betweens + 1).
    last: u32,
    median_nn: f64,
    p99: f64,
    mean_step: f64,
    motion_step: f64,
}

impl PathBench<'_> {
    /// The row of path `name` (`kind` with `opts`) over every pair, rendered by `how`.
    fn row(&self, out: &Report, how: &path::Render, name: &str, kind: PathKind, opts: &ManifoldOptions) -> anyhow::Result<()> {
        let (k, res) = (self.model.k(), self.model.meta.res());
        let (mut off, mut step_mean, mut step_worst, mut sharp, mut ends) = (0.0, 0.0, 0f64, 0.0, (0.0, 0.0));
        let t = Instant::now();
        for &(a, b) in self.pairs {
            let key = |i: usize, time: u32| TimedKey {
                key: Key::from_clip(self.clip, i, self.model.code(i).to_vec()),
                time,
                training_index: Some(i),
            };
            let keys = [key(a, 0), key(b, self.last)];
            let plans = path::plan(&keys, &[Segment::new(kind, Ease::Linear)], Some(self.graph), opts)?;
            let planar = path::render(Some(self.model), self.model.meta.res(), &keys, &plans, how)?;
            let frames: Vec<Vec<u8>> = planar.iter().map(|f| pixels::to_image(f, res).into_raw()).collect();
            let codes = &plans[0].codes;
            off += codes.chunks(k).map(|z| nearest(self.model, z, None)).sum::<f64>() / (codes.len() / k) as f64 / self.median_nn;
            let worst = frames.windows(2).map(|w| f64::from(mean_abs_diff(&w[0], &w[1]))).fold(0.0, f64::max) / self.p99;
            step_mean += worst;
            step_worst = step_worst.max(worst);
            let step = |i: usize| f64::from(mean_abs_diff(&frames[i], &frames[i + 1])) / self.mean_step;
            ends = (ends.0 + step(0), ends.1 + step(frames.len() - 2));
            let sharpness = |f: &[f32]| metrics::sharpness(f, 3, res, res);
            let inb = &planar[1..planar.len() - 1];
            let keys_sharp = 0.5 * (sharpness(&planar[0]) + sharpness(&planar[planar.len() - 1]));
            sharp += inb.iter().map(|f| sharpness(f)).sum::<f64>() / inb.len() as f64 / keys_sharp;
        }
        let m = self.pairs.len() as f64;
        let secs = t.elapsed().as_secs_f64() / m;
        out.say(format!(
            "{name:<27} {:>12.2}   {:>18.2}   {step_worst:>5.2}   {:>13.3}   {:>9.2}, {:>4.2}   {:>10.2}, {:>4.2}   {secs:>12.2} s",
            off / m,
            step_mean / m,
            sharp / m,
            ends.0 / m,
            ends.1 / m,
            ends.0 / m * self.mean_step / self.motion_step,
            ends.1 / m * self.mean_step / self.motion_step,
        ));
        let at = serde_json::json!({ "res": res, "method": how.method.name(), "path": name, "pairs": self.pairs.len(), "frames": self.last - 1 });
        for (figure, value, unit) in [
            ("code_to_data", off / m, "× median NN distance"),
            ("max_step_mean", step_mean / m, "× p99 step"),
            ("max_step_worst", step_worst, "× p99 step"),
            ("sharpness", sharp / m, "ratio to keys"),
            ("first_step", ends.0 / m, "× mean step"),
            ("last_step", ends.1 / m, "× mean step"),
            ("first_step_motion", ends.0 / m * self.mean_step / self.motion_step, "× mean motion step"),
            ("last_step_motion", ends.1 / m * self.mean_step / self.motion_step, "× mean motion step"),
            ("time_per_pair", secs, "s"),
        ] {
            out.figure(figure, value, unit, at.clone());
        }
        Ok(())
    }
}

/// Most consecutive pairs [`motion_steps`] measures (evenly spaced over the clip).
const MOTION_PAIRS: usize = 200;

/// The clip's mean motion step and what is left of a step after it: over (at most
/// [`MOTION_PAIRS`] of) the consecutive frame pairs `pairs` (frame i − 1 and frame i), frame
/// i − 1 warped onto frame i by the DIS flow between them, the mean of MAD(warped, frame i − 1)
/// and of MAD(warped, frame i).
fn motion_steps(clip: &video::Clip, pairs: &[usize], res: usize) -> (f64, f64) {
    let every = pairs.len().div_ceil(MOTION_PAIRS).max(1);
    let params = FlowParams::default();
    let (moved, left): (Vec<f64>, Vec<f64>) = pairs
        .iter()
        .step_by(every)
        .map(|&i| {
            let (prev, next) = (clip.frame(i - 1), clip.frame(i));
            let (p, n) = (pixels::planar_image(prev, res), pixels::planar_image(next, res));
            // The flow from frame i back to frame i − 1: backward-warping i − 1 by it gives i.
            let warped = pixels::to_image(&warp_cpu(p.view(), &dis_flow(n.view(), p.view(), &params)), res).into_raw();
            (f64::from(mean_abs_diff(&warped, prev)), f64::from(mean_abs_diff(&warped, next)))
        })
        .unzip();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    (mean(&moved), mean(&left))
}

/// Distance from `z` to the nearest training code (other than `skip`).
fn nearest(model: &Model, z: &[f32], skip: Option<usize>) -> f64 {
    (0..model.meta.numbers.len()).filter(|&j| Some(j) != skip).map(|j| sq_dist(z, model.code(j))).fold(f64::INFINITY, f64::min).sqrt()
}
