//! `gan`: the generator's frame γ(x(z)) of each in-between's code (paper §3.3).

use super::{timed, StageTimes, SynthError};
use crate::model::Model;

/// γ's frames for `codes` (planar, one per code).
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
pub fn generate(model: &Model, codes: &[Vec<f32>], times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    let flat: Vec<f32> = codes.concat();
    let frames = timed(&mut times.generator, || model.generate(&flat))?;
    frames.ok_or(SynthError::NoGenerator)
}
