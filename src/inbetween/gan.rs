//! `gan`: the generator's frame γ(x(z)) of each in-between's code (paper §3.3), carried into the
//! keys. γ's picture of a key's pose is not the key: on the demo it draws a training frame as
//! its PCA picture, and a key that is a training frame is its own anchor, which γ's frames a
//! little way off take only in part. So γ's frames alone step from the key to another picture
//! at both ends. Between two keys γ draws without the keys' own anchors, and each key's
//! difference from γ's picture of it (also without them) is moved onto the in-between by the
//! field difference, as the warp moves the key itself, and added, fading from the key it
//! belongs to (weight 1 − t from the first key, t from the second): at a key the sum is the key.
//!
//! At another size than the model's ([`KeyResiduals::at_size`]) the same sum is taken there: γ's
//! frames (made of the model's pictures, which exist at its size only) scaled up, and each key's
//! difference from them taken from the key at that size, so the detail the footage has beyond
//! the model's size comes from the keys, moved by the field difference scaled up, as the warp at
//! a size moves its keys. At a key the sum is the key at that size.

use candle_core::{Device, Tensor};

use super::{timed, Span, StageTimes, SynthError, GAN_CHUNK};
use crate::image_buf::resample::{upsample, upsample_field};
use crate::image_buf::{Bspline, PlanarRef};
use crate::model::{GeneratedFrames, Model, ModelError};

/// γ's frames for `codes` drawn without the training frames `skip` (planar, one per code).
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
pub fn generate_without(model: &Model, codes: &[Vec<f32>], skip: &[usize], times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    Ok(drawn(model, codes, skip, times)?.0)
}

/// γ's frames for `codes` drawn without the training frames `skip`, and the codes' fields at
/// the decoder's native size (one decoder pass for both).
fn drawn(model: &Model, codes: &[Vec<f32>], skip: &[usize], times: &mut StageTimes) -> Result<GeneratedFrames, SynthError> {
    let frames = timed(&mut times.generator, || model.generate_without(&codes.concat(), skip))?;
    frames.ok_or(SynthError::NoGenerator)
}

/// γ's frames of the in-betweens of `span`, carried into its keys (the module doc).
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
pub fn between(model: &Model, span: &Span, times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    if span.codes.is_empty() {
        return Ok(Vec::new());
    }
    KeyResiduals::new(model, span, times)?.draw(model, span.codes, span.ts, times)
}

/// γ's in-betweens of `span` at `size` (`(h, w)`; the model's square too), `keys` its two keys
/// at that size (planar), handed to `each` as they are drawn, [`GAN_CHUNK`] per forward pass, so
/// that a long segment can stop between passes; `Ok(false)` once `each` said stop.
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, decoder failures, what `each` returns.
pub fn each_at_size(
    model: &Model,
    span: &Span,
    keys: (&[f32], &[f32]),
    size: (usize, usize),
    times: &mut StageTimes,
    each: &mut dyn FnMut(Vec<f32>) -> Result<bool, SynthError>,
) -> Result<bool, SynthError> {
    if span.codes.is_empty() {
        return Ok(true);
    }
    let residuals = KeyResiduals::at_size(model, span, keys, size, times)?;
    for (codes, ts) in span.codes.chunks(GAN_CHUNK).zip(span.ts.chunks(GAN_CHUNK)) {
        for frame in residuals.draw(model, codes, ts, times)? {
            if !each(frame)? {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// What each key adds to γ's frames between them: its difference from γ's picture of it
/// (prefiltered for B-spline sampling, as γ samples its anchors), and its field at the
/// decoder's native size; and the training frames γ draws them without (the keys that name
/// their training frame: a footage path's hops are drawn between nodes that do not, so there
/// γ keeps their anchors and the residuals alone meet the nodes).
pub struct KeyResiduals {
    residuals: [Bspline; 2],
    fields: [Vec<f32>; 2],
    skip: Vec<usize>,
    /// `(height, width)` of the frames drawn: the model's square, or another size.
    size: (usize, usize),
}

impl KeyResiduals {
    /// The keys' residuals for the segment `span` (the model's size).
    ///
    /// # Errors
    /// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
    pub fn new(model: &Model, span: &Span, times: &mut StageTimes) -> Result<Self, SynthError> {
        let res = model.meta.res();
        let keys = span.planar_keys(res);
        Self::at_size(model, span, (keys.0.data(), keys.1.data()), (res, res), times)
    }

    /// The keys' residuals for drawing `span` at `size` (`(h, w)`): `keys` are its two keys at
    /// that size (planar), `span`'s own at the model's, whose codes γ draws from. At the model's
    /// size this is [`KeyResiduals::new`].
    ///
    /// # Errors
    /// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
    pub fn at_size(
        model: &Model,
        span: &Span,
        keys: (&[f32], &[f32]),
        size: (usize, usize),
        times: &mut StageTimes,
    ) -> Result<Self, SynthError> {
        let res = model.meta.res();
        let codes = [span.a.code.clone(), span.b.code.clone()];
        let skip: Vec<usize> = [span.a, span.b].iter().filter_map(|k| k.footage.as_ref().map(|f| f.index)).collect();
        let (drawn, mut fields) = drawn(model, &codes, &skip, times)?;
        let residual = |key: &[f32], g: &[f32]| {
            let g = upsample(g, (res, res), size);
            let r: Vec<f32> = key.iter().zip(&g).map(|(k, g)| k - g).collect();
            Bspline::new(PlanarRef::new(&r, 3, size.0, size.1))
        };
        let residuals = [residual(keys.0, &drawn[0]), residual(keys.1, &drawn[1])];
        let fb = fields.pop().unwrap_or_default();
        let fa = fields.pop().unwrap_or_default();
        Ok(Self { residuals, fields: [fa, fb], skip, size })
    }

    /// The in-betweens at `ts` (0 the first key, 1 the second) whose codes are `codes`: γ's
    /// frames without the keys' anchors (scaled up to the size drawn at), with both keys'
    /// residuals moved onto each and added.
    ///
    /// # Errors
    /// Decoder failures.
    pub fn draw(&self, model: &Model, codes: &[Vec<f32>], ts: &[f32], times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
        let res = model.meta.res();
        let (mut frames, fields) = drawn(model, codes, &self.skip, times)?;
        if self.size != (res, res) {
            frames.iter_mut().for_each(|f| *f = upsample(f, (res, res), self.size));
        }
        timed(&mut times.generator, || -> Result<(), ModelError> {
            for ((x, &t), frame) in fields.iter().zip(ts).zip(frames.iter_mut()) {
                self.carry(model, x, t, frame)?;
            }
            Ok(())
        })?;
        Ok(frames)
    }

    /// Adds both keys' residuals, moved onto the field `x` and weighed by `t`, to `frame`.
    fn carry(&self, model: &Model, x: &[f32], t: f32, frame: &mut [f32]) -> Result<(), ModelError> {
        let (fr, res) = (model.meta.decoder.field_res, model.meta.res());
        for (k, weight) in [1.0 - t, t].into_iter().enumerate() {
            if weight <= 0.0 {
                continue;
            }
            let diff: Vec<f32> = x.iter().zip(&self.fields[k]).map(|(a, b)| a - b).collect();
            let mut u = model.decoder.upsample(&Tensor::from_vec(diff, (1, 2, fr, fr), &Device::Cpu)?)?.flatten_all()?.to_vec1::<f32>()?;
            if self.size != (res, res) {
                u = upsample_field(&u, (res, res), self.size);
            }
            let moved = self.residuals[k].warp(&u);
            frame.iter_mut().zip(moved.iter()).for_each(|(f, r)| *f += weight * r);
        }
        frame.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
        Ok(())
    }
}
