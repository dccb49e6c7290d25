//! In-betweens at the viewer's size: once a segment is on screen at the model's size, it is
//! drawn again at the size the viewer has on screen (where that is larger than the model's
//! frames), the keys and the footage's frames cut from the source at that size
//! ([`crate::path::sized`]), nearest the playhead first: what an export at a size draws, by the
//! same rule ([`sized::unsized_reason`]), so that the preview is the export; a posed key is
//! posed at that size. What cannot be drawn at a size (another method, a spline or manifold
//! path) stays at the model's, in the export too.

use std::collections::HashMap;
use std::sync::Arc;

use super::session::{Session, VIEW_FRAMES};
use super::{active, Event, JobError, State};
use crate::gpu::Backend;
use crate::path::{self, sized};
use crate::pixels::Rgba;
use crate::project::segments::SegmentSpec;

/// A segment drawn at the viewer's size: its frames and its two keys (source frame number and
/// picture), as RGBA, and how much λ's travel changes its frames there (detail transfer).
type Drawn = (Vec<Rgba>, Vec<(u32, Rgba)>, Option<f32>);

impl State {
    /// The next wanted segment shown at the model's size (or at another viewer size) not yet
    /// drawn or refused at the viewer's, nearest the focus first: [`State::render_view`] draws
    /// it there, or says why it cannot be.
    pub(super) fn pending_view(&self) -> Option<SegmentSpec> {
        let wanted = self.wanted.as_ref()?;
        let (w, h) = wanted.view?;
        let session = self.session.as_ref()?;
        let res = session.res();
        let size = (h as usize, w as usize);
        if size == (res, res) {
            return None;
        }
        let drawable = |s: &&SegmentSpec| {
            let k = &s.key;
            k.inbetweens > 0
                && session
                    .cache
                    .get(k)
                    .is_some_and(|r| r.route.is_some() && r.view_refused.as_ref().is_none_or(|(s, _)| *s != size) && r.size != Some(size))
        };
        wanted.specs.iter().filter(drawable).min_by_key(|s| s.distance(wanted.focus)).copied()
    }

    /// Draws `spec` at the viewer's size and sends it with its two keys cut at that size; a
    /// segment that cannot be drawn there is remembered as such and stays at the model's. The
    /// worker keeps the model's frames (what an export at the model's size reuses) and only
    /// marks the segment as sent at the viewer's size; the frames go to the editor as RGBA. A
    /// newer job stops the drawing (it is drawn again afterwards).
    pub(super) fn render_view(&mut self, spec: SegmentSpec) {
        let Some(view) = self.wanted.as_ref().and_then(|w| w.view) else { return };
        let backend = active(self.gpu.as_ref(), self.use_gpu);
        let Some(session) = self.session.as_mut() else { return };
        let size = (view.1 as usize, view.0 as usize);
        let (jobs, stop) = (&self.jobs, &self.stop);
        let mut newer = None;
        let mut go_on = || {
            if newer.is_none() {
                newer = jobs.try_recv().ok();
            }
            newer.is_none() && !stop.is_cancelled()
        };
        let lambda = self.wanted.as_ref().map_or(0.0, |w| w.synthesis.lambda);
        match draw_at_view(session, &spec, (view, lambda), backend, &mut go_on) {
            Ok(Some((frames, keys, travel))) => {
                let route = session.cache.get(&spec.key).and_then(|r| r.route.clone());
                if let Some(r) = session.cache.get_mut(&spec.key) {
                    r.size = Some(size);
                }
                self.emit(Event::ViewKeys { size: view, keys: Arc::new(keys) });
                self.emit(Event::Segment { key: spec.key, frames: Arc::new(frames), lambda, gpu_views: Vec::new(), route, travel });
            }
            Ok(None) => {}
            Err(error) => {
                // What the size refuses is said as the rule's words, anything else as itself.
                let why = match &error {
                    JobError::Path(e) => match e.as_ref() {
                        crate::path::PathError::Unsized(why) => why.to_string(),
                        _ => error.to_string(),
                    },
                    _ => error.to_string(),
                };
                if let Some(r) = session.cache.get_mut(&spec.key) {
                    r.view_refused = Some((size, why.clone()));
                }
                self.emit(Event::ViewRefused { key: spec.key, why });
            }
        }
        if let Some(job) = newer {
            self.deferred = Some(job);
        }
    }
}

/// The in-betweens of `spec` at `view` (`(width, height)`) and λ, its keys and footage nodes
/// cut from the source at that size (kept in the session, at most [`VIEW_FRAMES`]); `Ok(None)`
/// when `go_on` said stop.
///
/// # Errors
/// Why the segment cannot be drawn at that size, or why drawing it failed.
fn draw_at_view(
    session: &mut Session,
    spec: &SegmentSpec,
    (view, lambda): ((u32, u32), f32),
    backend: &Backend,
    go_on: &mut dyn FnMut() -> bool,
) -> Result<Option<Drawn>, JobError> {
    let planned = session.planned(&spec.key)?;
    let warp = spec.key.warp.unwrap_or_default();
    if let Some(why) = sized::unsized_reason((spec.key.method, spec.key.structure()), &warp, &planned.plan, true, session.model.as_deref())
    {
        return Err(crate::path::PathError::Unsized(why).into());
    }
    if session.view_frames.as_ref().is_none_or(|(s, _)| *s != view) {
        session.view_frames = Some((view, HashMap::new()));
    }
    let (from, to) = (spec.key.from.frame, spec.key.to.frame);
    let shown = |n| session.shown(n);
    let source = session.source(&shown);
    let mut numbers = vec![from, to];
    numbers.extend(source.nodes([&planned.plan]));
    let have = session.view_frames.as_ref().map(|(_, m)| m);
    let missing: Vec<u32> = numbers.iter().copied().filter(|n| have.is_none_or(|m| !m.contains_key(n))).collect();
    let decoded = match source.keys_until(&missing, view, go_on) {
        Ok(decoded) => decoded,
        Err(crate::video::VideoError::Cancelled) => return Ok(None),
        Err(e) => return Err(JobError::Video { path: source.video.to_path_buf(), source: Arc::new(e) }),
    };
    if let Some((_, frames)) = session.view_frames.as_mut() {
        if frames.len() + decoded.len() > VIEW_FRAMES {
            frames.retain(|n, _| numbers.contains(n));
        }
        frames.extend(decoded);
    }
    let size = (view.1 as usize, view.0 as usize);
    let cut = |session: &Session, n: u32| {
        let full = session.view_frames.as_ref().and_then(|(_, m)| m.get(&n));
        full.cloned().ok_or_else(|| JobError::from(crate::path::PathError::NotReadAtSize(n)))
    };
    // The keys as they show at that size: a posed key posed there (by its pose's field).
    let (cut_a, cut_b) = (cut(session, from)?, cut(session, to)?);
    let key_a = session.key_at_size(spec.key.from, &cut_a, size)?;
    let key_b = session.key_at_size(spec.key.to, &cut_b, size)?;
    let shown = |n| session.shown(n);
    let source = session.source(&shown);
    let full = session.view_frames.as_ref().map(|(_, m)| m).ok_or(JobError::from(crate::path::PathError::NotReadAtSize(from)))?;
    let how = session.how(&spec.key, lambda, backend);
    let d = path::Drawer { model: session.model.as_deref(), res: session.res(), how: &how };
    let at = path::At::Size(sized::FromSource { source: &source, size, full, keys: (&key_a, &key_b) });
    let mut frames = Vec::with_capacity(spec.key.inbetweens as usize);
    let mut travels = Vec::new();
    let done = path::segment(&d, (&planned.a, &planned.b), &planned.plan, at, &mut |f| {
        frames.push(Rgba::from_planar_sized(f.pixels.data(), size));
        travels.extend(f.travel);
        go_on()
    })
    .map_err(super::session::drawing_error)?;
    // The source frames at that size, for the viewer's keys (a posed key's picture stays the
    // solved pose's, which the pose tool shows).
    let keys = [(spec.key.from, &cut_a), (spec.key.to, &cut_b)]
        .into_iter()
        .filter(|(r, _)| r.pose == 0)
        .map(|(r, k)| (r.frame, Rgba::from_rgb(&k.pixels, size.1, size.0)))
        .collect();
    let travel = super::session::mean_travel(&travels);
    Ok(done.then_some((frames, keys, travel)))
}
