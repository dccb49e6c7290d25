//! Detail transfer at the output size, coarse to fine: the choices are made at the model's
//! size, where the nearest frames, their alignment and the min-cost path are tuned and cheap
//! ([`choose`](super::choose)); the pixels are the output size's. The structure is the warp
//! in-between at that size (or γ's frame there, [`gan::KeyResiduals::at_size`]); the keys'
//! candidates are the keys warped onto it there (on γ's structure by their alignment fields
//! scaled up), a training frame's candidate is that frame cut from the source at the output size
//! and moved by its alignment field scaled up; the trust fallback and the screened-Poisson blend
//! run at the output size. At the model's size the frames are [`detail`](super)'s.

use std::borrow::Cow;

use super::{align_frames, carried, choose, dissolve_weights, Choice, Source, Structure};
use crate::image_buf::resample::upsample_field;
use crate::image_buf::warp_cpu;
use crate::image_buf::Planar;
use crate::inbetween::warp;
use crate::inbetween::{gan, Frame, Render, Span, StageTimes, SynthError};
use crate::keys::Key;
use crate::model::Model;
use crate::synth::blend;

/// A span's detail transfer, chosen at the model's size, to be drawn at another.
pub struct DetailAtSize<'a> {
    model: &'a Model,
    how: &'a Render<'a>,
    span: &'a Span<'a>,
    choice: Choice,
}

impl<'a> DetailAtSize<'a> {
    /// Makes the choices of `span` at the model's size.
    ///
    /// # Errors
    /// [`SynthError::NeedsFrames`] without the training clip, [`SynthError::NoGenerator`] on
    /// γ's structure for a model without γ, decoder failures.
    pub fn choose(model: &'a Model, how: &'a Render<'a>, span: &'a Span<'a>) -> Result<Self, SynthError> {
        let choice = choose(model, how, span, &mut StageTimes::default())?;
        Ok(Self { model, how, span, choice })
    }

    /// The training frames (indices into the clip) whose detail the in-betweens carry: what must
    /// be cut from the source at the output size for [`DetailAtSize::draw`].
    pub fn frames(&self) -> Vec<usize> {
        let mut out: Vec<usize> = (0..self.choice.chosen.len())
            .flat_map(|i| dissolve_weights(&self.choice.chosen, i, self.how.detail.dissolve))
            .filter_map(|(s, _)| if let Source::Frame(j) = s { Some(j) } else { None })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The in-betweens at `size` (`(h, w)`), blended at λ, handed to `each` as each is drawn
    /// (with λ's travel there, no blend kept): `full` the span's keys at that size, `frame(j)`
    /// training frame j at that size (planar).
    /// `Ok(false)` once `each` said stop.
    ///
    /// # Errors
    /// A training frame `frame` does not have, drawing or alignment failures.
    pub fn draw(
        &self,
        full: (&Key, &Key),
        size: (usize, usize),
        frame: &dyn Fn(usize) -> Option<Planar>,
        each: &mut dyn FnMut(Frame) -> bool,
    ) -> Result<bool, SynthError> {
        let how = self.how;
        let plan = blend::BlendPlan::new(size.0, size.1);
        let blended = |(source, target): (Vec<f32>, Vec<f32>)| -> Frame {
            let spectra = blend::BlendSpectra::new(&plan, &source, &target, 3);
            let pixels = spectra.blend(&plan, how.detail.lambda).into_iter().map(|v| v.clamp(0.0, 1.0)).collect();
            Frame { pixels: Planar::new(pixels, 3, size.0, size.1), blend: None, travel: Some(blend::travel(&source, &target, 3)) }
        };
        if how.detail.structure == Structure::Gan {
            return self.draw_onto_gan(full, size, frame, &mut |parts| each(blended(parts)));
        }
        let res = self.model.meta.res();
        let mut failed = None;
        let mut i = 0;
        let flow = how.warp.flow_params();
        let at = warp::AtSize { res, full, size, backend: how.backend(), opts: &how.warp, flow: &flow };
        let done = warp::parts_at_size(self.span, &at, &mut |part| {
            let keys = |k: usize| Ok(Cow::Borrowed(if k == 0 { part.a.data() } else { part.b.data() }));
            let drawn = self.frame_at(i, part.blend(), &keys, size, frame).map(&blended);
            i += 1;
            match drawn {
                Ok(f) => each(f),
                Err(e) => {
                    failed = Some(e);
                    false
                }
            }
        })?;
        failed.map_or(Ok(done), Err)
    }

    /// [`DetailAtSize::draw`] onto γ's frames at `size`: each in-between's blend source and
    /// target, the keys moved onto it by their alignment fields scaled up.
    fn draw_onto_gan(
        &self,
        full: (&Key, &Key),
        size: (usize, usize),
        frame: &dyn Fn(usize) -> Option<Planar>,
        each: &mut dyn FnMut((Vec<f32>, Vec<f32>)) -> bool,
    ) -> Result<bool, SynthError> {
        let (model, span) = (self.model, self.span);
        let res = model.meta.res();
        let times = &mut StageTimes::default();
        let keys = (crate::pixels::planar_sized(&full.0.pixels, size), crate::pixels::planar_sized(&full.1.pixels, size));
        let mut i = 0;
        gan::each_at_size(model, span, (keys.0.data(), keys.1.data()), size, times, &mut |target| {
            let moved = |k: usize| -> Result<Cow<'_, [f32]>, SynthError> {
                let field = self.choice.fields[i].get(k).and_then(Option::as_deref).ok_or_else(|| {
                    SynthError::Model(crate::model::ModelError::Data("a key's alignment onto γ's frame was not kept".into()))
                })?;
                let key = if k == 0 { &keys.0 } else { &keys.1 };
                Ok(Cow::Owned(warp_cpu(key.view(), &upsample_field(field, (res, res), size)).into_vec()))
            };
            let parts = self.frame_at(i, target, &moved, size, frame)?;
            i += 1;
            Ok(each(parts))
        })
    }

    /// In-between `i`'s blend source (its chosen detail at the output size, where trusted) and
    /// target (the structure there), `key(0)` and `key(1)` the keys moved onto it there.
    fn frame_at<'k>(
        &self,
        i: usize,
        target: Vec<f32>,
        key: &dyn Fn(usize) -> Result<Cow<'k, [f32]>, SynthError>,
        size: (usize, usize),
        frame: &dyn Fn(usize) -> Option<Planar>,
    ) -> Result<(Vec<f32>, Vec<f32>), SynthError> {
        let (c, params) = (&self.choice, &self.how.detail);
        let res = self.model.meta.res();
        let source = carried(&c.chosen, i, params, &target, size, &mut |from| {
            let j = match from {
                Source::KeyA => return key(0),
                Source::KeyB => return key(1),
                Source::Frame(j) => j,
            };
            let found = c.sources[i].iter().position(|s| *s == from).and_then(|k| c.fields[i][k].as_deref());
            let field = match found {
                Some(u) => Cow::Borrowed(u),
                // A neighbour's choice that is not among this frame's candidates: align it here.
                None => {
                    let clip = self.how.clip.ok_or(SynthError::NeedsFrames)?;
                    let times = &mut StageTimes::default();
                    Cow::Owned(align_frames(self.model, clip, &[j], &self.span.codes[i], &c.targets[i], params, times)?.1.swap_remove(0))
                }
            };
            let full = frame(j).ok_or_else(|| {
                SynthError::Model(crate::model::ModelError::Data(format!("training frame {j} was not read at the output size")))
            })?;
            Ok(Cow::Owned(warp_cpu(full.view(), &upsample_field(&field, (res, res), size)).into_vec()))
        })?;
        Ok((source, target))
    }
}
