//! The whole training run that `chad train` and the editor share: the manifold (χ and the
//! PCA), then the generator γ, each resumable from the checkpoint beside the model file.
//!
//! Where a run picks up with `resume`: a manifold checkpoint (χ was training), or a finished
//! model at `out` (only γ is left, when it has none: γ's fit takes seconds and starts again).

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
    let manifold_done = resume && !ckpt.exists() && out.exists();
    let mut model = if manifold_done {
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
        if model.gan.is_none() {
            train_gan(&mut model, clip, gcfg, out, &mut |p| progress(Phase::Generator(p)))?;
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
