//! Training the configuration manifold (paper §3.2, §4.1): fit the PCA, then train χ with
//! Adam on the warp loss over sequential batches, following the progressive curriculum.
//!
//! Checkpoints (the model file plus Adam's moments and the sampler state) are written
//! atomically every `checkpoint_every` steps, on cancel and at the end, so `resume` continues
//! bit for bit where training stopped. A non-finite loss stops training before the bad update
//! is applied and leaves the last good checkpoint in place.

mod batches;
pub mod distill;
mod eval;
pub mod loss;
mod loss_op;
pub mod pyramid;
pub mod schedule;
pub mod smooth;
pub mod validate;
mod warp_rows;

use batches::Batches;
pub use eval::evaluate_pairs;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

use super::adam::Adam;
use super::file::{ModelMeta, SourceSummary, FORMAT_VERSION};
use super::holdout::Holdout;
use super::init::{seed_vars, sorted_vars};
use super::{DecoderConfig, Model, ModelError, Pca};
use crate::hash::fingerprint;
use crate::rng::SplitMix64;
use crate::video::Clip;

/// Training settings. Defaults are sized for a 2-core CPU (`docs/results.md`, Training).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// |Z|, clamped to the number of training frames − 1.
    pub z_dim: usize,
    pub seed: u64,
    /// Adam's step size. The paper's 1e-5 suits long GPU runs; 1e-3 converges on a CPU in
    /// minutes here, and the warp loss is bounded (clamped sampling), so it stays stable.
    pub lr: f64,
    /// The step size falls along a cosine to `lr · lr_floor` over the last stage of the
    /// curriculum ([`schedule::lr_factor`]); 1 (and files without the setting): constant.
    /// The default, 0.1 with [`TrainConfig::final_epochs`] 60: against a constant step over
    /// fewer final epochs it explains the held-out pairs' motion better on both talking clips
    /// and both seeds; the short lunge, whose held-out poses no training explains, loses a
    /// little (`docs/results.md`, held-out one-step ratio).
    #[serde(default = "constant_lr")]
    pub lr_floor: f64,
    pub batch: usize,
    pub start_frames: usize,
    pub grow_frames: usize,
    pub epochs_per_stage: usize,
    /// Epochs once every frame is in, the step size falling over them as [`TrainConfig::lr_floor`]
    /// says.
    pub final_epochs: usize,
    pub checkpoint_every: u64,
    /// Frames left out of training (for evaluation on unseen pairs and in-betweens).
    #[serde(default)]
    pub holdout: Holdout,
    /// Field resolution of the decoder (before upsampling).
    pub field_res: usize,
    /// Weight of the flow-distillation term ([`distill`]); 0 trains on the paper's warp loss
    /// alone.
    #[serde(default)]
    pub distill: f32,
    /// Gaussian noise added to the codes of each batch, as a fraction of each component's
    /// standard deviation over the training frames (0: none): the decoder sees the
    /// neighbourhood of each code, not only the code, so unseen codes in between decode well.
    #[serde(default)]
    pub z_noise: f32,
    /// Weight of the edge-aware second-order smoothness of the learned steps ([`smooth`]);
    /// 0: off.
    #[serde(default)]
    pub edge_smooth: f32,
    /// Weight of the warp loss on the coarser levels of an area pyramid ([`pyramid`]); 0: off.
    #[serde(default)]
    pub pyramid: f32,
    /// How many leading code components (by variance) the decoder reads; 0: all |Z|. The
    /// codes keep all |Z| components for paths, neighbours and poses; a field decoded from the
    /// few largest ones generalises to frames it never saw (held-out one-step L1 ratio,
    /// `docs/results.md`), where one decoded from all of them fits the training frames' small
    /// components too.
    #[serde(default)]
    pub decoder_inputs: usize,
    /// Keep every N-th training frame out for the validation split that picks the decoder
    /// ([`validate`]); 0: no split, the model is the last step's.
    #[serde(default)]
    pub validate_every: usize,
    /// Test hook: make the loss non-finite at this step.
    #[serde(skip)]
    #[doc(hidden)]
    pub poison_step: Option<u64>,
}

fn constant_lr() -> f64 {
    1.0
}

/// [`TrainConfig::decoder_inputs`] by default.
pub const DEFAULT_DECODER_INPUTS: usize = 16;

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            z_dim: 200,
            seed: 0,
            lr: 1e-3,
            lr_floor: 0.1,
            batch: 32,
            start_frames: 100,
            grow_frames: 100,
            epochs_per_stage: 10,
            final_epochs: 60,
            checkpoint_every: 100,
            holdout: Holdout::default(),
            field_res: 32,
            distill: 0.5,
            z_noise: 0.0,
            edge_smooth: 0.0,
            pyramid: 0.0,
            decoder_inputs: DEFAULT_DECODER_INPUTS,
            validate_every: 0,
            poison_step: None,
        }
    }
}

/// What the progress callback sees after each step.
#[derive(Debug, Clone)]
pub struct TrainProgress {
    pub step: u64,
    pub total_steps: u64,
    pub loss: f32,
    pub active_frames: usize,
    pub elapsed_secs: f64,
    /// The latest validation measurement (one-step L1 ratio on the validation pairs), if any.
    pub validation: Option<f32>,
}

/// The training state saved in checkpoints (in the metadata's `training` value).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainRecord {
    pub config: TrainConfig,
    pub step: u64,
    pub total_steps: u64,
    pub rng: SplitMix64,
    pub losses: Vec<f32>,
    pub wall_secs: f64,
    pub finished: bool,
    #[serde(default)]
    pub validation: validate::Validation,
}

/// The checkpoint path that goes with a model path.
pub fn checkpoint_path(model_path: &Path) -> PathBuf {
    let mut s = model_path.as_os_str().to_owned();
    s.push(".ckpt");
    PathBuf::from(s)
}

/// Trains a model on `clip` and writes it to `out`. With `resume`, continues from
/// `out`'s checkpoint, which must come from the same clip and settings. `progress` is called
/// after every step; returning `false` saves a checkpoint and returns [`ModelError::Cancelled`].
pub fn train(
    clip: &Clip,
    source_path: &str,
    cfg: &TrainConfig,
    out: &Path,
    resume: bool,
    progress: &mut dyn FnMut(&TrainProgress) -> bool,
) -> Result<Model, ModelError> {
    train_seen(clip, source_path, cfg, out, resume, &mut |_| {}, progress)
}

/// [`train`], showing `fitted` the model once before the first step: its PCA and codes in
/// place (fitted in seconds), its decoder not trained yet. What needs only the codes (the
/// training frames' graph, footage paths) can start from it while the decoder trains.
pub fn train_seen(
    clip: &Clip,
    source_path: &str,
    cfg: &TrainConfig,
    out: &Path,
    resume: bool,
    fitted: &mut dyn FnMut(&Model),
    progress: &mut dyn FnMut(&TrainProgress) -> bool,
) -> Result<Model, ModelError> {
    let ckpt = checkpoint_path(out);
    let (mut model, mut adam, mut record, mut best) = if resume { resume_from(&ckpt, clip, cfg)? } else { start(clip, source_path, cfg)? };
    fitted(&model);
    let n = clip.len();
    let stages = schedule::plan(n, cfg.batch, cfg.start_frames, cfg.grow_frames, cfg.epochs_per_stage, cfg.final_epochs);
    record.total_steps = schedule::total_steps(&stages);
    let batches = Batches::new(clip, cfg, &model, out)?;
    let started = Instant::now();
    let wall_before = record.wall_secs;
    let interval = validate::interval(record.total_steps);
    while record.step < record.total_steps {
        let Some(stage) = schedule::stage_at(&stages, record.step) else { break };
        adam.lr = cfg.lr * schedule::lr_factor(&stages, record.step, cfg.lr_floor);
        // A stage whose active prefix holds no run of 2 frames takes the next valid window.
        let window = schedule::sample_window(&batches.runs, stage.active, cfg.batch, &mut record.rng)
            .or_else(|| schedule::sample_window(&batches.runs, n, cfg.batch, &mut record.rng));
        let Some(window) = window else { break };
        let total = batches.loss(&model, &window, &mut record.rng)?;
        let mut value = total.to_scalar::<f32>()?;
        if cfg.poison_step == Some(record.step) {
            value = f32::NAN;
        }
        if !value.is_finite() {
            return Err(ModelError::NonFinite { step: record.step, value, checkpoint: ckpt.display().to_string() });
        }
        adam.apply(&total.backward()?)?;
        record.step += 1;
        record.losses.push(value);
        let measured = measure(&model, clip, &mut record, &mut best, interval)?;
        record.wall_secs = wall_before + started.elapsed().as_secs_f64();
        let keep_going = progress(&TrainProgress {
            step: record.step,
            total_steps: record.total_steps,
            loss: value,
            active_frames: stage.active,
            elapsed_secs: record.wall_secs,
            validation: measured,
        });
        if !keep_going {
            save(&mut model, &adam, &record, &best, &ckpt)?;
            return Err(ModelError::Cancelled);
        }
        if cfg.checkpoint_every > 0 && record.step % cfg.checkpoint_every == 0 && record.step < record.total_steps {
            save(&mut model, &adam, &record, &best, &ckpt)?;
        }
    }
    record.finished = true;
    if let (Some((step, _)), Some(b)) = (record.validation.best(), &best) {
        validate::restore(&model, b)?;
        record.validation.picked = Some(step);
    }
    save(&mut model, &adam, &record, &None, out)?;
    let _ = std::fs::remove_file(&ckpt);
    let _ = std::fs::remove_file(distill::FlowTargets::cache_path(out));
    Ok(model)
}

/// A new training run: the validation split, a fresh model, Adam and an empty record.
fn start(clip: &Clip, source_path: &str, cfg: &TrainConfig) -> Result<(Model, Adam, TrainRecord, Option<validate::Snapshot>), ModelError> {
    let validation = validate::split(clip, cfg);
    let model = fresh_model(clip, source_path, cfg, &validation.frames)?;
    let adam = Adam::new(sorted_vars(&model.vars), cfg.lr)?;
    let record = TrainRecord {
        config: cfg.clone(),
        step: 0,
        total_steps: 0,
        rng: SplitMix64::new(cfg.seed ^ 0xba7c4),
        losses: Vec::new(),
        wall_secs: 0.0,
        finished: false,
        validation,
    };
    Ok((model, adam, record, None))
}

/// After a step, on the validation interval and at the last step: measures the model on the
/// validation frames, keeps the decoder as the best when it beats the best so far, and
/// returns the measurement.
fn measure(
    model: &Model,
    clip: &Clip,
    record: &mut TrainRecord,
    best: &mut Option<validate::Snapshot>,
    interval: u64,
) -> Result<Option<f32>, ModelError> {
    if record.validation.frames.is_empty() || !(record.step.is_multiple_of(interval) || record.step == record.total_steps) {
        return Ok(None);
    }
    let r = validate::ratio(model, clip, &record.validation.frames)?;
    if record.validation.best().is_none_or(|(_, b)| r < b) {
        *best = Some(validate::snapshot(model)?);
    }
    record.validation.scores.push((record.step, r));
    Ok(Some(r))
}

/// Writes `model` with `record` to `path`; until training has finished, with Adam's moments
/// and the best decoder so far, so that resuming continues bit for bit.
fn save(model: &mut Model, adam: &Adam, record: &TrainRecord, best: &Option<validate::Snapshot>, path: &Path) -> Result<(), ModelError> {
    model.meta.training = serde_json::to_value(record).map_err(|e| ModelError::Data(e.to_string()))?;
    let mut extra: BTreeMap<String, Tensor> = if record.finished { BTreeMap::new() } else { adam.state() };
    if let (false, Some(b)) = (record.finished, best) {
        extra.extend(b.iter().map(|(name, t)| (format!("{}{name}", validate::BEST), t.clone())));
    }
    model.save(path, &extra)
}

/// PCA + metadata + seeded decoder for a new training run.
fn fresh_model(clip: &Clip, source_path: &str, cfg: &TrainConfig, validation: &[usize]) -> Result<Model, ModelError> {
    let n = clip.len();
    if n < 2 {
        return Err(ModelError::Data(format!("{source_path}: training needs at least 2 distinct frames, found {n}")));
    }
    if let Some(&(a, b)) = cfg.holdout.gaps.iter().find(|&&(_, b)| b >= n) {
        return Err(ModelError::Data(format!(
            "held-out gap {a}:{b} ends past the last training frame ({}): the clip has {n} distinct frames after held frames are dropped",
            n - 1
        )));
    }
    let held_out = |i: usize| cfg.holdout.contains(i) || validation.binary_search(&i).is_ok();
    let kept: Vec<usize> = (0..n).filter(|&i| !held_out(i)).collect();
    let dim = clip.frame_len();
    let pca = Pca::fit_rows(kept.len(), dim, &|i| clip.frame(kept[i]), cfg.z_dim, cfg.seed)?;
    let codes = pca.encode_rows(n, &|i| clip.frame(i))?;
    let res = clip.res as usize;
    let mut decoder = DecoderConfig::for_res(res, pca.k());
    if cfg.decoder_inputs > 0 && cfg.decoder_inputs < pca.k() {
        decoder.inputs = Some(cfg.decoder_inputs);
    }
    if cfg.field_res != decoder.field_res {
        let blocks = (cfg.field_res / decoder.base_res).max(1).ilog2() as usize;
        decoder.field_res = cfg.field_res;
        decoder.channels = decoder.channels.iter().copied().take(blocks + 1).collect();
        while decoder.channels.len() < blocks + 1 {
            let last = decoder.channels.last().copied().unwrap_or(32);
            decoder.channels.push((last * 3 / 4).max(16));
        }
        decoder.validate().map_err(|e| ModelError::Data(e.to_string()))?;
    }
    let meta = ModelMeta {
        format: "chad-model".into(),
        version: FORMAT_VERSION,
        preprocess: clip.preprocess.clone(),
        source: SourceSummary {
            path: source_path.to_string(),
            kind: clip.source.kind,
            width: clip.source.width,
            height: clip.source.height,
            frames_read: clip.held_to_kept.len(),
            fps: clip.source.fps,
        },
        numbers: clip.numbers.clone(),
        segments: clip.segments.clone(),
        hashes: (0..n).map(|i| fingerprint(clip.frame(i))).collect(),
        held_to_kept: clip.held_to_kept.clone(),
        holdout: cfg.holdout.clone(),
        validation: validation.to_vec(),
        z_scale: pca.variances[0].sqrt().max(1e-6),
        decoder,
        training: serde_json::Value::Null,
        gan: None,
        refiner: None,
    };
    let model = Model::new(meta, pca, codes)?;
    seed_vars(&model.vars, cfg.seed, &["out."], 0.1)?;
    Ok(model)
}

/// The settings a checkpoint was made with (what resuming it has to train with).
///
/// # Errors
/// A missing or damaged checkpoint, or one without a training record.
pub fn checkpoint_config(ckpt: &Path) -> Result<TrainConfig, ModelError> {
    let (model, _) = Model::load(ckpt)?;
    Ok(training_record(&model, ckpt)?.config)
}

/// The training state a checkpoint `model` (loaded from `ckpt`) carries.
fn training_record(model: &Model, ckpt: &Path) -> Result<TrainRecord, ModelError> {
    serde_json::from_value(model.meta.training.clone())
        .map_err(|e| ModelError::Incompatible { path: ckpt.to_path_buf(), why: format!("no training state: {e}") })
}

/// Loads a checkpoint and checks it belongs to this clip and these settings.
fn resume_from(ckpt: &Path, clip: &Clip, cfg: &TrainConfig) -> Result<(Model, Adam, TrainRecord, Option<validate::Snapshot>), ModelError> {
    if !ckpt.exists() {
        return Err(ModelError::Data(format!("--resume: no checkpoint at {}; start without --resume", ckpt.display())));
    }
    let (model, extra) = Model::load(ckpt)?;
    let incompatible = |why: String| ModelError::Incompatible { path: ckpt.to_path_buf(), why };
    let hashes: Vec<u64> = (0..clip.len()).map(|i| fingerprint(clip.frame(i))).collect();
    if hashes != model.meta.hashes || clip.preprocess != model.meta.preprocess {
        return Err(incompatible("the checkpoint was made from another clip or crop".into()));
    }
    let record = training_record(&model, ckpt)?;
    let mut want = cfg.clone();
    want.poison_step = None;
    if record.config != want {
        return Err(incompatible(format!(
            "the checkpoint was made with other settings ({:?}); resume with the same options",
            record.config
        )));
    }
    let mut adam = Adam::new(sorted_vars(&model.vars), cfg.lr)?;
    adam.load_state(&extra, record.step)?;
    let best = if record.validation.best().is_some() {
        let snap: validate::Snapshot = sorted_vars(&model.vars)
            .into_iter()
            .map(|(name, _)| {
                extra
                    .get(&format!("{}{name}", validate::BEST))
                    .map(|t| (name.clone(), t.clone()))
                    .ok_or_else(|| incompatible(format!("no best decoder tensor for {name}")))
            })
            .collect::<Result<_, _>>()?;
        Some(snap)
    } else {
        None
    };
    Ok((model, adam, record, best))
}
