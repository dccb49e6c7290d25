//! Which segment the worker computes next, and the λ re-blend: a segment whose λ alone changed
//! is re-blended from its kept spectra, the visible frame first (its own event), yielding to a
//! newer request between frames so a moving slider never queues up stale work.

use std::sync::Arc;

use super::{active, session, Event, State, Task};
use crate::gpu::BlendFrame;
use crate::pixels::Rgba;
use crate::project::segments::SegmentSpec;

impl State {
    /// A wanted pose key not solved yet (solved before any segment: segments need it).
    pub(super) fn unsolved_pose(&self) -> Option<crate::project::KeyRef> {
        self.session.as_ref()?.unsolved_pose()
    }

    /// Solves the next wanted pose and sends its frame (or why it failed).
    pub(super) fn pose_next(&mut self) {
        let Some(session) = self.session.as_mut() else { return };
        let Some(key) = session.unsolved_pose() else { return };
        let res = session.res();
        let event = match session.posed_key(key) {
            Ok((k, error_px)) => Event::Posed { key, frame: Rgba::from_rgb(&k.pixels, res, res), error_px },
            Err(error) => Event::PoseFailed { key, error },
        };
        self.emit(event);
    }

    /// The next wanted segment that is missing or blended at another λ: nearest the focus first.
    pub(super) fn pending(&self) -> Option<SegmentSpec> {
        let wanted = self.wanted.as_ref()?;
        let session = self.session.as_ref()?;
        wanted
            .specs
            .iter()
            .filter(|s| s.key.inbetweens > 0)
            .filter(|s| match session.cache.get(&s.key) {
                None => true,
                Some(r) => !r.blends.is_empty() && r.lambda != wanted.synthesis.lambda,
            })
            .min_by_key(|s| s.distance(wanted.focus))
            .copied()
    }

    /// Computes (or re-blends) the next pending segment.
    pub(super) fn render_next(&mut self) {
        let Some(spec) = self.pending() else { return };
        let Some(wanted) = self.wanted.clone() else { return };
        let backend = active(self.gpu.as_ref(), self.use_gpu);
        let Some(session) = self.session.as_mut() else { return };
        let res = session.res();
        let key = spec.key;
        let lambda = wanted.synthesis.lambda;
        if let Some(cached) = session.cache.get_mut(&key) {
            // Only λ changed: re-blend, the visible frame first.
            let first = if spec.contains(wanted.focus) { (wanted.focus - spec.start_time - 1) as usize } else { 0 };
            let order = std::iter::once(first).chain((0..cached.blends.len()).filter(|&i| i != first));
            let mut frames = vec![Vec::new(); cached.blends.len()];
            for i in order {
                match backend.reblend(&cached.blends[i], lambda) {
                    Ok(f) => frames[i] = f,
                    Err(e) => {
                        let _ = self.events.send(Event::RenderFailed { key, error: e.into() });
                        (self.repaint)();
                        return;
                    }
                }
                if i == first {
                    let _ = self.events.send(Event::Reblended { key, index: i, frame: Rgba::from_planar(&frames[i], res), lambda });
                    (self.repaint)();
                }
                // A newer request (λ still moving) goes first; this segment is re-blended again
                // afterwards because its λ stays the old one.
                if let Ok(job) = self.jobs.try_recv() {
                    self.deferred = Some(job);
                    return;
                }
            }
            cached.frames = frames;
            cached.lambda = lambda;
            // What the viewer showed at its size was blended at the old λ: drawn again there.
            cached.size = None;
            let images = Arc::new(cached.frames.iter().map(|f| Rgba::from_planar(f, res)).collect());
            let gpu_views = gpu_views(&cached.blends);
            let (route, travel) = (cached.route.clone(), cached.travel);
            self.emit(Event::Segment { key, frames: images, lambda, gpu_views, route, travel });
            return;
        }
        let message = "computing in-betweens".into();
        self.emit(Event::Progress { task: Task::Render, done: 0, total: u64::from(key.inbetweens), message });
        let Some(session) = self.session.as_mut() else { return };
        match session.render(&key, &wanted.synthesis, backend, &self.stop) {
            Ok(result) => {
                let images = Arc::new(result.frames.iter().map(|f| Rgba::from_planar(f, res)).collect());
                let lambda = result.lambda;
                let gpu_views = gpu_views(&result.blends);
                let (route, travel) = (result.route.clone(), result.travel);
                session.cache.insert(key, result);
                self.emit(Event::Segment { key, frames: images, lambda, gpu_views, route, travel });
            }
            Err(super::JobError::Cancelled) => {}
            Err(error) => {
                // Remember the failure so it is not retried in a loop.
                session.cache.insert(key, session::SegmentResult { lambda, ..session::SegmentResult::default() });
                self.emit(Event::RenderFailed { key, error });
            }
        }
    }
}

/// The textures of blends that live on the GPU (all or none).
fn gpu_views(blends: &[BlendFrame]) -> Vec<wgpu::TextureView> {
    let views: Vec<wgpu::TextureView> = blends
        .iter()
        .filter_map(|b| match b {
            BlendFrame::Gpu(g) => Some(g.texture_view().clone()),
            BlendFrame::Cpu { .. } => None,
        })
        .collect();
    if views.len() == blends.len() {
        views
    } else {
        Vec::new()
    }
}
