//! Fitting γ after the manifold ([`super::anchors::fit`]) and writing it into the model file.
//! The fit takes seconds (about 20 s for the demo's 800 frames at 128² on 2 cores), so an interrupted fit
//! starts again rather than resuming from a checkpoint.

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::anchors::{self, AnchorConfig, FitProgress};
use crate::model::file::{GanDesign, GanMeta, GanPart};
use crate::model::{Model, ModelError};
use crate::video::Clip;

/// γ's fitting settings (none an artist sets: the fit chooses them).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GanConfig {
    /// Test hook: make the fit's loss non-finite at this step.
    #[serde(skip)]
    #[doc(hidden)]
    pub poison_step: Option<u64>,
}

/// What the progress callback sees after each fitted frame.
#[derive(Debug, Clone)]
pub struct GanProgress {
    pub step: u64,
    pub total_steps: u64,
    /// Mean L1 of the best settings so far.
    pub l1: f32,
    pub elapsed_secs: f64,
}

/// What the fit found, saved in `meta.gan.training`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GanRecord {
    /// Frames drawn to fit.
    pub steps: u64,
    /// Mean L1 at the chosen settings, and with the two nearest anchors at the least spread.
    pub l1: f32,
    pub l1_nearest: f32,
    pub wall_secs: f64,
    pub finished: bool,
}

/// Fits γ into `model` from its training clip `clip` and writes the model to `out`.
///
/// # Errors
/// [`ModelError::Cancelled`] when `progress` returns `false`, [`ModelError::Data`] for a loss
/// that is not a number, a clip that is not the model's, write failures.
pub fn train_gan(
    model: &mut Model,
    clip: &Clip,
    cfg: &GanConfig,
    out: &Path,
    progress: &mut dyn FnMut(&GanProgress) -> bool,
) -> Result<(), ModelError> {
    let started = Instant::now();
    let mut bad = None;
    let mut report = |p: &FitProgress| {
        let l1 = if cfg.poison_step == Some(p.step) { f32::NAN } else { p.l1 };
        if !l1.is_finite() {
            bad = Some((p.step, l1));
            return false;
        }
        progress(&GanProgress { step: p.step, total_steps: p.total_steps, l1, elapsed_secs: started.elapsed().as_secs_f64() })
    };
    let fitted = anchors::fit(model, clip, AnchorConfig::for_model(model), &mut report);
    if let Some((step, value)) = bad {
        return Err(ModelError::Data(format!(
            "fitting γ: the loss became {value} at frame {step}: the model holds values that are not numbers; train it again"
        )));
    }
    let (gamma, means) = fitted?;
    let best = means.iter().copied().fold(f32::INFINITY, f32::min);
    let record = GanRecord {
        steps: gamma.frames().len().min(anchors::FIT_SAMPLES) as u64,
        l1: best,
        l1_nearest: means.first().copied().unwrap_or(f32::NAN),
        wall_secs: started.elapsed().as_secs_f64(),
        finished: true,
    };
    let training = serde_json::to_value(&record).map_err(|e| ModelError::Data(e.to_string()))?;
    model.meta.gan = Some(GanMeta { config: GanDesign::Anchors(gamma.config().clone()), training });
    model.gan = Some(GanPart { anchors: gamma });
    model.save(out, &std::collections::BTreeMap::new())
}
