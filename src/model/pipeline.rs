//! The whole training run that `chad train` and the editor share: the manifold (χ and the
//! PCA), then the generator γ, each resumable from the checkpoint beside the model file.
//!
//! Where a run picks up with `resume`: a GAN checkpoint (γ was training), a manifold
//! checkpoint (χ was training), or a finished manifold-only model at `out` (only γ is left).

use std::path::Path;

use super::gan::train::{train_gan, GanConfig, GanProgress};
use super::train::{checkpoint_path, train_seen, TrainConfig, TrainProgress};
use super::{Model, ModelError};
use crate::video::Clip;

/// Progress of either phase.
#[derive(Debug, Clone)]
pub enum Phase<'a> {
    /// Once, as the manifold's training starts: the model with its PCA and codes, its
    /// decoder not trained yet ([`train_seen`]).
    Fitted(&'a Model),
    Manifold(&'a TrainProgress),
    Generator(&'a GanProgress),
}

/// Trains (or resumes) χ and, unless `gan` is `None`, γ on `clip`, writing `out`.
/// `progress` returning `false` cancels with a checkpoint ([`ModelError::Cancelled`]).
pub fn train_model(
    clip: &Clip,
    source_path: &str,
    cfg: &TrainConfig,
    gan: Option<&GanConfig>,
    out: &Path,
    resume: bool,
    progress: &mut dyn FnMut(Phase<'_>) -> bool,
) -> Result<Model, ModelError> {
    let ckpt = checkpoint_path(out);
    let gan_ckpt = if resume && ckpt.exists() { Model::load(&ckpt).ok().map(|(m, _)| m).filter(|m| m.gan.is_some()) } else { None };
    let ckpt_has_gan = gan_ckpt.is_some();
    let manifold_done = resume && !ckpt.exists() && out.exists();
    let mut model = if let Some(model) = gan_ckpt {
        model
    } else if manifold_done {
        Model::load(out)?.0
    } else {
        // Both callbacks report through the one `progress`, one at a time.
        let progress = std::cell::RefCell::new(&mut *progress);
        let mut fitted = |m: &Model| {
            (*progress.borrow_mut())(Phase::Fitted(m));
        };
        train_seen(clip, source_path, cfg, out, resume, &mut fitted, &mut |p| (*progress.borrow_mut())(Phase::Manifold(p)))?
    };
    if model.meta.hashes.len() != clip.len() {
        return Err(ModelError::Data(format!("{} was trained on another clip or crop", out.display())));
    }
    if let Some(gcfg) = gan {
        if model.meta.gan.as_ref().is_none_or(|g| !g.training["finished"].as_bool().unwrap_or(false)) {
            train_gan(&mut model, clip, gcfg, out, ckpt_has_gan, &mut |p| progress(Phase::Generator(p)))?;
        }
    }
    Ok(model)
}

/// The source path to store in a model: relative to the model's folder when the clip sits
/// beside it (so a model and its clip can be moved together), else absolute.
pub fn stored_source_path(video: &Path, out: &Path) -> String {
    let video_abs = std::fs::canonicalize(video).unwrap_or_else(|_| video.to_path_buf());
    let out_dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    match std::fs::canonicalize(out_dir) {
        Ok(dir) => video_abs.strip_prefix(&dir).map_or_else(|_| video_abs.display().to_string(), |rel| rel.display().to_string()),
        Err(_) => video_abs.display().to_string(),
    }
}
