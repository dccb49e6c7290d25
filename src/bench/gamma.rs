//! `chad bench gamma`: the generator γ on a model's held-out frames. Fits γ to the model (or
//! takes the one it has, `--stored`) and pairs γ(x(z)) of each held-out frame's code against
//! the PCA's reconstruction from the same code's first 16 components (what the decoder reads):
//! PSNR (mean ± s.e. of the per-frame difference, frames won) and sharpness over the true
//! frame's. With `--strip DIR`, a PNG of a few held-out frames: the truth, the PCA's 16, γ.
//! With `--lambda`, how much λ's travel changes detail transfer on γ's frame and on the warp's.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use chad::model::gan::anchors::{self, AnchorConfig, Anchors};
use chad::model::Model;
use chad::pixels::planar;
use chad::synth::metrics;

use super::report::Report;
use super::stats::mean_se;

#[derive(Debug, Args)]
pub struct BenchGammaArgs {
    /// A model trained with held-out frames (`--holdout-every` or `--holdout-gaps`).
    #[arg(long)]
    pub model: PathBuf,
    /// The training clip, if it is not where the model file says.
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// Code components of the PCA reconstruction paired against.
    #[arg(long, default_value_t = 16)]
    pub components: usize,
    /// Measure the model's own γ instead of fitting one.
    #[arg(long)]
    pub stored: bool,
    /// Write a strip of held-out frames (truth, PCA, γ) into this folder.
    #[arg(long)]
    pub strip: Option<PathBuf>,
    /// Also measure λ's travel: detail transfer on γ's frame and on the warp in-between, on
    /// the model's first held-out gap of 8 frames or more, at λ from 0 to 1000.
    #[arg(long)]
    pub lambda: bool,
    /// One JSON object per figure on standard output.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &BenchGammaArgs) -> anyhow::Result<()> {
    let out = Report::new("bench-gamma", args.json);
    let (model, _) = Model::load(&args.model).with_context(|| format!("loading {}", args.model.display()))?;
    let clip = chad::keys::training_clip(&args.model, &model, args.video.as_deref())?;
    let held: Vec<usize> = (0..model.meta.numbers.len()).filter(|&i| model.meta.is_held_out(i)).collect();
    anyhow::ensure!(!held.is_empty(), "{} has no held-out frames: train it with --holdout-every or --holdout-gaps", args.model.display());
    let gamma = gamma_of(args, &model, &clip, out)?;
    let res = model.meta.res();
    let (mut diffs, mut ours, mut pcas, mut sharp_g, mut sharp_p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut strip = Vec::new();
    let started = Instant::now();
    for (n, &i) in held.iter().enumerate() {
        let truth = planar(clip.frame(i), res);
        let x = model.low_fields(model.code(i))?.flatten_all()?.to_vec1::<f32>()?;
        let g = gamma.draw(&model, model.code(i), &x)?;
        let p = anchors::truncated_reconstruction(&model, model.code(i), args.components);
        let (pg, pp) = (metrics::psnr(&g, &truth), metrics::psnr(&p, &truth));
        let st = metrics::sharpness(&truth, 3, res, res).max(1e-12);
        sharp_g.push((metrics::sharpness(&g, 3, res, res) / st).ln());
        sharp_p.push((metrics::sharpness(&p, 3, res, res) / st).ln());
        diffs.push(pg - pp);
        ours.push(pg);
        pcas.push(pp);
        if n % (held.len() / 6).max(1) == 0 && strip.len() < 6 {
            strip.push((truth, p, g));
        }
    }
    let per_frame = started.elapsed().as_secs_f64() * 1e3 / held.len() as f64;
    let (d, se) = mean_se(&diffs);
    let wins = diffs.iter().filter(|&&d| d > 0.0).count();
    let gm = |v: &[f64]| (v.iter().sum::<f64>() / v.len() as f64).exp();
    out.say(format!(
        "{} held-out frames: γ {:.2} dB (sharpness {:.2}), PCA from {} components {:.2} dB (sharpness {:.2}); γ − PCA {d:+.2} ± {se:.2} dB, {wins}/{} won; γ {per_frame:.1} ms per frame",
        held.len(),
        super::stats::mean(&ours),
        gm(&sharp_g),
        args.components,
        super::stats::mean(&pcas),
        gm(&sharp_p),
        held.len()
    ));
    for (name, keep) in [("inside gaps", true), ("between training frames", false)] {
        let pick: Vec<usize> =
            (0..held.len()).filter(|&n| model.meta.holdout.gaps.iter().any(|&(a, b)| a < held[n] && held[n] < b) == keep).collect();
        if pick.is_empty() {
            continue;
        }
        let d: Vec<f64> = pick.iter().map(|&n| diffs[n]).collect();
        let (m, e) = mean_se(&d);
        out.say(format!(
            "  {name}: {} frames, γ − PCA {m:+.2} ± {e:.2} dB, {}/{} won",
            pick.len(),
            d.iter().filter(|&&v| v > 0.0).count(),
            pick.len()
        ));
    }
    out.figure("gamma_minus_pca_db", d, "dB", serde_json::json!({ "se": se, "wins": wins, "frames": held.len() }));
    if let Some(dir) = &args.strip {
        let rows: Vec<Vec<&[f32]>> = strip.iter().map(|(a, b, c)| vec![&a[..], &b[..], &c[..]]).collect();
        write_grid(&dir.join("gamma_heldout.png"), &rows, res)?;
        out.say(format!("wrote {}", dir.join("gamma_heldout.png").display()));
    }
    if args.lambda {
        let mut model = model;
        model.gan = Some(chad::model::file::GanPart { anchors: gamma });
        lambda_travel(&model, &clip, out, args.strip.as_deref())?;
    }
    Ok(())
}

/// The model's own γ (`--stored`), or one fitted now, its fit reported.
fn gamma_of(args: &BenchGammaArgs, model: &Model, clip: &chad::video::Clip, out: Report) -> anyhow::Result<Anchors> {
    if args.stored {
        return model.gan.as_ref().map(|g| g.anchors.clone()).with_context(|| format!("{} has no generator", args.model.display()));
    }
    let started = Instant::now();
    let (g, means) = anchors::fit(model, clip, AnchorConfig::for_model(model), &mut |_| true)?;
    let best = means.iter().copied().fold(f32::INFINITY, f32::min);
    out.say(format!(
        "fit in {:.1} s: {} candidates at spread {}, radius {} (L1 {best:.4}; two at the least spread {:.4})",
        started.elapsed().as_secs_f64(),
        g.config().neighbours,
        g.config().spread,
        g.config().radius,
        means[0]
    ));
    out.figure("fit_secs", started.elapsed().as_secs_f64(), "s", serde_json::json!({}));
    Ok(g)
}

/// λ stops of the travel measured, smallest first (0 is the slider's left end).
const LAMBDA_STOPS: [f32; 8] = [0.0, 0.001, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0];

/// The stops of the editor's slider: its left end (0), its least positive value, its right end.
const SLIDER_STOPS: [f32; 3] = [0.0, 0.01, 100.0];

/// Detail transfer on γ's structure and on the warp's along the λ travel, on the model's first
/// held-out gap of at least 8 frames: the mean absolute difference between consecutive stops
/// and across the whole travel; with `strip`, the middle in-between at three stops.
fn lambda_travel(model: &Model, clip: &chad::video::Clip, out: Report, strip: Option<&std::path::Path>) -> anyhow::Result<()> {
    use chad::inbetween::{synthesize, DetailParams, Method, Render, Span, StageTimes, Structure};
    let Some(&(a, b)) = model.meta.holdout.gaps.iter().find(|&&(a, b)| b - a >= 8).or(model.meta.holdout.gaps.first()) else {
        out.say("no held-out gap: λ's travel not measured");
        return Ok(());
    };
    let key = |i: usize| chad::keys::Key::from_clip(clip, i, model.code(i).to_vec());
    let (ka, kb) = (key(a), key(b));
    let ts: Vec<f32> = (1..b - a).map(|i| i as f32 / (b - a) as f32).collect();
    let codes = chad::inbetween::warp::line_codes(&ka.code, &kb.code, &ts);
    let span = Span { a: &ka, b: &kb, codes: &codes, ts: &ts };
    let mid = ts.len() / 2;
    let mad = |x: &[Vec<f32>], y: &[Vec<f32>]| {
        let n: usize = x.iter().map(Vec::len).sum();
        x.iter().flatten().zip(y.iter().flatten()).map(|(p, q)| f64::from((p - q).abs())).sum::<f64>() / n.max(1) as f64
    };
    let res = model.meta.res();
    for structure in [Structure::Gan, Structure::Warp] {
        if structure == Structure::Gan && model.gan.is_none() {
            continue;
        }
        let mut frames = Vec::new();
        for &lambda in &LAMBDA_STOPS {
            let detail = DetailParams { lambda, structure, ..DetailParams::default() };
            let how = Render { method: Method::Detail, detail, clip: Some(clip), ..Render::default() };
            frames.push(synthesize(model, &how, &span, &mut StageTimes::default())?);
        }
        let steps: Vec<String> = frames
            .windows(2)
            .zip(LAMBDA_STOPS.windows(2))
            .map(|(f, l)| format!("{}→{}: {:.2}%", l[0], l[1], 100.0 * mad(&f[0], &f[1])))
            .collect();
        let whole = 100.0 * mad(&frames[0], &frames[frames.len() - 1]);
        let at = |l: f32| LAMBDA_STOPS.iter().position(|&s| s == l).unwrap_or(0);
        let slider = 100.0 * mad(&frames[at(SLIDER_STOPS[0])], &frames[at(SLIDER_STOPS[2])]);
        let name = if structure == Structure::Gan { "γ's frame" } else { "the warp in-between" };
        out.say(format!(
            "detail onto {name}, gap {a}:{b}: λ 0 → 1000 changes the in-betweens by {whole:.2}% (mean absolute difference; the slider's 0 → 100: {slider:.2}%); per stop {}",
            steps.join(", ")
        ));
        out.figure("lambda_travel_mad_percent", whole, "%", serde_json::json!({ "structure": name, "gap": [a, b] }));
        if let (Some(dir), Structure::Gan) = (strip, structure) {
            let pick = [0, 4, 6];
            let row: Vec<&[f32]> = pick.iter().map(|&i| &frames[i][mid][..]).collect();
            write_grid(&dir.join("gamma_lambda.png"), &[row], res)?;
            out.say(format!(
                "wrote {} (λ = {}, {}, {})",
                dir.join("gamma_lambda.png").display(),
                LAMBDA_STOPS[pick[0]],
                LAMBDA_STOPS[pick[1]],
                LAMBDA_STOPS[pick[2]]
            ));
        }
    }
    Ok(())
}

/// Planar `3 × res²` frames as a PNG grid, one inner `Vec` a row.
pub(super) fn write_grid(path: &std::path::Path, rows: &[Vec<&[f32]>], res: usize) -> anyhow::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0);
    let side = res as u32;
    let mut grid = image::RgbImage::new(cols as u32 * side, rows.len() as u32 * side);
    for (r, row) in rows.iter().enumerate() {
        for (col, img) in row.iter().enumerate() {
            image::imageops::replace(
                &mut grid,
                &chad::pixels::to_image(img, res),
                i64::from(col as u32 * side),
                i64::from(r as u32 * side),
            );
        }
    }
    let png = chad::pixels::encode_png(grid.as_raw(), grid.width(), grid.height(), image::ExtendedColorType::Rgb8)?;
    chad::fs::write_atomic(path, &png)?;
    Ok(())
}
