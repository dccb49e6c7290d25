//! Training on tiny synthetic clips: the loss falls, the learned fields recover a known
//! motion, a fixed seed reproduces the model, an interrupted run resumes exactly, and a
//! non-finite loss stops training and keeps the last good checkpoint.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use chad::model::train::{checkpoint_path, train, TrainConfig};
use chad::model::{Model, ModelError};

/// Tiny settings: 32² frames, a 8² field, |Z| = 12.
fn tiny_config(seed: u64) -> TrainConfig {
    TrainConfig {
        z_dim: 12,
        seed,
        lr: 2e-3,
        lr_floor: 1.0,
        batch: 12,
        start_frames: 8,
        grow_frames: 8,
        epochs_per_stage: 20,
        final_epochs: 120,
        checkpoint_every: 50,
        holdout: Default::default(),
        field_res: 8,
        distill: 0.0,
        z_noise: 0.0,
        edge_smooth: 0.0,
        pyramid: 0.0,
        decoder_inputs: 0,
        validate_every: 0,
        poison_step: None,
    }
}

fn weights(model: &Model) -> Vec<f32> {
    chad::model::init::sorted_vars(&model.vars)
        .iter()
        .flat_map(|(_, v)| v.as_tensor().flatten_all().and_then(|t| t.to_vec1::<f32>()).expect("weights"))
        .collect()
}

#[test]
fn loss_falls_and_fields_recover_the_known_displacement() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (res, n) = (32, 16);
    // The blob moves +0.75 px right and +0.5 px down per frame, so the sampling offset that
    // explains frame i+1 from frame i is (−0.75, −0.5) on the blob.
    let step = (0.75, 0.5);
    let clip = common::moving_blob_clip(res, n, (10.0, 11.0), step);
    let mut losses = Vec::new();
    let model = train(&clip, "synthetic", &tiny_config(3), &dir.path().join("m.chad"), false, &mut |p| {
        losses.push(p.loss);
        true
    })?;
    let first: f32 = losses[..10].iter().sum::<f32>() / 10.0;
    let last: f32 = losses[losses.len() - 10..].iter().sum::<f32>() / 10.0;
    assert!(last < 0.6 * first, "loss did not fall enough: {first} -> {last}");

    let mean_epe = blob_epe(&model, res, n, step)?;
    // Stated tolerance: mean end-point error under 0.3 px for a 0.9 px motion.
    assert!(mean_epe < 0.3, "mean end-point error {mean_epe:.3} px");
    Ok(())
}

/// Mean end-point error of the learned steps on the blob (pixels where the envelope is strong)
/// against the known motion, over every pair.
fn blob_epe(model: &Model, res: usize, n: usize, step: (f64, f64)) -> anyhow::Result<f64> {
    let fields: Vec<f32> = model.fields(&model.codes)?.flatten_all()?.to_vec1()?;
    let hw = res * res;
    let mut err = 0.0f64;
    let mut count = 0usize;
    for i in 0..n - 1 {
        let (cx, cy) = (10.0 + step.0 * (i + 1) as f64, 11.0 + step.1 * (i + 1) as f64);
        for y in 0..res {
            for x in 0..res {
                if (x as f64 - cx).hypot(y as f64 - cy) > 4.0 {
                    continue;
                }
                let p = y * res + x;
                let ux = fields[(i + 1) * 2 * hw + p] - fields[i * 2 * hw + p];
                let uy = fields[(i + 1) * 2 * hw + hw + p] - fields[i * 2 * hw + hw + p];
                err += f64::from(ux + step.0 as f32).hypot(f64::from(uy + step.1 as f32));
                count += 1;
            }
        }
    }
    Ok(err / count as f64)
}

#[test]
fn flow_distillation_teaches_the_motion_sooner_and_its_cache_is_reused_then_removed() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (res, n) = (32, 16);
    let step = (0.75, 0.5);
    let clip = common::moving_blob_clip(res, n, (10.0, 11.0), step);
    // A short run: the warp loss alone has not found the motion yet.
    let short = TrainConfig { final_epochs: 15, epochs_per_stage: 5, ..tiny_config(3) };
    let plain = train(&clip, "synthetic", &short, &dir.path().join("p.chad"), false, &mut |_| true)?;
    let out = dir.path().join("d.chad");
    let cache = chad::model::train::distill::FlowTargets::cache_path(&out);
    let mut cached_during = false;
    let distilled = train(&clip, "synthetic", &TrainConfig { distill: 1.0, ..short }, &out, false, &mut |_| {
        cached_during |= cache.exists();
        true
    })?;
    let (before, after) = (blob_epe(&plain, res, n, step)?, blob_epe(&distilled, res, n, step)?);
    assert!(after < 0.7 * before, "distillation did not help: {before:.3} px -> {after:.3} px");
    assert!(cached_during, "the flow targets were not cached while training");
    assert!(!cache.exists(), "the cache outlived the finished training");
    Ok(())
}

/// The edge-aware smoothness term is wired into training: with it the learned steps of a
/// blob moving at constant speed over a flat background (no edge outside the blob) have a
/// smaller second-difference energy than without it, same seed and steps.
#[test]
fn edge_smoothness_makes_the_learned_steps_smoother() -> anyhow::Result<()> {
    use candle_core::{Device, Tensor};
    let dir = tempfile::tempdir()?;
    let (res, n) = (32, 16);
    let clip = common::moving_blob_clip(res, n, (10.0, 11.0), (0.75, 0.5));
    let short = TrainConfig { final_epochs: 15, epochs_per_stage: 5, ..tiny_config(5) };
    let roughness = |model: &Model| -> anyhow::Result<f32> {
        let k = model.k();
        let codes: Vec<f32> = (0..n).flat_map(|i| model.code(i).to_vec()).collect();
        let low = model.decoder.forward_low(&Tensor::from_vec(codes, (n, k), &Device::Cpu)?)?;
        let steps = (low.narrow(0, 1, n - 1)? - low.narrow(0, 0, n - 1)?)?;
        let r = steps.dim(3)?;
        let ones = |h: usize, w: usize| Tensor::ones((n - 1, 1, h, w), candle_core::DType::F32, &Device::Cpu);
        Ok(chad::model::train::smooth::loss(&steps, &ones(r, r - 2)?, &ones(r - 2, r)?)?.to_scalar::<f32>()?)
    };
    let plain = train(&clip, "synthetic", &short, &dir.path().join("p.chad"), false, &mut |_| true)?;
    let smooth = train(&clip, "synthetic", &TrainConfig { edge_smooth: 5.0, ..short }, &dir.path().join("s.chad"), false, &mut |_| true)?;
    let (before, after) = (roughness(&plain)?, roughness(&smooth)?);
    assert!(after < 0.7 * before, "edge smoothness did not smooth the steps: {before:.5} -> {after:.5}");
    Ok(())
}

#[test]
fn same_seed_same_model_and_resume_is_exact() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let clip = common::moving_blob_clip(32, 12, (9.0, 12.0), (1.0, 0.0));
    let cfg = TrainConfig { final_epochs: 8, epochs_per_stage: 4, checkpoint_every: 7, ..tiny_config(11) };
    let a = train(&clip, "s", &cfg, &dir.path().join("a.chad"), false, &mut |_| true)?;
    let b = train(&clip, "s", &cfg, &dir.path().join("b.chad"), false, &mut |_| true)?;
    assert_eq!(weights(&a), weights(&b), "same seed gave different models");
    let c = train(&clip, "s", &TrainConfig { seed: 12, ..cfg.clone() }, &dir.path().join("c.chad"), false, &mut |_| true)?;
    assert_ne!(weights(&a), weights(&c));

    // Interrupt after 10 steps, then resume: the result equals the uninterrupted run.
    let out = dir.path().join("r.chad");
    let interrupted = train(&clip, "s", &cfg, &out, false, &mut |p| p.step < 10);
    assert!(matches!(interrupted, Err(ModelError::Cancelled)), "expected Cancelled");
    assert!(checkpoint_path(&out).exists() && !out.exists());
    let resumed = train(&clip, "s", &cfg, &out, true, &mut |_| true)?;
    assert_eq!(weights(&a), weights(&resumed), "resumed training differs from an uninterrupted run");
    assert!(!checkpoint_path(&out).exists(), "checkpoint left behind after finishing");
    let (loaded, _) = Model::load(&out)?;
    assert_eq!(weights(&loaded), weights(&a));

    // Resuming with other settings or another clip is refused.
    let _ = train(&clip, "s", &cfg, &out, false, &mut |p| p.step < 3);
    let other = TrainConfig { lr: 1e-4, ..cfg.clone() };
    let err = train(&clip, "s", &other, &out, true, &mut |_| true).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("other settings"), "{err}");
    let clip2 = common::moving_blob_clip(32, 12, (9.0, 12.0), (0.0, 1.0));
    let err = train(&clip2, "s", &cfg, &out, true, &mut |_| true).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("another clip"), "{err}");
    Ok(())
}

#[test]
fn non_finite_loss_stops_and_keeps_last_good_checkpoint() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let clip = common::moving_blob_clip(32, 12, (9.0, 12.0), (1.0, 0.0));
    let out = dir.path().join("nan.chad");
    let cfg = TrainConfig { checkpoint_every: 5, poison_step: Some(12), ..tiny_config(5) };
    let err = train(&clip, "s", &cfg, &out, false, &mut |_| true).expect_err("training must fail");
    assert!(matches!(err, ModelError::NonFinite { step: 12, .. }), "{err}");
    assert!(err.to_string().contains("last good checkpoint"), "{err}");
    assert!(!out.exists(), "a model was written from a diverged run");
    let (ckpt, extra) = Model::load(&checkpoint_path(&out))?;
    assert_eq!(ckpt.meta.training["step"], 10);
    assert!(extra.keys().any(|k| k.starts_with("adam.")));
    assert!(weights(&ckpt).iter().all(|w| w.is_finite()));
    Ok(())
}

#[test]
fn a_held_out_gap_past_the_clip_is_refused_by_name() {
    let dir = tempfile::tempdir().expect("dir");
    let clip = common::moving_blob_clip(32, 16, (10.0, 11.0), (0.75, 0.5));
    let holdout = chad::model::holdout::Holdout { every: None, gaps: vec![(4, 8), (12, 20)] };
    let err = train(&clip, "synthetic", &TrainConfig { holdout, ..tiny_config(1) }, &dir.path().join("m.chad"), false, &mut |_| true)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.contains("12:20") && err.contains("16 distinct frames"), "{err}");
}

/// The validation split: its frames are kept out of training, the finished model keeps the
/// decoder of the best-scoring step (its validation ratio, measured again here, is that best
/// score), an interrupted run resumes to the same model, and a clip too short for a split
/// trains without one and says why.
#[test]
fn the_validation_split_picks_the_best_decoder_and_survives_a_resume() -> anyhow::Result<()> {
    use chad::model::train::validate;
    let dir = tempfile::tempdir()?;
    let (res, n) = (32, 48);
    let clip = common::moving_blob_clip(res, n, (4.0, 5.0), (0.5, 0.4));
    // A step size high enough that the ratio is not monotone over the run. 48 frames: 12
    // validation frames, 24 pairs.
    let cfg = TrainConfig { validate_every: 4, lr: 2e-2, final_epochs: 60, checkpoint_every: 13, ..tiny_config(7) };
    let out = dir.path().join("v.chad");
    let mut seen = Vec::new();
    let model = train(&clip, "synthetic", &cfg, &out, false, &mut |p| {
        if let Some(r) = p.validation {
            seen.push((p.step, r));
        }
        true
    })?;
    // i % 4 == 2, with both neighbours inside the clip.
    assert_eq!(model.meta.validation, (0..12).map(|j| 4 * j + 2).collect::<Vec<_>>());
    let record: chad::model::train::TrainRecord = serde_json::from_value(model.meta.training.clone())?;
    let v = &record.validation;
    assert_eq!(v.scores, seen, "the saved scores are not the ones reported while training");
    assert!(v.scores.len() >= 10, "{} measurements", v.scores.len());
    let (best_step, best) = v.best().expect("scores");
    assert_eq!(v.picked, Some(best_step));
    let last = v.scores.last().expect("scores").1;
    assert!(best < last, "this run's last step is its best ({best} vs {last}): the test would not see a wrong pick");
    let again = validate::ratio(&model, &clip, &model.meta.validation)?;
    assert!((again - best).abs() < 1e-6, "the model's decoder scores {again}, the best step scored {best}");

    // Interrupted after a measurement and resumed: the same model, the same pick.
    let out2 = dir.path().join("r.chad");
    let stop = v.scores[v.scores.len() / 2].0 + 3;
    assert!(matches!(train(&clip, "synthetic", &cfg, &out2, false, &mut |p| p.step < stop), Err(ModelError::Cancelled)));
    let resumed = train(&clip, "synthetic", &cfg, &out2, true, &mut |_| true)?;
    assert_eq!(weights(&resumed), weights(&model), "the resumed run kept another decoder");
    assert_eq!(resumed.meta.training["validation"], model.meta.training["validation"]);

    // 8 frames: no split, and the record says why.
    let short = common::moving_blob_clip(res, 8, (10.0, 11.0), (0.75, 0.5));
    let m =
        train(&short, "synthetic", &TrainConfig { validate_every: 25, ..tiny_config(7) }, &dir.path().join("s.chad"), false, &mut |_| {
            true
        })?;
    let record: chad::model::train::TrainRecord = serde_json::from_value(m.meta.training.clone())?;
    assert!(m.meta.validation.is_empty());
    assert!(record.validation.skipped.as_deref().is_some_and(|w| w.contains("too short")), "{:?}", record.validation.skipped);
    Ok(())
}
