//! Training γ (paper §4.1) after the manifold: the decoder is frozen, so every training
//! frame's field is computed once. Each step draws a random batch and
//! 1. updates the discriminator by plain SGD on the BCE of its logits against the soft,
//!    sometimes flipped labels of [`super::labels`];
//! 2. updates the generator by Adam on `adversarial + l1_weight · L1(γ(x), f)`.
//!
//! The L1 weight defaults to 100 (as in pix2pix, Isola et al. 2017): on a CPU budget of a few
//! thousand steps the reconstruction term has to carry most of the learning, and the
//! adversarial term then sharpens what L1 alone would blur. Checkpoints hold γ, the
//! discriminator and Adam's moments, so `--resume` continues exactly.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use super::{bce_with_logits, labels, Discriminator, Generator, GeneratorConfig};
use crate::model::adam::Adam;
use crate::model::file::{GanMeta, GanPart};
use crate::model::init::{seed_vars, sorted_vars};
use crate::model::train::checkpoint_path;
use crate::model::{Model, ModelError};
use crate::rng::SplitMix64;
use crate::video::Clip;

/// GAN training settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GanConfig {
    pub seed: u64,
    pub epochs: usize,
    pub batch: usize,
    /// Adam step size for γ.
    pub lr_generator: f64,
    /// SGD step size for the discriminator.
    pub lr_discriminator: f64,
    /// Weight of the L1 reconstruction term.
    pub l1_weight: f64,
    pub checkpoint_every: u64,
    /// Test hook: make the loss non-finite at this step.
    #[serde(skip)]
    #[doc(hidden)]
    pub poison_step: Option<u64>,
}

impl Default for GanConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            epochs: 12,
            batch: 16,
            lr_generator: 1e-3,
            lr_discriminator: 0.5,
            l1_weight: 100.0,
            checkpoint_every: 100,
            poison_step: None,
        }
    }
}

/// What the progress callback sees after each step.
#[derive(Debug, Clone)]
pub struct GanProgress {
    pub step: u64,
    pub total_steps: u64,
    pub d_loss: f32,
    pub g_adversarial: f32,
    pub g_l1: f32,
    pub elapsed_secs: f64,
}

/// Training state saved in `meta.gan.training`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GanRecord {
    pub config: GanConfig,
    pub step: u64,
    pub total_steps: u64,
    pub rng: SplitMix64,
    /// Per step: (discriminator BCE, generator adversarial BCE, generator L1).
    pub losses: Vec<(f32, f32, f32)>,
    pub wall_secs: f64,
    pub finished: bool,
}

/// Frames `idx` of `clip` as `(B, 3, res, res)` f32 in [0, 1].
fn frames(clip: &Clip, idx: &[usize]) -> candle_core::Result<Tensor> {
    let bytes: Vec<u8> = idx.iter().flat_map(|&i| clip.frame(i).iter().copied()).collect();
    crate::model::train::loss::frames_tensor(&bytes, idx.len(), clip.res as usize)
}

/// Trains γ into `model` and writes the model to `out`. With `resume`, continues from the
/// GAN checkpoint beside `out`.
pub fn train_gan(
    model: &mut Model,
    clip: &Clip,
    cfg: &GanConfig,
    out: &Path,
    resume: bool,
    progress: &mut dyn FnMut(&GanProgress) -> bool,
) -> Result<(), ModelError> {
    let ckpt = checkpoint_path(out);
    let train_idx = training_frames(model, clip)?;
    let gcfg = GeneratorConfig::for_res(model.meta.decoder.field_res, model.meta.res(), model.meta.decoder.field_scale);
    let disc_vars = VarMap::new();
    let disc = Discriminator::new(&gcfg, VarBuilder::from_varmap(&disc_vars, DType::F32, &Device::Cpu))?;
    let (mut adam, mut record) = if resume { resume_gan(model, cfg, &ckpt, &disc_vars)? } else { fresh_gan(model, cfg, gcfg, &disc_vars)? };
    record.total_steps = (cfg.epochs * train_idx.len().div_ceil(cfg.batch.max(1))) as u64;
    // The decoder is frozen: cut the fields off its graph, or every step would backpropagate
    // through (and keep alive) the decoder pass over the whole clip.
    let fields = model.low_fields_all()?.detach();
    let disc_params = sorted_vars(&disc_vars);
    let stepper = Stepper { clip, cfg, train_idx: &train_idx, disc: &disc, disc_params: &disc_params, fields: &fields, ckpt: &ckpt };
    let started = Instant::now();
    let wall_before = record.wall_secs;
    while record.step < record.total_steps {
        let (d_value, adv_value, l1_value) = stepper.step(model, &mut adam, &mut record)?;
        record.step += 1;
        record.losses.push((d_value, adv_value, l1_value));
        record.wall_secs = wall_before + started.elapsed().as_secs_f64();
        let p = GanProgress {
            step: record.step,
            total_steps: record.total_steps,
            d_loss: d_value,
            g_adversarial: adv_value,
            g_l1: l1_value,
            elapsed_secs: record.wall_secs,
        };
        if !progress(&p) {
            save(model, &adam, &record, &disc_params, &ckpt)?;
            return Err(ModelError::Cancelled);
        }
        if cfg.checkpoint_every > 0 && record.step % cfg.checkpoint_every == 0 && record.step < record.total_steps {
            save(model, &adam, &record, &disc_params, &ckpt)?;
        }
    }
    record.finished = true;
    save(model, &adam, &record, &disc_params, out)?;
    let _ = std::fs::remove_file(&ckpt);
    Ok(())
}

/// The frames γ trains on: every frame of `clip` not held out, which must be the frames
/// `model` was trained on.
fn training_frames(model: &Model, clip: &Clip) -> Result<Vec<usize>, ModelError> {
    let n = clip.len();
    if n != model.meta.numbers.len() {
        return Err(ModelError::Data(format!(
            "GAN training: the clip has {n} frames but the model was trained on {}",
            model.meta.numbers.len()
        )));
    }
    let train_idx: Vec<usize> = (0..n).filter(|&i| !model.meta.is_held_out(i)).collect();
    if train_idx.is_empty() {
        return Err(ModelError::Data("GAN training: every frame is held out".into()));
    }
    Ok(train_idx)
}

/// Loads the GAN checkpoint `ckpt` into `model` and the discriminator's `disc_vars`, after
/// checking it belongs to this clip and these settings.
fn resume_gan(model: &mut Model, cfg: &GanConfig, ckpt: &Path, disc_vars: &VarMap) -> Result<(Adam, GanRecord), ModelError> {
    let (loaded, extra) = Model::load(ckpt)?;
    let incompatible = |why: String| ModelError::Incompatible { path: ckpt.to_path_buf(), why };
    if loaded.meta.hashes != model.meta.hashes {
        return Err(incompatible("the GAN checkpoint was made from another clip".into()));
    }
    let (Some(gan), Some(meta)) = (loaded.gan, loaded.meta.gan) else {
        return Err(incompatible("not a GAN checkpoint".into()));
    };
    let record: GanRecord =
        serde_json::from_value(meta.training.clone()).map_err(|e| incompatible(format!("no GAN training state: {e}")))?;
    let mut want = cfg.clone();
    want.poison_step = None;
    if record.config != want {
        return Err(incompatible(format!("the GAN checkpoint was made with other settings ({:?})", record.config)));
    }
    for (name, var) in sorted_vars(disc_vars) {
        let t = extra.get(&format!("discriminator.{name}")).ok_or_else(|| incompatible(format!("no discriminator weights `{name}`")))?;
        var.set(t)?;
    }
    let mut adam = Adam::new(sorted_vars(&gan.vars), cfg.lr_generator)?;
    let state: BTreeMap<String, Tensor> =
        extra.iter().filter_map(|(k, v)| k.strip_prefix("gan.").map(|k| (k.to_string(), v.clone()))).collect();
    adam.load_state(&state, record.step)?;
    model.gan = Some(gan);
    model.meta.gan = Some(meta);
    Ok((adam, record))
}

/// A seeded γ in `model`, seeded discriminator weights in `disc_vars`, and a new record.
fn fresh_gan(model: &mut Model, cfg: &GanConfig, gcfg: GeneratorConfig, disc_vars: &VarMap) -> Result<(Adam, GanRecord), ModelError> {
    let vars = VarMap::new();
    let generator = Generator::new(&gcfg, VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu))?;
    seed_vars(&vars, cfg.seed ^ 0x9e4, &[], 1.0)?;
    seed_vars(disc_vars, cfg.seed ^ 0xd15c, &[], 1.0)?;
    let adam = Adam::new(sorted_vars(&vars), cfg.lr_generator)?;
    model.gan = Some(GanPart { vars, generator });
    model.meta.gan = Some(GanMeta { config: gcfg, training: serde_json::Value::Null });
    let record = GanRecord {
        config: cfg.clone(),
        step: 0,
        total_steps: 0,
        rng: SplitMix64::new(cfg.seed ^ 0x6a4),
        losses: Vec::new(),
        wall_secs: 0.0,
        finished: false,
    };
    Ok((adam, record))
}

/// Writes `model` with `record` to `path`; until training has finished, with the
/// discriminator's weights and Adam's moments, so that resuming continues exactly.
fn save(model: &mut Model, adam: &Adam, record: &GanRecord, disc_params: &[(String, Var)], path: &Path) -> Result<(), ModelError> {
    if let Some(meta) = model.meta.gan.as_mut() {
        meta.training = serde_json::to_value(record).map_err(|e| ModelError::Data(e.to_string()))?;
    }
    let mut extra = BTreeMap::new();
    if !record.finished {
        for (name, var) in disc_params {
            extra.insert(format!("discriminator.{name}"), var.as_tensor().clone());
        }
        for (k, v) in adam.state() {
            extra.insert(format!("gan.{k}"), v);
        }
    }
    model.save(path, &extra)
}

/// What every training step reads.
struct Stepper<'a> {
    clip: &'a Clip,
    cfg: &'a GanConfig,
    train_idx: &'a [usize],
    disc: &'a Discriminator,
    disc_params: &'a [(String, Var)],
    /// The frozen decoder's low-resolution field of every frame.
    fields: &'a Tensor,
    ckpt: &'a Path,
}

impl Stepper<'_> {
    /// One step on a random batch: the discriminator's update, then γ's. Returns the
    /// discriminator BCE, γ's adversarial BCE and γ's L1; a non-finite one stops training
    /// before either update.
    fn step(&self, model: &Model, adam: &mut Adam, record: &mut GanRecord) -> Result<(f32, f32, f32), ModelError> {
        let (cfg, train_idx, disc) = (self.cfg, self.train_idx, self.disc);
        let batch: Vec<usize> = (0..cfg.batch.min(train_idx.len())).map(|_| train_idx[record.rng.below(train_idx.len())]).collect();
        let real = frames(self.clip, &batch)?;
        let ids = Tensor::from_vec(batch.iter().map(|&i| i as u32).collect::<Vec<_>>(), batch.len(), &Device::Cpu)?;
        let x = self.fields.index_select(&ids, 0)?;
        let generator = &model.gan.as_ref().ok_or_else(|| ModelError::Data("no generator".into()))?.generator;
        let fake = generator.forward(&x)?;
        // 1. Discriminator.
        let lab = labels::draw(&mut record.rng, batch.len());
        let y_real = Tensor::from_vec(lab.real, batch.len(), &Device::Cpu)?;
        let y_fake = Tensor::from_vec(lab.fake, batch.len(), &Device::Cpu)?;
        let d_loss = (bce_with_logits(&disc.forward(&real)?, &y_real)? + bce_with_logits(&disc.forward(&fake.detach())?, &y_fake)?)?;
        let d_value = d_loss.to_scalar::<f32>()?;
        // 2. Generator.
        let target = Tensor::full(labels::GENERATOR_TARGET, batch.len(), &Device::Cpu)?;
        let adv = bce_with_logits(&disc.forward(&fake)?, &target)?;
        let l1 = (&fake - &real)?.abs()?.mean_all()?;
        let g_loss = (&adv + (&l1 * cfg.l1_weight)?)?;
        let (adv_value, mut l1_value) = (adv.to_scalar::<f32>()?, l1.to_scalar::<f32>()?);
        if cfg.poison_step == Some(record.step) {
            l1_value = f32::NAN;
        }
        for value in [d_value, adv_value, l1_value] {
            if !value.is_finite() {
                return Err(ModelError::NonFinite { step: record.step, value, checkpoint: self.ckpt.display().to_string() });
            }
        }
        let d_grads = d_loss.backward()?;
        for (_, var) in self.disc_params {
            if let Some(g) = d_grads.get(var.as_tensor()) {
                var.set(&(var.as_tensor() - (g * cfg.lr_discriminator)?)?.detach())?;
            }
        }
        adam.apply(&g_loss.backward()?)?;
        Ok((d_value, adv_value, l1_value))
    }
}
