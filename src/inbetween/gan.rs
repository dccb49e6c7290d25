//! `gan`: the generator's frame γ(x(z)) of each in-between's code (paper §3.3).

use std::time::Instant;

use super::{split, timed, StageTimes, SynthError};
use crate::model::{Model, ModelError};

/// γ's frames for `codes` (planar, one per code).
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
pub fn generate(model: &Model, codes: &[Vec<f32>], times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    let flat: Vec<f32> = codes.concat();
    let t0 = Instant::now();
    let low = model.low_fields(&flat)?;
    times.decoder += t0.elapsed().as_secs_f64();
    let gan = model.gan.as_ref().ok_or(SynthError::NoGenerator)?;
    let out = timed(&mut times.generator, || candle_core::Module::forward(&gan.generator, &low).map_err(ModelError::from))?;
    Ok(split(&out, codes.len())?)
}
