//! `chad bench far`: in-betweens between keys far apart in the clip, measured against the
//! clip's own footage. For random key pairs at least `--min-gap` source frames apart (at most
//! half the clip), every row renders `--frames` in-betweens; the real-footage row scores
//! windows of the clip itself (each with its own frames left out of the reference), which is
//! what each column's "good" looks like on this clip. Columns, per pair then mean ± standard
//! error over the pairs:
//! - **ghost**: each in-between against the 4 training frames nearest to it in a PCA-50 space
//!   of 64² frames, each warped onto it by DIS (OpenCV's medium preset); the smallest mean
//!   absolute difference, ÷ the clip's median of the same for real frames against frames at
//!   least [`GHOST_APART`] kept frames away. A double exposure or a torn warp is explained by no
//!   single real frame aligned to it.
//! - **realism**: distance to the nearest real frame in that PCA space ÷ the clip's median
//!   leave-one-out nearest-neighbour distance; **near-copy %**: in-betweens within
//!   [`NEAR_COPY`] of that median of a real frame.
//! - **step**: mean frame-to-frame change (keys included) ÷ the clip's mean; **jump**: the
//!   largest ÷ the clip's 99th percentile; **seam**: the mean of the first and last step ÷ the
//!   sequence's mean step; **pop**: the larger of the first and last step ÷ the sequence's
//!   mean step (a pop into or out of a key that the seam's mean of the two hides).
//!
//! Under each row's means, its worst pair: the largest value of every column over the pairs
//! (the smallest sharpness, the seam farthest from 1), since a mean hides one bad pair.
//! - **sharpness**: the in-betweens' (variance of the Laplacian) ÷ the keys'; **ms** per
//!   in-between (rendering only).
//!
//! Rows *gan linear* and *detail on gan linear* (γ's frames on the straight line, and detail
//! transfer onto them) run only when the model has γ.
//!
//! A second calibration row, "footage between keys", is the clip's own frames from one key to
//! the other (pairs in one stretch), resampled to the rows' frame count: real motion played at
//! the pace the in-betweens give it, which says what step and jump showing it must cost.

use std::collections::HashSet;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use chad::inbetween::detail::{Align, DetailParams, Structure};
use chad::inbetween::warp::WarpOptions;
use chad::inbetween::Method;
use chad::keys::{self, Key};
use chad::model::Model;
use chad::path::{self, Ease, HopCost, ManifoldOptions, Pace, PathKind, Segment, TimedKey};
use chad::pixels;
use chad::video::Clip;

mod reference;

use reference::{Reference, Scores, COLUMNS};

use super::report::Report;
use super::stats::mean_se;

#[derive(Debug, Args)]
pub struct BenchFarArgs {
    #[command(flatten)]
    pub clip: super::ModelArgs,
    #[command(flatten)]
    pub keys: super::PairArgs,
    /// What manifold and footage paths minimise.
    #[arg(long, value_enum, default_value_t = ManifoldOptions::default().cost)]
    pub hop_cost: HopCost,
    /// Rows to run (comma-separated names; default: all).
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<String>,
    /// Each pair's figures under its row's.
    #[arg(long)]
    pub per_pair: bool,
    /// How direct paths through the training frames are (0 to 1, as `chad interpolate`).
    #[arg(long, default_value_t = 0.0)]
    pub directness: f64,
    /// Only pairs whose keys lie in different stretches of the clip (different takes of a
    /// model of several, or across a folder's numbering gap), however far apart.
    #[arg(long)]
    pub across: bool,
    /// One JSON object per figure on standard output (the prose goes to standard error).
    #[arg(long)]
    pub json: bool,
}

/// The rows that need the model's generator γ (skipped without one): γ's frames on the
/// straight line, and detail transfer onto them (flow-aligned, λ as the default).
const GAN_ROWS: [&str; 2] = ["gan linear", "detail on gan linear"];

/// What a row renders.
struct Row {
    name: &'static str,
    method: Method,
    path: PathKind,
    warp: WarpOptions,
    pace: Pace,
    /// Detail transfer's settings (its structure: the warp's or γ's).
    detail: DetailParams,
}

fn rows() -> Vec<Row> {
    let row = |name, method, path, warp| Row { name, method, path, warp, pace: Pace::Even, detail: DetailParams::default() };
    let on_gan = DetailParams { structure: Structure::Gan, align: Align::Flow, ..DetailParams::default() };
    let default = WarpOptions::default();
    vec![
        row("crossfade", Method::Crossfade, PathKind::Linear, default),
        row("flow", Method::Flow, PathKind::Linear, default),
        row("paper warp", Method::Warp, PathKind::Linear, WarpOptions::PLAIN),
        row("warp linear (old default)", Method::Warp, PathKind::Linear, default),
        row("warp spline", Method::Warp, PathKind::Spline, default),
        row("warp manifold", Method::Warp, PathKind::Manifold, default),
        row("auto (default)", Method::Warp, PathKind::Auto, default),
        Row { pace: Pace::Filmed, ..row("footage filmed", Method::Warp, PathKind::Footage, default) },
        row(GAN_ROWS[0], Method::Gan, PathKind::Linear, default),
        Row { detail: on_gan, ..row(GAN_ROWS[1], Method::Detail, PathKind::Linear, default) },
    ]
}

pub fn run(args: &BenchFarArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.keys.pairs >= 1 && args.keys.frames >= 1, "--pairs and --frames must be at least 1");
    let out = Report::new("bench-far", args.json);
    let (model, _) = Model::load(&args.clip.model).with_context(|| format!("loading {}", args.clip.model.display()))?;
    let clip = keys::training_clip(&args.clip.model, &model, args.clip.video.as_deref()).context("reading the training frames")?;
    let (n, res) = (clip.len(), model.meta.res());
    let t0 = Instant::now();
    let reference = Reference::new(&clip, res)?;
    let span = clip.numbers.iter().max().copied().unwrap_or(0) - clip.numbers.iter().min().copied().unwrap_or(0);
    let min_gap = args.keys.min_gap.min(span / 2).max(1);
    out.say(format!(
        "{}: {n} training frames at {res}²; reference in {:.1} s: ghost median {:.2}, NN distance {:.3}, mean step {:.2}, p99 step {:.2}",
        args.clip.model.display(),
        t0.elapsed().as_secs_f64(),
        reference.ghost,
        reference.nn,
        reference.mean_step,
        reference.p99_step
    ));
    let pairs = match args.across {
        true => super::across_pairs(&clip, args.keys.pairs, args.keys.seed)?,
        false => super::far_pairs(&clip, args.keys.pairs, min_gap, args.keys.seed)?,
    };
    let apart = if args.across { "in different stretches".to_string() } else { format!("≥ {min_gap} source frames apart") };
    out.say(format!("{} pairs {apart}, {} in-betweens each (seed {})", pairs.len(), args.keys.frames, args.keys.seed));
    let label = |i: usize| chad::video::number_label(clip.numbers[i]);
    out.say(format!(
        "pairs (source frames): {}\n",
        pairs.iter().enumerate().map(|(p, &(a, b))| format!("{p}: {}→{}", label(a), label(b))).collect::<Vec<_>>().join(", ")
    ));
    out.say(format!("{:<26} {}", "row", COLUMNS.map(|c| format!("{:>14}", c.0)).join(" ")));
    let graph = path::model_graph(&model, path::DEFAULT_NEIGHBOURS);
    let last = u32::try_from(args.keys.frames + 1).context("--frames is too large")?;
    let wanted = |name: &str| args.rows.is_empty() || args.rows.iter().any(|r| r == name);
    let mut rendered: Vec<(&'static str, Vec<Scores>)> = Vec::new();
    for row in rows().iter().filter(|r| wanted(r.name) && (model.gan.is_some() || !GAN_ROWS.contains(&r.name))) {
        let mut scores = Vec::with_capacity(pairs.len());
        for &(a, b) in &pairs {
            let key =
                |i: usize, time: u32| TimedKey { key: Key::from_clip(&clip, i, model.code(i).to_vec()), time, training_index: Some(i) };
            let keys = [key(a, 0), key(b, last)];
            let opts = ManifoldOptions { pace: row.pace, cost: args.hop_cost, ..ManifoldOptions::default() };
            let how = path::Render {
                method: row.method,
                clip: Some(&clip),
                warp: row.warp,
                detail: row.detail.clone(),
                ..path::Render::default()
            };
            let t = Instant::now();
            let segment = Segment::new(row.path, Ease::Linear).direct(args.directness);
            let plans = path::plan(&keys, &[segment], Some(&graph), &opts)?;
            let planar = path::render(Some(&model), model.meta.res(), &keys, &plans, &how)?;
            let ms = t.elapsed().as_secs_f64() * 1e3 / args.keys.frames as f64;
            let frames: Vec<Vec<u8>> = planar.iter().map(|f| pixels::to_image(f, res).into_raw()).collect();
            scores.push(Scores { ms, ..reference.score(&frames, &|_| false) });
        }
        report_row(&out, row.name, &scores, res, args);
        rendered.push((row.name, scores));
    }
    paired(&out, &rendered, args);
    calibration_rows(&out, &reference, &clip, &pairs, args)?;
    Ok(())
}

/// The two calibration rows: the clip's own frames between the keys, and windows of real
/// footage scored without their own frames.
fn calibration_rows(out: &Report, reference: &Reference, clip: &Clip, pairs: &[(usize, usize)], args: &BenchFarArgs) -> anyhow::Result<()> {
    let res = reference.res;
    let wanted = |name: &str| args.rows.is_empty() || args.rows.iter().any(|r| r == name);
    // The footage between the keys themselves, at the pace 32 in-betweens give it (pairs of one
    // stretch only): what showing the real motion between the poses costs in step and jump.
    let between: Vec<Vec<Vec<u8>>> = pairs
        .iter()
        .filter(|&&(a, b)| clip.segments[a] == clip.segments[b])
        .map(|&(a, b)| {
            let last = args.keys.frames + 1;
            (0..=last).map(|k| clip.frame((a as i64 + (b as i64 - a as i64) * k as i64 / last as i64) as usize).to_vec()).collect()
        })
        .collect();
    if wanted("footage between keys") && !between.is_empty() {
        let scores: Vec<Scores> = between.iter().map(|frames| reference.score(frames, &|_| false)).collect();
        report_row(out, "footage between keys", &scores, res, args);
    }
    if wanted("real footage") {
        let windows = real_windows(clip, args.keys.frames + 2, args.keys.pairs, args.keys.seed);
        anyhow::ensure!(!windows.is_empty(), "no stretch of the clip holds {} frames", args.keys.frames + 2);
        let scores: Vec<Scores> = windows
            .iter()
            .map(|w| {
                let frames: Vec<Vec<u8>> = w.clone().map(|i| clip.frame(i).to_vec()).collect();
                let inside: HashSet<usize> = w.clone().collect();
                reference.score(&frames, &|j| inside.contains(&j))
            })
            .collect();
        report_row(out, "real footage", &scores, res, args);
    }
    Ok(())
}

/// Prints a row (mean ± standard error over the pairs) and its JSON figures.
fn report_row(out: &Report, name: &str, scores: &[Scores], res: usize, args: &BenchFarArgs) {
    let stats: Vec<(f64, f64)> = (0..COLUMNS.len()).map(|c| mean_se(&scores.iter().map(|s| s.values()[c]).collect::<Vec<_>>())).collect();
    out.say(format!(
        "{name:<26} {}",
        stats.iter().map(|(m, se)| format!("{:>14}", format!("{m:.3}±{se:.3}"))).collect::<Vec<_>>().join(" ")
    ));
    for ((figure, unit), (m, se)) in COLUMNS.iter().zip(&stats) {
        let at = serde_json::json!({ "res": res, "row": name, "pairs": scores.len(), "frames": args.keys.frames, "se": se, "seed": args.keys.seed });
        out.figure(figure, *m, unit, at);
    }
    if args.per_pair {
        for (i, s) in scores.iter().enumerate() {
            out.say(format!("{:<26} {}", format!("  pair {i}"), s.values().map(|v| format!("{v:>14.3}")).join(" ")));
        }
    }
    let worst = worst(scores);
    out.say(format!("{:<26} {}", "  worst pair", worst.iter().map(|(_, w)| format!("{w:>14.3}")).collect::<Vec<_>>().join(" ")));
    for ((figure, unit), (pair, w)) in COLUMNS.iter().zip(&worst) {
        let at = serde_json::json!({ "res": res, "row": name, "pair": pair, "pairs": scores.len(), "frames": args.keys.frames, "seed": args.keys.seed });
        out.figure(&format!("worst {figure}"), *w, unit, at);
    }
}

/// Each column's worst value over the pairs and the pair (its index) that has it: the
/// largest, but the smallest sharpness and the seam farthest from 1.
fn worst(scores: &[Scores]) -> Vec<(usize, f64)> {
    (0..COLUMNS.len())
        .map(|c| {
            let badness = |s: &Scores| match COLUMNS[c].0 {
                "sharpness" => -s.values()[c],
                "seam" => (s.values()[c] - 1.0).abs(),
                _ => s.values()[c],
            };
            let i = (0..scores.len()).max_by(|&a, &b| badness(&scores[a]).total_cmp(&badness(&scores[b]))).unwrap_or(0);
            (i, scores.get(i).map_or(f64::NAN, |s| s.values()[c]))
        })
        .collect()
}

/// A paired column: its name, how to read it from a sequence's scores, and whether higher is better.
type Column = (&'static str, fn(&Scores) -> f64, bool);

/// The row each other row is compared with, pair by pair.
const BASELINE: &str = "warp linear (old default)";

/// Each row against [`BASELINE`] on the same pairs: mean ± standard error of the per-pair
/// difference of every column, and on how many pairs the row is better (lower ghost, realism,
/// jump; higher sharpness; a seam nearer 1).
fn paired(out: &Report, rendered: &[(&'static str, Vec<Scores>)], args: &BenchFarArgs) {
    let Some((_, base)) = rendered.iter().find(|(name, _)| *name == BASELINE) else { return };
    out.say(format!("\npaired against {BASELINE}, per pair: row − baseline, mean ± s.e. (pairs where the row is better)"));
    let cols: [Column; 6] = [
        ("ghost", |s| s.ghost, false),
        ("realism", |s| s.realism, false),
        ("jump", |s| s.jump, false),
        ("seam off 1", |s| (s.seam - 1.0).abs(), false),
        ("pop", |s| s.pop, false),
        ("sharpness", |s| s.sharpness, true),
    ];
    out.say(format!("{:<26} {}", "row", cols.map(|c| format!("{:>22}", c.0)).join(" ")));
    for (name, scores) in rendered.iter().filter(|(name, _)| *name != BASELINE) {
        let cells: Vec<String> = cols
            .iter()
            .map(|&(figure, get, higher)| {
                let d: Vec<f64> = scores.iter().zip(base).map(|(r, b)| get(r) - get(b)).collect();
                let wins = d.iter().filter(|&&x| if higher { x > 0.0 } else { x < 0.0 }).count();
                let (m, se) = mean_se(&d);
                let at = serde_json::json!({ "row": name, "against": BASELINE, "pairs": d.len(), "frames": args.keys.frames, "se": se, "wins": wins, "seed": args.keys.seed });
                out.figure(&format!("{figure} difference"), m, "per pair", at);
                format!("{:>22}", format!("{m:+.3}±{se:.3} ({wins}/{})", d.len()))
            })
            .collect();
        out.say(format!("{name:<26} {}", cells.join(" ")));
    }
    out.say("");
}

/// Up to `count` windows of `len` consecutive kept frames inside one segment of the clip,
/// spread evenly over the clip's possible starts (`seed` shifts them).
fn real_windows(clip: &Clip, len: usize, count: usize, seed: u64) -> Vec<std::ops::Range<usize>> {
    let starts: Vec<usize> = (0..clip.len().saturating_sub(len - 1)).filter(|&s| clip.segments[s] == clip.segments[s + len - 1]).collect();
    if starts.is_empty() {
        return Vec::new();
    }
    let shift = (seed as usize) % starts.len();
    (0..count.min(starts.len()))
        .map(|k| starts[(shift + k * starts.len() / count.min(starts.len())) % starts.len()])
        .map(|s| s..s + len)
        .collect()
}
