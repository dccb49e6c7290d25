//! Training the in-between refiner ρ ([`crate::model::refiner`]) on the clip itself.
//!
//! Samples are in-betweens the warp method makes between *training* frames: keys a < b of one
//! segment, `min_gap..=max_gap` frames apart, and a training frame m between them as the
//! truth; the warp places both keys on m's weight t = (m − a)/(b − a) along the straight line
//! in Z, exactly as it does for an artist's keys. Frames held out for evaluation are never a
//! key or a truth, and no sample spans a held-out gap. Each sample gives a few random square
//! patches; each step draws a batch of patches (the keys swapped, t → 1 − t, at random) and
//! takes an Adam step on the L1 plus Laplacian-pyramid L1 of ρ's output against the truth.

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::warp::{parts, WarpOptions};
use super::Span;
use crate::gpu::Backend;
use crate::keys::Key;
use crate::model::adam::Adam;
use crate::model::file::{RefinerMeta, RefinerPart};
use crate::model::init::sorted_vars;
use crate::model::refiner::{pyramid_l1, Refiner, RefinerConfig};
use crate::model::{Model, ModelError};
use crate::pixels::planar;
use crate::rng::SplitMix64;
use crate::synth::flow::FlowParams;
use crate::video::Clip;

/// Settings of ρ's training. Stored in the model file with ρ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RefinerTraining {
    pub seed: u64,
    pub config: RefinerConfig,
    /// In-betweens rendered by the warp method (each one warp in-between with its DIS
    /// refinement).
    pub samples: usize,
    /// Random patches kept per sample.
    pub patches_per_sample: usize,
    /// Side of a patch (a multiple of 2^`levels`).
    pub patch: usize,
    pub batch: usize,
    pub steps: usize,
    pub lr: f64,
    /// Key distances of the samples, in training frames.
    pub min_gap: usize,
    pub max_gap: usize,
    /// Laplacian-pyramid bands of the loss.
    pub levels: usize,
}

impl Default for RefinerTraining {
    fn default() -> Self {
        Self {
            seed: 0,
            config: RefinerConfig::default(),
            samples: 480,
            patches_per_sample: 12,
            patch: 32,
            batch: 40,
            steps: 1200,
            lr: 4e-4,
            min_gap: 4,
            max_gap: 40,
            levels: 3,
        }
    }
}

/// One patch: the two warped keys and the truth, planar `3 × p × p` each, and t.
struct Patch {
    a: Vec<f32>,
    b: Vec<f32>,
    truth: Vec<f32>,
    t: f32,
}

/// Training triples `(a, m, b)` as described in the module notes, drawn with `rng`.
fn triples(model: &Model, n: usize, cfg: &RefinerTraining, rng: &mut SplitMix64) -> Vec<(usize, usize, usize)> {
    let meta = &model.meta;
    let frames = meta.numbers.len();
    let (lo, hi) = (cfg.min_gap.max(2), cfg.max_gap.max(cfg.min_gap.max(2)));
    let free = |i: usize| !meta.is_held_out(i);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n * 50 {
        if out.len() == n || frames <= lo {
            break;
        }
        let g = lo + rng.below(hi - lo + 1);
        if g >= frames {
            continue;
        }
        let a = rng.below(frames - g);
        let b = a + g;
        let m = a + 1 + rng.below(g - 1);
        let crosses_gap = meta.holdout.gaps.iter().any(|&(ga, gb)| ga < b && a < gb);
        if meta.segments[a] != meta.segments[b] || !free(a) || !free(b) || !free(m) || crosses_gap {
            continue;
        }
        out.push((a, m, b));
    }
    out
}

fn crop(img: &[f32], res: usize, x0: usize, y0: usize, p: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(3 * p * p);
    for c in 0..3 {
        for y in y0..y0 + p {
            let row = c * res * res + y * res + x0;
            out.extend_from_slice(&img[row..row + p]);
        }
    }
    out
}

/// Renders the samples (in parallel) and cuts their patches.
fn patches(model: &Model, clip: &Clip, cfg: &RefinerTraining, opts: &WarpOptions, flow: &FlowParams) -> Result<Vec<Patch>, ModelError> {
    let res = model.meta.res();
    let p = cfg.patch.min(res);
    let mut rng = SplitMix64::new(cfg.seed ^ 0x5eed_0f7e_f1ee);
    let picked = triples(model, cfg.samples, cfg, &mut rng);
    let seeds: Vec<u64> = picked.iter().map(|_| rng.next_u64()).collect();
    let rendered: Vec<Result<Vec<Patch>, ModelError>> = picked
        .par_iter()
        .zip(&seeds)
        .map(|(&(a, m, b), &seed)| {
            let key = |i: usize| Key::from_clip(clip, i, model.code(i).to_vec());
            let (ka, kb) = (key(a), key(b));
            let t = (m - a) as f32 / (b - a) as f32;
            let code: Vec<f32> = ka.code.iter().zip(&kb.code).map(|(p, q)| (1.0 - t) * p + t * q).collect();
            let codes = [code];
            let part = parts(model, &Span { a: &ka, b: &kb, codes: &codes, ts: &[t] }, &Backend::Cpu, opts, flow)?
                .pop()
                .ok_or_else(|| ModelError::Data("refiner: no in-between rendered".into()))?;
            let truth = planar(clip.frame(m), res);
            let mut r = SplitMix64::new(seed);
            Ok((0..cfg.patches_per_sample)
                .map(|_| {
                    let (x0, y0) = (r.below(res - p + 1), r.below(res - p + 1));
                    let c = |img: &[f32]| crop(img, res, x0, y0, p);
                    Patch { a: c(&part.a), b: c(&part.b), truth: c(&truth), t }
                })
                .collect())
        })
        .collect();
    let mut out = Vec::new();
    for r in rendered {
        out.extend(r?);
    }
    Ok(out)
}

/// Channel-major `(3, B, p, p)` from planar patches.
fn batch_tensor(items: &[&[f32]], p: usize) -> candle_core::Result<Tensor> {
    let plane = p * p;
    let mut data = Vec::with_capacity(3 * items.len() * plane);
    for c in 0..3 {
        for it in items {
            data.extend_from_slice(&it[c * plane..(c + 1) * plane]);
        }
    }
    Tensor::from_vec(data, (3, items.len(), p, p), &Device::Cpu)
}

/// One training batch, channel-major `(3, B, p, p)` tensors and the weights.
struct Batch {
    wa: Tensor,
    wb: Tensor,
    t: Vec<f32>,
}

/// The batch of patches `picks` (index, swapped) and its truth: a swapped patch has its keys
/// exchanged and t → 1 − t (ρ must not prefer a side).
fn assemble(pool: &[Patch], picks: &[(usize, bool)], p: usize) -> candle_core::Result<(Batch, Tensor)> {
    let side = |first: bool, f: fn(&Patch) -> (&[f32], &[f32])| -> candle_core::Result<Tensor> {
        let items: Vec<&[f32]> = picks
            .iter()
            .map(|&(i, swapped)| {
                let (a, b) = f(&pool[i]);
                if first != swapped {
                    a
                } else {
                    b
                }
            })
            .collect();
        batch_tensor(&items, p)
    };
    let (wa, wb) = (side(true, |q| (&q.a, &q.b))?, side(false, |q| (&q.a, &q.b))?);
    let truth: Vec<&[f32]> = picks.iter().map(|&(i, _)| &pool[i].truth[..]).collect();
    let t = picks.iter().map(|&(i, s)| if s { 1.0 - pool[i].t } else { pool[i].t }).collect();
    Ok((Batch { wa, wb, t }, batch_tensor(&truth, p)?))
}

/// Trains ρ for `model` on `clip` (its training frames). `progress(step, steps, loss)` is
/// called every 20 steps and after the last; returning false cancels.
///
/// # Errors
/// Too few usable training frames, decoder failures, a non-finite loss, or cancellation.
pub fn train_refiner(
    model: &Model,
    clip: &Clip,
    cfg: &RefinerTraining,
    opts: &WarpOptions,
    flow: &FlowParams,
    progress: &mut dyn FnMut(usize, usize, f32) -> bool,
) -> Result<(RefinerMeta, RefinerPart), ModelError> {
    let res = model.meta.res();
    let p = cfg.patch.min(res);
    if !p.is_multiple_of(1 << cfg.levels) {
        return Err(ModelError::Data(format!("refiner: patch {p} is not a multiple of 2^{}", cfg.levels)));
    }
    let started = std::time::Instant::now();
    let pool = patches(model, clip, cfg, opts, flow)?;
    if pool.len() < cfg.batch.max(1) {
        return Err(ModelError::Data(format!(
            "refiner: only {} training patches (the clip has too few training frames {}–{} apart outside the held-out gaps)",
            pool.len(),
            cfg.min_gap,
            cfg.max_gap
        )));
    }
    let (vars, net, running) = fit(&pool, cfg, p, progress)?;
    let mut training = serde_json::to_value(cfg).unwrap_or_default();
    if let Some(map) = training.as_object_mut() {
        map.insert("wall_secs".into(), serde_json::json!(started.elapsed().as_secs_f64()));
        map.insert("patches".into(), serde_json::json!(pool.len()));
        map.insert("final_loss".into(), serde_json::json!(running));
    }
    let meta = RefinerMeta { config: cfg.config.clone(), training };
    Ok((meta, RefinerPart { vars, net }))
}

/// Adam on the pool's patches: ρ, its variables and the final running loss.
fn fit(
    pool: &[Patch],
    cfg: &RefinerTraining,
    p: usize,
    progress: &mut dyn FnMut(usize, usize, f32) -> bool,
) -> Result<(VarMap, Refiner, f32), ModelError> {
    let (vars, net) = Refiner::seeded(&cfg.config, cfg.seed)?;
    let mut adam = Adam::new(sorted_vars(&vars), cfg.lr)?;
    let mut rng = SplitMix64::new(cfg.seed.wrapping_add(1));
    let mut running = f32::NAN;
    for step in 1..=cfg.steps {
        let picks: Vec<(usize, bool)> = (0..cfg.batch).map(|_| (rng.below(pool.len()), rng.below(2) == 1)).collect();
        let (batch, want) = assemble(pool, &picks, p)?;
        let out = net.refine(&batch.wa, &batch.wb, &batch.t)?;
        let loss = pyramid_l1(&out, &want, cfg.levels)?;
        let value = loss.to_scalar::<f32>()?;
        if !value.is_finite() {
            return Err(ModelError::NonFinite { step: step as u64, value, checkpoint: "none (the refiner is trained in one go)".into() });
        }
        adam.apply(&loss.backward()?)?;
        running = if running.is_nan() { value } else { 0.95 * running + 0.05 * value };
        if (step % 20 == 0 || step == cfg.steps) && !progress(step, cfg.steps, running) {
            return Err(ModelError::Cancelled);
        }
    }
    Ok((vars, net, running))
}

/// The warp in-between of `part` refined by `model`'s ρ, or its plain blend without one.
///
/// # Errors
/// Tensor failures.
pub fn refined(model: &Model, part: &super::warp::WarpPart) -> Result<Vec<f32>, ModelError> {
    match &model.refiner {
        Some(r) if part.t > 0.0 && part.t < 1.0 => Ok(r.net.refine_frame(&part.a, &part.b, part.t, model.meta.res())?),
        _ => Ok(part.blend()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A swapped patch (keys exchanged, t → 1 − t) is the same in-between: the untrained ρ (the
    /// blend) gives the same output either way, equal to (1 − t)·a + t·b by hand.
    #[test]
    fn swapped_patches_are_the_same_in_between() -> candle_core::Result<()> {
        let p = 4;
        let n = 3 * p * p;
        let ramp = |k: f32| (0..n).map(|i| ((i as f32 * k) % 1.0).abs()).collect::<Vec<f32>>();
        let patch = Patch { a: ramp(0.37), b: ramp(0.11), truth: ramp(0.5), t: 0.25 };
        let (_, net) = Refiner::seeded(&RefinerConfig::default(), 1)?;
        let pool = [patch];
        let mut outs = Vec::new();
        for swapped in [false, true] {
            let (batch, truth) = assemble(&pool, &[(0, swapped)], p)?;
            let want: Vec<f32> = batch_tensor(&[&pool[0].truth], p)?.flatten_all()?.to_vec1()?;
            assert_eq!(truth.flatten_all()?.to_vec1::<f32>()?, want);
            outs.push(net.refine(&batch.wa, &batch.wb, &batch.t)?.flatten_all()?.to_vec1::<f32>()?);
        }
        let by_hand: Vec<f32> = batch_tensor(&[&pool[0].a], p)?
            .flatten_all()?
            .to_vec1::<f32>()?
            .iter()
            .zip(batch_tensor(&[&pool[0].b], p)?.flatten_all()?.to_vec1::<f32>()?)
            .map(|(a, b)| 0.75 * a + 0.25 * b)
            .collect();
        for ((x, y), z) in outs[0].iter().zip(&outs[1]).zip(&by_hand) {
            assert!((x - y).abs() < 1e-5 && (x - z).abs() < 1e-5, "{x} {y} {z}");
        }
        Ok(())
    }

    /// A pool whose truth is the key nearer in t (the closed-form optimum: a hard mask, no
    /// residual; the same rule after a swap): training must take the loss far below the blend's.
    #[test]
    fn fit_learns_to_pick_the_nearer_key() -> Result<(), ModelError> {
        let p = 8;
        let n = 3 * p * p;
        let pool: Vec<Patch> = (0..16)
            .map(|k| {
                let a: Vec<f32> = (0..n).map(|i| 0.5 + 0.4 * ((i * 7 + k * 13) as f32 * 0.37).sin()).collect();
                let b: Vec<f32> = (0..n).map(|i| 0.5 + 0.4 * ((i * 5 + k * 3) as f32 * 0.23).cos()).collect();
                let t = if k % 2 == 0 { 0.1 + 0.02 * k as f32 } else { 0.9 - 0.02 * k as f32 };
                Patch { truth: if t < 0.5 { a.clone() } else { b.clone() }, a, b, t }
            })
            .collect();
        let cfg = RefinerTraining { steps: 300, batch: 8, lr: 3e-3, levels: 2, ..RefinerTraining::default() };
        let loss = |net: &Refiner| -> candle_core::Result<f32> {
            let picks: Vec<(usize, bool)> = (0..pool.len()).map(|i| (i, i % 3 == 0)).collect();
            let (batch, want) = assemble(&pool, &picks, p)?;
            pyramid_l1(&net.refine(&batch.wa, &batch.wb, &batch.t)?, &want, 2)?.to_scalar::<f32>()
        };
        let (_, untrained) = Refiner::seeded(&cfg.config, cfg.seed)?;
        let before = loss(&untrained)?;
        let (_, net, _) = fit(&pool, &cfg, p, &mut |_, _, _| true)?;
        let after = loss(&net)?;
        assert!(after < 0.3 * before, "{before} -> {after}");
        Ok(())
    }
}
