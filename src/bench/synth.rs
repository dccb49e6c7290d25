//! `chad bench synth`: the synthesis figures.
//! - With `--model` (a model trained with `--holdout-gaps`): per gap size, mean PSNR, SSIM and
//!   sharpness of the in-betweens of every held-out gap against the true frames, per method
//!   (DIS flow, crossfade, warp, detail on the warp's structure and its ablations; with a
//!   generator also gan and detail on γ's frame), and each method's paired PSNR difference from
//!   the flow row.
//! - With `--timing`: time per in-between, stage by stage, at 128² and 256², on random-weight
//!   networks (timings do not depend on the weights), and one λ re-blend of a 256² frame.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use chad::inbetween::warp::{FlowMotion, KeyFlow, ManifoldMotion, Motion, MotionKind, Sampling, WarpOptions};
use chad::inbetween::{synthesize, Align, DetailParams, Method, Render, Span, StageTimes, Structure};
use chad::keys::{self, Key};
use chad::model::gan::{AnchorConfig, Anchors};
use chad::model::Model;
use chad::pixels::planar;
use chad::synth::{blend, metrics};
use chad::video::Clip;

use super::report::Report;
use super::stats::mean_se;

#[derive(Debug, Args)]
pub struct BenchSynthArgs {
    /// A model trained with --holdout-gaps (and a generator) for the quality table.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The training clip, if it is not where the model file says.
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// λ values to compare for detail transfer.
    #[arg(long, default_value = "0.01,0.05,0.2,1")]
    pub lambdas: String,
    /// Candidates per in-between.
    #[arg(long, default_value_t = 4)]
    pub k: usize,
    /// Time the stages at 128² and 256².
    #[arg(long)]
    pub timing: bool,
    /// Only the rows whose name contains one of these (comma-separated; the flow row, the
    /// reference, is always kept).
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<String>,
    /// Also print every gap's PSNR per method.
    #[arg(long)]
    pub per_gap: bool,
    /// One JSON object per figure on standard output (the prose goes to standard error).
    #[arg(long)]
    pub json: bool,
    /// Instead of the methods: the held-out gaps as numbering gaps (their inner frames taken
    /// out of the clip, as from a folder of frames), the default path (`auto`) paired against
    /// `--path linear`.
    #[arg(long, requires = "model")]
    pub numbering_gaps: bool,
}

pub fn run(args: &BenchSynthArgs) -> anyhow::Result<()> {
    let out = Report::new("bench-synth", args.json);
    match &args.model {
        Some(path) if args.numbering_gaps => super::numbering::run(args, path, out)?,
        Some(path) => quality(args, path, out)?,
        None => {}
    }
    if args.timing {
        for res in [128, 256] {
            timing(res, args.k, out)?;
        }
    }
    Ok(())
}

/// A row of the quality table.
struct Variant {
    name: String,
    method: Method,
    detail: DetailParams,
    warp: WarpOptions,
}

/// One gap's figures for one variant: mean PSNR and SSIM over its in-betweens, and the mean
/// log of the sharpness ratio (output ÷ true frame).
#[derive(Debug, Clone, Copy, Default)]
struct GapScore {
    psnr: f64,
    ssim: f64,
    log_sharp: f64,
}

fn quality(args: &BenchSynthArgs, path: &Path, out: Report) -> anyhow::Result<()> {
    let (model, _) = Model::load(path).with_context(|| format!("loading {}", path.display()))?;
    anyhow::ensure!(!model.meta.holdout.gaps.is_empty(), "{} was trained without --holdout-gaps", path.display());
    let clip = keys::training_clip(path, &model, args.video.as_deref())?;
    let gaps = &model.meta.holdout.gaps;
    anyhow::ensure!(gaps.iter().all(|&(_, b)| b < clip.len()), "{}: a held-out gap ends past the clip's last frame", path.display());
    let res = model.meta.res();
    let lambdas: Vec<f32> = args.lambdas.split(',').map(|s| s.trim().parse::<f32>()).collect::<Result<_, _>>()?;
    let mut variants = variants(&model, args, &lambdas);
    if !args.rows.is_empty() {
        variants.retain(|v| v.method == Method::Flow || args.rows.iter().any(|r| v.name.contains(r.as_str())));
    }
    // scores[variant][gap]
    let mut scores = vec![vec![GapScore::default(); gaps.len()]; variants.len()];
    let mut times = StageTimes::default();
    for (g, &(a, b)) in gaps.iter().enumerate() {
        let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
        let (ka, kb) = (key(a), key(b));
        let ts: Vec<f32> = (1..b - a).map(|i| i as f32 / (b - a) as f32).collect();
        let codes = chad::inbetween::warp::line_codes(&ka.code, &kb.code, &ts);
        let truths: Vec<Vec<f32>> = (a + 1..b).map(|i| planar(clip.frame(i), res)).collect();
        let truth_sharpness: Vec<f64> = truths.iter().map(|t| metrics::sharpness(t, 3, res, res).max(1e-12)).collect();
        for (vi, v) in variants.iter().enumerate() {
            let how = Render { method: v.method, detail: v.detail.clone(), clip: Some(&clip), backend: None, warp: v.warp };
            let frames = synthesize(&model, &how, &Span { a: &ka, b: &kb, codes: &codes, ts: &ts }, &mut times)?;
            let n = frames.len().max(1) as f64;
            let s = &mut scores[vi][g];
            for ((f, truth), sharp) in frames.iter().zip(&truths).zip(&truth_sharpness) {
                s.psnr += metrics::psnr(f, truth) / n;
                s.ssim += metrics::ssim(f, truth, 3, res, res) / n;
                s.log_sharp += (metrics::sharpness(f, 3, res, res) / sharp).ln() / n;
            }
        }
    }
    if args.per_gap {
        out.say("PSNR per gap (dB):");
        for (vi, v) in variants.iter().enumerate() {
            let row: Vec<String> = scores[vi].iter().map(|s| format!("{:6.2}", s.psnr)).collect();
            out.say(format!("  {:<34} {}", v.name, row.join(" ")));
        }
        let names: Vec<String> = gaps.iter().map(|(a, b)| format!("{a}:{b}")).collect();
        out.say(format!("  {:<34} {}", "gaps", names.join(" ")));
    }
    let mut sizes: Vec<usize> = gaps.iter().map(|&(a, b)| b - a).collect();
    sizes.sort_unstable();
    sizes.dedup();
    out.say(format!("{} held-out gaps at {res}²; per gap size: mean PSNR (dB), SSIM, sharpness (geometric mean of the", gaps.len()));
    out.say("in-betweens' Laplacian variance ÷ the true frames'), and the paired PSNR difference from the flow row");
    out.say("(mean ± standard error over the gaps, and the gaps where the method is better).");
    for size in sizes {
        let members: Vec<usize> = (0..gaps.len()).filter(|&g| gaps[g].1 - gaps[g].0 == size).collect();
        out.say("");
        out.say(format!("gap of {size} frames ({} gaps, {} in-betweens each):", members.len(), size - 1));
        out.say(format!("  {:<34} {:>7} {:>7} {:>7}   {:>16}   {:>5}", "method", "PSNR", "SSIM", "sharp", "ΔPSNR vs flow", "wins"));
        for (vi, Variant { name, .. }) in variants.iter().enumerate() {
            let m = members.len() as f64;
            let mean = |f: &dyn Fn(&GapScore) -> f64| members.iter().map(|&g| f(&scores[vi][g])).sum::<f64>() / m;
            let diffs: Vec<f64> = members.iter().map(|&g| scores[vi][g].psnr - scores[0][g].psnr).collect();
            let (d, se) = mean_se(&diffs);
            let wins = diffs.iter().filter(|&&x| x > 0.0).count();
            let (psnr, ssim, sharp) = (mean(&|s| s.psnr), mean(&|s| s.ssim), mean(&|s| s.log_sharp).exp());
            out.say(format!("  {name:<34} {psnr:>7.2} {ssim:>7.4} {sharp:>7.3}   {d:>+7.2} ± {se:<6.2}   {wins:>2}/{}", members.len()));
            let at = serde_json::json!({ "res": res, "gap": size, "gaps": members.len(), "method": name.trim() });
            out.figure("psnr", psnr, "dB", at.clone());
            out.figure("ssim", ssim, "", at.clone());
            out.figure("sharpness", sharp, "ratio", at.clone());
            let vs = serde_json::json!({ "se": se, "wins": wins });
            let mut paired = at;
            if let (Some(p), serde_json::Value::Object(v)) = (paired.as_object_mut(), vs) {
                p.extend(v);
            }
            out.figure("psnr_vs_flow", d, "dB", paired);
        }
    }
    Ok(())
}

/// A row of `method` with the default detail settings and the paper's warp.
fn plain(name: &str, method: Method) -> Variant {
    Variant { name: name.into(), method, detail: DetailParams::default(), warp: WarpOptions::PLAIN }
}

/// The rows of the quality table: the baselines, the warp's options one at a time, detail
/// transfer at each λ and its ablations; with ρ or γ their rows too.
fn variants(model: &Model, args: &BenchSynthArgs, lambdas: &[f32]) -> Vec<Variant> {
    let manifold_of = |refine: Option<KeyFlow>, sampling: Sampling| WarpOptions {
        motion: Motion::Manifold(ManifoldMotion { refine }),
        sampling,
        ..WarpOptions::PLAIN
    };
    let refined = ManifoldMotion::default().refine;
    // The manifold's own motion (the default before the flow base), plain blend, without ρ:
    // the rows below it add one option each.
    let manifold = WarpOptions { motion: Motion::of(MotionKind::Manifold), refiner: false, keep_texture: false, ..WarpOptions::default() };
    let with_tangents = WarpOptions { refiner: false, ..WarpOptions::default() };
    // The flow motion's rows on straight paths, one option added per row; then the footage's
    // tangents (the default).
    let flow_of = |m: FlowMotion, keep_texture: bool| WarpOptions { motion: Motion::Flow(m), keep_texture, ..with_tangents };
    let straight = FlowMotion { tangents: false, ..FlowMotion::default() };
    let bare = FlowMotion { splat: false, fallback: false, ..straight };
    let splatted = FlowMotion { fallback: false, ..straight };
    let mut variants = vec![
        plain("flow (DIS, Super SloMo)", Method::Flow),
        plain("crossfade", Method::Crossfade),
        plain("warp (paper)", Method::Warp),
        Variant { warp: manifold_of(None, Sampling::Bicubic), ..plain("warp, bicubic", Method::Warp) },
        Variant { warp: manifold_of(refined, Sampling::Bilinear), ..plain("warp + flow", Method::Warp) },
        Variant { warp: manifold_of(refined, Sampling::Bicubic), ..plain("warp + flow, bicubic", Method::Warp) },
        Variant { warp: manifold, ..plain("warp + flow, B-spline", Method::Warp) },
        Variant { warp: WarpOptions { keep_texture: true, ..manifold }, ..plain("  + keep texture", Method::Warp) },
        // On these straight-line codes the flow motion has no bend (see `Motion::Flow`).
        Variant { warp: flow_of(bare, false), ..plain("flow motion, B-spline", Method::Warp) },
        Variant { warp: flow_of(bare, true), ..plain("  + keep texture", Method::Warp) },
        Variant { warp: flow_of(splatted, false), ..plain("flow motion, splatted, B-spline", Method::Warp) },
        Variant { warp: flow_of(splatted, true), ..plain("  + keep texture", Method::Warp) },
        Variant { warp: flow_of(straight, false), ..plain("flow motion, splatted, fallback", Method::Warp) },
        Variant { warp: flow_of(straight, true), ..plain("  + keep texture", Method::Warp) },
        Variant {
            warp: flow_of(FlowMotion { key_flow: KeyFlow::Fine, ..straight }, true),
            ..plain("  + keep texture, fine key flow", Method::Warp)
        },
        Variant { warp: WarpOptions { keep_texture: false, ..with_tangents }, ..plain("flow motion, footage tangents", Method::Warp) },
        Variant { warp: with_tangents, ..plain("  + keep texture (default)", Method::Warp) },
    ];
    if model.refiner.is_some() {
        variants.push(Variant { warp: WarpOptions::default(), ..plain("  + keep texture, refiner ρ", Method::Warp) });
    }
    // Detail transfer on the warp's structure (the default warp), at each λ; then its ablations.
    let on_warp = |name: String, detail: DetailParams| Variant { detail, warp: WarpOptions::default(), ..plain(&name, Method::Detail) };
    let mid = lambdas.get(lambdas.len() / 2).copied().unwrap_or(0.05);
    for &lambda in lambdas {
        variants.push(on_warp(format!("detail on warp λ={lambda}"), DetailParams { lambda, k: args.k, ..DetailParams::default() }));
    }
    let base = DetailParams { lambda: mid, k: args.k, ..DetailParams::default() };
    let bicubic = WarpOptions { sampling: Sampling::Bicubic, ..WarpOptions::default() };
    variants.push(Variant { warp: bicubic, ..on_warp(format!("  bicubic λ={mid}"), base.clone()) });
    variants.push(on_warp(format!("  keys only (k=0) λ={mid}"), DetailParams { k: 0, ..base.clone() }));
    variants.push(on_warp(format!("  flow-aligned λ={mid}"), DetailParams { align: Align::Flow, ..base.clone() }));
    variants.push(on_warp(format!("  no trust mask λ={mid}"), DetailParams { trust: false, ..base.clone() }));
    variants.push(on_warp(format!("  no dissolve λ={mid}"), DetailParams { dissolve: 1, ..base }));
    if model.gan.is_some() {
        variants.push(plain("gan", Method::Gan));
        let on_gan = DetailParams { structure: Structure::Gan, k: args.k, ..DetailParams::default() };
        for &lambda in lambdas {
            let detail = DetailParams { lambda, align: Align::Flow, ..on_gan.clone() };
            variants.push(Variant { detail, ..plain(&format!("detail on gan, flow λ={lambda}"), Method::Detail) });
        }
        let detail = DetailParams { lambda: mid, align: Align::Manifold, ..on_gan.clone() };
        variants.push(Variant { detail, ..plain(&format!("detail on gan, manifold λ={mid}"), Method::Detail) });
        let detail = DetailParams { lambda: mid, align: Align::Manifold, trust: false, dissolve: 1, ..on_gan };
        variants.push(Variant { detail, ..plain(&format!("  paper (no trust/dissolve) λ={mid}"), Method::Detail) });
    }
    variants
}

fn timing(res: usize, k: usize, out: Report) -> anyhow::Result<()> {
    let n = 48;
    let model = random_model_with_generator(res, n)?;
    let pixels = super::step::synthetic_frames(n, res);
    let clip = Clip::in_memory(res as u32, pixels, "synthetic");
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    // Three frames in from each end, so that the footage's tangents (which need the frames
    // beyond the keys) are part of the time.
    let (ka, kb) = (key(3), key(n - 4));
    // A segment of `count` in-betweens on the straight line between the keys.
    let segment = |count: usize| -> (Vec<f32>, Vec<Vec<f32>>) {
        let ts: Vec<f32> = (1..=count).map(|i| i as f32 / (count + 1) as f32).collect();
        let codes = chad::inbetween::warp::line_codes(&ka.code, &kb.code, &ts);
        (ts, codes)
    };
    let count = 8;
    let (ts, codes) = segment(count);
    let span = Span { a: &ka, b: &kb, codes: &codes, ts: &ts };
    let warp_ms = time_warp(&model, WarpOptions::default(), &span)?;
    let manifold_ms = time_warp(&model, WarpOptions { motion: Motion::of(MotionKind::Manifold), ..WarpOptions::default() }, &span)?;
    // The editor's preview of a 24-frame segment: the pair of flows between the keys shared by
    // three times as many in-betweens.
    let (ts24, codes24) = segment(24);
    let warp24_ms = time_warp(&model, WarpOptions::default(), &Span { a: &ka, b: &kb, codes: &codes24, ts: &ts24 })?;
    let t = detail_on_gan_times(&model, &clip, &span, k)?;
    let per = |s: f64| s * 1e3 / count as f64;
    out.say(format!("{res}²: ms per in-between (detail, k = {k}): decoder {:.1}  γ {:.1}  k-NN {:.3}  flow {:.1}  warp {:.1}  path {:.2}  blend {:.1}  | warp method total {warp_ms:.1}", per(t.decoder), per(t.generator), per(t.knn), per(t.flow), per(t.warp), per(t.path), per(t.blend)));
    for (stage, secs) in [
        ("decoder", t.decoder),
        ("generator", t.generator),
        ("knn", t.knn),
        ("flow", t.flow),
        ("warp", t.warp),
        ("path", t.path),
        ("blend", t.blend),
    ] {
        out.figure("detail_on_gan_stage", per(secs), "ms per in-between", serde_json::json!({ "res": res, "stage": stage, "k": k }));
    }
    out.figure("warp_method", warp_ms, "ms per in-between", serde_json::json!({ "res": res, "segment": count }));
    out.say(format!("{res}²: warp method in a segment of 24 in-betweens (the editor's preview): {warp24_ms:.1} ms per in-between"));
    out.figure("warp_method_segment_24", warp24_ms, "ms per in-between", serde_json::json!({ "res": res, "segment": 24 }));
    out.say(format!(
        "{res}²: warp method with the manifold's own motion refined by flow (--motion manifold): {manifold_ms:.1} ms per in-between"
    ));
    out.figure("warp_method_manifold_motion", manifold_ms, "ms per in-between", serde_json::json!({ "res": res }));
    // The detail default: on the warp's structure (no γ), manifold-aligned neighbours.
    let on_warp =
        Render { method: Method::Detail, detail: DetailParams { k, ..DetailParams::default() }, clip: Some(&clip), ..Render::default() };
    let t0 = Instant::now();
    synthesize(&model, &on_warp, &span, &mut StageTimes::default())?;
    let on_warp_ms = t0.elapsed().as_secs_f64() * 1e3 / count as f64;
    out.say(format!("{res}²: ms per in-between, detail on the warp (the default, k = {k}): {on_warp_ms:.1}"));
    out.figure("detail_on_warp", on_warp_ms, "ms per in-between", serde_json::json!({ "res": res, "k": k }));
    blend_timing(&clip, res, out);
    Ok(())
}

/// A random-weight model of `n` frames at `res`² with a generator γ of the settings the
/// demo's fit chose (12 candidates weighed per pixel; timings do not depend on the weights).
fn random_model_with_generator(res: usize, n: usize) -> anyhow::Result<Model> {
    let mut model = super::step::random_model(res, n, 200)?;
    let cfg = AnchorConfig { neighbours: 12, spread: 0.8, radius: res / 16, ..AnchorConfig::for_model(&model) };
    model.gan = Some(chad::model::file::GanPart { anchors: Anchors::new(&model, cfg)? });
    Ok(model)
}

/// The warp method's time on `span`: one warm-up run, then the median of five (this machine
/// is noisy); ms per in-between.
fn time_warp(model: &Model, warp: WarpOptions, span: &Span) -> anyhow::Result<f64> {
    let how = Render { warp, ..Render::new(Method::Warp) };
    synthesize(model, &how, span, &mut StageTimes::default())?;
    let mut runs = Vec::new();
    for _ in 0..5 {
        let mut t = StageTimes::default();
        synthesize(model, &how, span, &mut t)?;
        runs.push(t.decoder + t.warp);
    }
    runs.sort_by(f64::total_cmp);
    Ok(runs[2] * 1e3 / span.ts.len() as f64)
}

/// Detail transfer on γ's frame, flow-aligned, stage by stage (seconds for the whole span).
fn detail_on_gan_times(model: &Model, clip: &Clip, span: &Span, k: usize) -> anyhow::Result<StageTimes> {
    // One untimed run first: the first pass pays for allocator and thread-pool warm-up.
    let detail = DetailParams { k, align: Align::Flow, structure: Structure::Gan, ..DetailParams::default() };
    let how = Render { method: Method::Detail, detail, clip: Some(clip), ..Render::default() };
    synthesize(model, &how, span, &mut StageTimes::default())?;
    let mut t = StageTimes::default();
    synthesize(model, &how, span, &mut t)?;
    Ok(t)
}

/// One λ re-blend from kept spectra against the one-shot screened-Poisson solve, on two
/// frames of `clip`.
fn blend_timing(clip: &Clip, res: usize, out: Report) {
    let plan = blend::BlendPlan::new(res, res);
    let a = planar(clip.frame(1), res);
    let b = planar(clip.frame(2), res);
    let spectra = blend::BlendSpectra::new(&plan, &a, &b, 3);
    // The median of 20 after one warm-up (the first wakes the thread pool).
    let mut ms: Vec<f64> = (0..=20)
        .map(|i| {
            let t0 = Instant::now();
            std::hint::black_box(spectra.blend(&plan, 0.01 * (i + 1) as f32));
            t0.elapsed().as_secs_f64() * 1e3
        })
        .skip(1)
        .collect();
    ms.sort_by(f64::total_cmp);
    let reblend_ms = ms[ms.len() / 2];
    // The one-shot solve, planning included each time: the median of 10.
    let mut ms: Vec<f64> = (0..10)
        .map(|i| {
            let t0 = Instant::now();
            std::hint::black_box(blend::screened_poisson(&a, &b, 3, res, res, 0.05 * (i + 1) as f32));
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    let one_shot_ms = ms[ms.len() / 2];
    out.say(format!(
        "{res}²: one λ re-blend from kept spectra: {reblend_ms:.2} ms (median of 20); one-shot solve, planning included: {one_shot_ms:.2} ms (median of 10)"
    ));
    out.figure("one_shot_blend", one_shot_ms, "ms", serde_json::json!({ "res": res }));
    out.figure("reblend", reblend_ms, "ms", serde_json::json!({ "res": res }));
}
