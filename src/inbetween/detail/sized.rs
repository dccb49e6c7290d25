//! Detail transfer at the output size, coarse to fine: the choices are made at the model's
//! size, where the nearest frames, their alignment and the min-cost path are tuned and cheap
//! ([`choose`](super::choose)); the pixels are the output size's. The structure is the warp
//! in-between at that size, the keys' candidates are the keys warped onto it there, a training
//! frame's candidate is that frame cut from the source at the output size and moved by its
//! alignment field scaled up, the trust fallback and the screened-Poisson blend run at the output
//! size. At the model's size the frames are [`detail`](super::detail)'s.

use std::borrow::Cow;

use super::{align_frames, carried, choose, dissolve_weights, Choice, Source};
use crate::image_buf::resample::upsample_field;
use crate::image_buf::warp_cpu;
use crate::image_buf::Planar;
use crate::inbetween::warp::{self, WarpPart};
use crate::inbetween::{Render, Span, StageTimes, SynthError};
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
    /// Makes the choices of `span` at the model's size (on the warp's structure only).
    ///
    /// # Errors
    /// [`SynthError::NeedsFrames`] without the training clip, γ's structure (it is drawn at the
    /// model's size only), decoder failures.
    pub fn choose(model: &'a Model, how: &'a Render<'a>, span: &'a Span<'a>) -> Result<Self, SynthError> {
        if how.detail.structure != super::Structure::Warp {
            return Err(SynthError::Model(crate::model::ModelError::Data(
                "detail transfer on the generator's frames is drawn at the model's size only".into(),
            )));
        }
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

    /// The in-betweens at `size` (`(h, w)`), blended at λ, handed to `each` as each is drawn:
    /// `full` the span's keys at that size, `frame(j)` training frame j at that size (planar).
    /// `Ok(false)` once `each` said stop.
    ///
    /// # Errors
    /// A training frame `frame` does not have, drawing or alignment failures.
    pub fn draw(
        &self,
        full: (&Key, &Key),
        size: (usize, usize),
        frame: &dyn Fn(usize) -> Option<Planar>,
        each: &mut dyn FnMut(Vec<f32>) -> bool,
    ) -> Result<bool, SynthError> {
        let res = self.model.meta.res();
        let how = self.how;
        let plan = blend::BlendPlan::new(size.0, size.1);
        let mut failed = None;
        let mut i = 0;
        let flow = how.warp.flow_params();
        let at = warp::AtSize { res, full, size, backend: how.backend(), opts: &how.warp, flow: &flow };
        let done = warp::parts_at_size(self.span, &at, &mut |part| {
            let drawn = self.frame_at(i, &part, size, frame).map(|(source, target)| {
                let spectra = blend::BlendSpectra::new(&plan, &source, &target, 3);
                spectra.blend(&plan, how.detail.lambda).into_iter().map(|v| v.clamp(0.0, 1.0)).collect()
            });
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

    /// In-between `i`'s blend source (its chosen detail at the output size, where trusted) and
    /// target (the warp's in-between there).
    fn frame_at(
        &self,
        i: usize,
        part: &WarpPart,
        size: (usize, usize),
        frame: &dyn Fn(usize) -> Option<Planar>,
    ) -> Result<(Vec<f32>, Vec<f32>), SynthError> {
        let (c, params) = (&self.choice, &self.how.detail);
        let res = self.model.meta.res();
        let target = part.blend();
        let source = carried(&c.chosen, i, params, &target, size, &mut |from| {
            let j = match from {
                Source::KeyA => return Ok(Cow::Borrowed(part.a.data())),
                Source::KeyB => return Ok(Cow::Borrowed(part.b.data())),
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
