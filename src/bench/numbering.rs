//! `chad bench synth --numbering-gaps`: the held-out gaps as numbering gaps. The model's clip
//! is given without the inner frames of every held-out gap, as a folder of frames with those
//! numbers missing would be: each gap's keys then lie in different stretches, with no footage
//! between them, and no training frame of the gap is a node of the graph. The default path
//! (`auto`, which routes keys in different stretches by pose) is paired against the straight
//! line (`--path linear`) on the same gaps, both drawn by the default warp.

use std::path::Path;

use anyhow::Context;

use chad::inbetween::warp::WarpOptions;
use chad::inbetween::{Method, Render};
use chad::keys::{self, Key};
use chad::model::Model;
use chad::path::{self, Ease, KnnGraph, ManifoldOptions, PathKind, Reason, Segment, TimedKey};
use chad::pixels::planar;
use chad::synth::metrics;
use chad::video::Clip;

use super::report::Report;
use super::stats::mean_se;
use super::synth::BenchSynthArgs;

/// `clip` without the inner frames of `gaps` (kept indices `(a, b)`, a < b): the frames after
/// each removed run start a new stretch. Returns the new clip and each kept frame's index in
/// the old one.
pub fn without_gaps(clip: &Clip, gaps: &[(usize, usize)]) -> (Clip, Vec<usize>) {
    let removed = |i: usize| gaps.iter().any(|&(a, b)| a < i && i < b);
    let old: Vec<usize> = (0..clip.len()).filter(|&i| !removed(i)).collect();
    let mut new_index = vec![None; clip.len()];
    for (j, &i) in old.iter().enumerate() {
        new_index[i] = Some(j);
    }
    let mut segments = Vec::with_capacity(old.len());
    let mut id = 0u32;
    for (j, &i) in old.iter().enumerate() {
        if j > 0 && (clip.segments[i] != clip.segments[old[j - 1]] || i != old[j - 1] + 1) {
            id += 1;
        }
        segments.push(id);
    }
    let mut pixels = Vec::with_capacity(old.len() * clip.frame_len());
    for &i in &old {
        pixels.extend_from_slice(clip.frame(i));
    }
    let held_to_kept = clip.held_to_kept.iter().filter_map(|&(n, i)| new_index[i].map(|j| (n, j))).collect();
    let sub = Clip {
        res: clip.res,
        pixels,
        numbers: old.iter().map(|&i| clip.numbers[i]).collect(),
        segments,
        held_to_kept,
        source: clip.source.clone(),
        preprocess: clip.preprocess.clone(),
    };
    (sub, old)
}

/// Euclidean distance of two codes.
fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(p, q)| f64::from(p - q).powi(2)).sum::<f64>().sqrt()
}

/// One gap's figures for one path: mean PSNR and log sharpness ratio over its in-betweens,
/// and the route `auto` chose.
#[derive(Debug, Clone, Copy)]
struct Scored {
    psnr: f64,
    log_sharp: f64,
    route: (PathKind, Reason),
}

pub fn run(args: &BenchSynthArgs, path: &Path, out: Report) -> anyhow::Result<()> {
    let (mut model, _) = Model::load(path).with_context(|| format!("loading {}", path.display()))?;
    anyhow::ensure!(!model.meta.holdout.gaps.is_empty(), "{} was trained without --holdout-gaps", path.display());
    let clip = keys::training_clip(path, &model, args.video.as_deref())?;
    let gaps = model.meta.holdout.gaps.clone();
    anyhow::ensure!(gaps.iter().all(|&(_, b)| b < clip.len()), "{}: a held-out gap ends past the clip's last frame", path.display());
    let res = model.meta.res();
    let k = model.k();
    let (sub, old) = without_gaps(&clip, &gaps);
    // The model's codes of the frames that remain, in the new clip's order (the decoder does
    // not depend on them).
    model.codes = old.iter().flat_map(|&i| model.code(i).to_vec()).collect();
    let model = model;
    let graph = KnnGraph::build(&model.codes, k, &sub.segments, path::DEFAULT_NEIGHBOURS);
    let new_of = |i: usize| old.binary_search(&i).ok();
    // What `auto` compares a pair of keys in different stretches with: the distances in Z of
    // frames `ACROSS` apart in one stretch.
    let across = path::footage::ACROSS;
    let mut apart: Vec<f64> = (0..sub.len().saturating_sub(across))
        .filter(|&i| sub.segments[i] == sub.segments[i + across])
        .map(|i| distance(model.code(i), model.code(i + across)))
        .collect();
    apart.sort_by(f64::total_cmp);
    let quantile = |q: f64| apart.get(((apart.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN);
    if args.per_gap && apart.is_empty() {
        out.say(format!("no stretch holds frames {across} apart: `auto` measures by the longest stretch there is"));
    } else if args.per_gap {
        out.say(format!(
            "distance in Z of frames {across} apart in one stretch: median {:.3}, 75th percentile {:.3}, 90th {:.3}, 95th {:.3}, largest {:.3}",
            quantile(0.5),
            quantile(0.75),
            quantile(0.9),
            quantile(0.95),
            quantile(1.0)
        ));
    }
    let how = Render { method: Method::Warp, clip: Some(&sub), backend: None, warp: WarpOptions::default(), ..Render::new(Method::Warp) };
    let rows = [("warp, --path linear", PathKind::Linear), ("warp, auto (default)", PathKind::Auto)];
    // scores[row][gap]: None where the path could not be drawn.
    let mut scores: Vec<Vec<Option<Scored>>> = vec![Vec::new(); rows.len()];
    for &(a, b) in &gaps {
        let (ia, ib) = (new_of(a).context("a gap's first key was removed")?, new_of(b).context("a gap's last key was removed")?);
        let key = |j: usize, time: u32| TimedKey { key: Key::from_clip(&sub, j, model.code(j).to_vec()), time, training_index: Some(j) };
        let keys = [key(ia, 0), key(ib, (b - a) as u32)];
        let truths: Vec<Vec<f32>> = (a + 1..b).map(|i| planar(clip.frame(i), res)).collect();
        let d = distance(model.code(ia), model.code(ib));
        for (r, &(_, kind)) in rows.iter().enumerate() {
            let scored = score(&model, &keys, kind, &graph, &how, &truths).map_err(|e| out.say(format!("gap {a}:{b}, {}: {e}", rows[r].0)));
            scores[r].push(scored.ok());
        }
        if args.per_gap {
            let psnr: Vec<String> =
                scores.iter().map(|s| s.last().copied().flatten().map_or("failed".into(), |s| format!("{:.2}", s.psnr))).collect();
            let route = scores[1].last().copied().flatten().map_or(String::new(), |s| format!("{} ({:?})", s.route.0, s.route.1));
            out.say(format!(
                "gap {a}:{b}: keys {d:.3} apart in Z{}; PSNR linear {}, auto {} by {route}",
                if apart.is_empty() { String::new() } else { format!(" ({:.2} × the median at {across})", d / quantile(0.5)) },
                psnr[0],
                psnr[1]
            ));
        }
    }
    report(&out, res, &gaps, &rows.map(|r| r.0), &scores);
    Ok(())
}

/// One gap drawn by the path `kind` between its `keys`, scored against the true frames.
fn score(
    model: &Model,
    keys: &[TimedKey],
    kind: PathKind,
    graph: &KnnGraph,
    how: &Render,
    truths: &[Vec<f32>],
) -> Result<Scored, path::PathError> {
    let res = model.meta.res();
    let plans = path::plan(keys, &[Segment::new(kind, Ease::Linear)], Some(graph), &ManifoldOptions::default())?;
    let frames = path::render(Some(model), res, keys, &plans, how)?;
    let inner = &frames[1..frames.len() - 1];
    let n = inner.len().max(1) as f64;
    let (mut psnr, mut log_sharp) = (0.0, 0.0);
    for (f, t) in inner.iter().zip(truths) {
        psnr += metrics::psnr(f, t) / n;
        log_sharp += (metrics::sharpness(f, 3, res, res) / metrics::sharpness(t, 3, res, res).max(1e-12)).ln() / n;
    }
    Ok(Scored { psnr, log_sharp, route: (plans[0].kind, plans[0].reason) })
}

/// The figures per gap size: each row's mean PSNR, sharpness, failures and routes, and its
/// paired difference from the first row (`scores[row][gap]`, `None` where it failed).
fn report(out: &Report, res: usize, gaps: &[(usize, usize)], rows: &[&str], scores: &[Vec<Option<Scored>>]) {
    let mut sizes: Vec<usize> = gaps.iter().map(|&(a, b)| b - a).collect();
    sizes.sort_unstable();
    sizes.dedup();
    out.say(format!(
        "{} held-out gaps at {res}² as numbering gaps (their inner frames removed from the clip); per gap size: mean PSNR (dB),",
        gaps.len()
    ));
    out.say("sharpness (in-betweens' Laplacian variance ÷ the true frames', geometric mean), gaps that failed, the routes taken,");
    out.say(
        "and the paired PSNR difference from --path linear (mean ± standard error over the gaps, and the gaps where the row is better).",
    );
    for size in sizes {
        let members: Vec<usize> = (0..gaps.len()).filter(|&g| gaps[g].1 - gaps[g].0 == size).collect();
        out.say("");
        out.say(format!("gap of {size} frames ({} gaps, {} in-betweens each):", members.len(), size - 1));
        out.say(format!(
            "  {:<24} {:>7} {:>7} {:>6}   {:>16}   {:>5}   routes",
            "path", "PSNR", "sharp", "failed", "ΔPSNR vs linear", "wins"
        ));
        for (r, &name) in rows.iter().enumerate() {
            let drawn: Vec<&Scored> = members.iter().filter_map(|&g| scores[r][g].as_ref()).collect();
            let failed = members.len() - drawn.len();
            let m = drawn.len().max(1) as f64;
            let psnr = drawn.iter().map(|s| s.psnr).sum::<f64>() / m;
            let sharp = (drawn.iter().map(|s| s.log_sharp).sum::<f64>() / m).exp();
            let diffs: Vec<f64> = members.iter().filter_map(|&g| Some(scores[r][g].as_ref()?.psnr - scores[0][g].as_ref()?.psnr)).collect();
            let (d, se) = mean_se(&diffs);
            let wins = diffs.iter().filter(|&&x| x > 1e-9).count();
            let mut routes: Vec<String> = Vec::new();
            for s in &drawn {
                let label = format!("{} ({:?})", s.route.0, s.route.1);
                if !routes.contains(&label) {
                    routes.push(label);
                }
            }
            let counted: Vec<String> = routes
                .iter()
                .map(|l| format!("{}× {l}", drawn.iter().filter(|s| &format!("{} ({:?})", s.route.0, s.route.1) == l).count()))
                .collect();
            out.say(format!(
                "  {name:<24} {psnr:>7.2} {sharp:>7.3} {failed:>6}   {d:>+7.2} ± {se:<6.2}   {wins:>2}/{}   {}",
                diffs.len(),
                counted.join(", ")
            ));
            let at = serde_json::json!({ "res": res, "gap": size, "gaps": members.len(), "path": name, "numbering_gaps": true });
            out.figure("psnr", psnr, "dB", at.clone());
            out.figure("sharpness", sharp, "ratio", at.clone());
            out.figure("failed", failed as f64, "gaps", at.clone());
            let mut paired = at;
            if let Some(p) = paired.as_object_mut() {
                p.insert("se".into(), se.into());
                p.insert("wins".into(), wins.into());
            }
            out.figure("psnr_vs_linear", d, "dB", paired);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_removed_gap_splits_the_stretch_and_keeps_the_numbers() {
        let res = 2u32;
        let n = 8;
        let pixels: Vec<u8> = (0..n).flat_map(|i| vec![i as u8; 12]).collect();
        let clip = Clip::in_memory(res, pixels, "t");
        let (sub, old) = without_gaps(&clip, &[(1, 4)]);
        assert_eq!(old, vec![0, 1, 4, 5, 6, 7]);
        assert_eq!(sub.numbers, vec![0, 1, 4, 5, 6, 7]);
        assert_eq!(sub.segments, vec![0, 0, 1, 1, 1, 1]);
        assert_eq!(sub.frame(2), clip.frame(4));
        assert_eq!(sub.kept_for_number(5), Some(3));
        assert_eq!(sub.kept_for_number(2), None, "a removed frame is no frame of the clip");
    }
}
