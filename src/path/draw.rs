//! The one entry point that draws a planned segment's in-betweens ([`segment`]), at the model's
//! size or at another: the command line at either size, the editor's preview, its viewer-size
//! pass and its export all draw through it, so that a method, a path and a size are drawn by one
//! piece of code wherever the frames are shown or written.

use super::sized::{self, FromSource};
use super::{spans, PathError, SegmentPlan};
use crate::inbetween::{self, Frame, Render, Span, StageTimes};
use crate::keys::Key;
use crate::model::Model;

/// What draws a segment: the model (or none, before one is trained), the side of the model's
/// frames, and the method with its settings, its backend and the training clip (`how.clip`:
/// the real frames footage paths pass and detail transfer takes its texture from).
#[derive(Clone, Copy)]
pub struct Drawer<'a> {
    pub model: Option<&'a Model>,
    pub res: usize,
    pub how: &'a Render<'a>,
}

/// Where a segment is drawn.
#[derive(Clone, Copy)]
pub enum At<'a> {
    /// At the model's size, from the model's frames: every method and path.
    Model,
    /// At another size, from the source's own frames cut at that size: what
    /// [`sized::unsized_reason`] allows, the rest refused by that rule.
    Size(FromSource<'a>),
}

/// The in-betweens of the planned segment from `a` to `b` (keys at the model's size, `plan`
/// planned on their codes), keys excluded, drawn `at` a size and handed to `each` as each is
/// drawn; `Ok(false)` once `each` said stop (it returns whether to go on: a cancel, a sink that
/// failed). One span from key to key, or on a footage path one per hop between the real frames
/// it passes; each span by the one method dispatch ([`inbetween::draw_each`]) at the model's
/// size, or by [`sized`] at another.
///
/// # Errors
/// What the method, the path or the size refuses (named, with the fix), drawing failures.
pub fn segment(
    d: &Drawer,
    (a, b): (&Key, &Key),
    plan: &SegmentPlan,
    at: At,
    each: &mut dyn FnMut(Frame) -> bool,
) -> Result<bool, PathError> {
    if let At::Size(at) = at {
        return sized::draw(d, &at, (a, b), plan, each);
    }
    let codes = plan.code_rows(d.model.map_or(0, Model::k));
    let mut times = StageTimes::default();
    for (ka, kb, range) in spans(d.model, d.how.clip, a, b, plan)? {
        let span = Span { a: &ka, b: &kb, codes: &codes[range.clone()], ts: &plan.weights[range] };
        if !inbetween::draw_each(d.model, d.res, d.how, &span, &mut times, each)? {
            return Ok(false);
        }
    }
    Ok(true)
}
