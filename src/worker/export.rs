//! Export of an animation: every frame from the first key to the last, one segment per
//! `State::export_step` (between the previews), each frame written as a PNG as soon as it is
//! drawn (atomically), so an export never holds the animation in memory, whatever its size.
//! At the model's size cached segments are reused; at the source's size (the default) or
//! another of the crop's shape the keys and the footage's frames are cut from the source at
//! that size and the segments drawn there ([`crate::path::sized`]). Optionally a GIF and an
//! MP4 ([`crate::video::write_mp4`]) follow, read back from the PNGs one by one on a thread of
//! their own. On an error or a cancel everything written is removed again, so a folder never
//! holds half an export.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use super::session::{Planned, Session};
pub use super::sink::{finish, Sink};
use super::types::SizeRefusal;
use super::{active, Event, ExportJob, JobError, State, Task};
use crate::image_buf::PlanarRef;
use crate::keys::Key;
use crate::path;
use crate::path::sized::{self, OutputSize};
use crate::pixels::{self, planar, SequenceNames};
use crate::project::ExportSettings;

/// The naming rule of an export: `<prefix><number>.png` from `start_index`, zero padded to
/// `padding` digits.
pub fn names(settings: &ExportSettings) -> SequenceNames {
    SequenceNames { prefix: settings.prefix.clone(), padding: settings.padding, start: u64::from(settings.start_index) }
}

/// The file names an export of `count` frames writes.
pub fn file_names(settings: &ExportSettings, count: usize) -> Vec<String> {
    names(settings).names(count)
}

/// An export at the output size, once planned: the segments' plans and every full-size
/// picture they need (by source frame number).
struct SizedExport {
    planned: Vec<Arc<Planned>>,
    /// The source frames at the output size, by number (keys and the footage's nodes).
    full: HashMap<u32, Key>,
    /// Every key as it shows at the output size (a posed key posed there).
    keys: HashMap<crate::project::KeyRef, Key>,
}

/// An export under way: where its frames go and the next segment to add.
pub struct ExportRun {
    job: ExportJob,
    /// Open once the first key is written.
    sink: Option<Sink>,
    /// The index in `job.specs` of the next segment.
    next: usize,
    /// Planned at the first step of an export at another size than the model's.
    at_size: Option<SizedExport>,
}

impl ExportRun {
    pub(super) fn new(job: ExportJob) -> Self {
        Self { job, sink: None, next: 0, at_size: None }
    }

    /// The frames it writes: the first key, then each segment's in-betweens and its last key.
    fn total(&self) -> u64 {
        self.job.specs.iter().map(|s| u64::from(s.key.inbetweens) + 1).sum::<u64>() + 1
    }

    fn written(&self) -> u64 {
        self.sink.as_ref().map_or(0, |s| s.frames() as u64)
    }
}

/// The event that ends an export.
fn outcome(job: &ExportJob, result: Result<Vec<PathBuf>, JobError>) -> Event {
    match result {
        Ok(files) => Event::Exported { files },
        Err(JobError::Cancelled) => Event::Cancelled(Task::Export),
        Err(_) if job.cancel.is_cancelled() => Event::Cancelled(Task::Export),
        Err(e) => Event::ExportFailed(e),
    }
}

impl State {
    /// One unit of the first export under way: its first key, or its next segment; once every
    /// frame is written, the GIF and MP4 are written on a `chad-export` thread while the worker
    /// goes back to previews.
    pub(super) fn export_step(&mut self) {
        let Some(mut run) = self.exports.pop_front() else { return };
        match self.advance(&mut run) {
            Ok(true) => self.exports.push_front(run),
            Ok(false) => self.write_files(run),
            Err(e) => {
                if let Some(sink) = run.sink.as_mut() {
                    sink.abandon();
                }
                self.emit(outcome(&run.job, Err(e)));
            }
        }
        if self.exports.is_empty() {
            match self.checkpoint.take() {
                Some((Some(model), clip)) => self.use_checkpoint(model, clip),
                Some((None, clip)) => self.use_decoded(clip),
                None => {}
            }
        }
    }

    /// Ends every export under way with `error` (another project was opened; a checkpoint
    /// held back for them is dropped with them: the next one comes in its stead).
    pub(super) fn end_exports(&mut self, error: &JobError) {
        self.checkpoint = None;
        for mut run in std::mem::take(&mut self.exports) {
            if let Some(sink) = run.sink.as_mut() {
                sink.abandon();
            }
            self.emit(outcome(&run.job, Err(error.clone())));
        }
    }

    /// Writes the next frames of `run`; whether there are more to write.
    fn advance(&mut self, run: &mut ExportRun) -> Result<bool, JobError> {
        if run.job.cancel.is_cancelled() {
            return Err(JobError::Cancelled);
        }
        let backend = active(self.gpu.as_ref(), self.use_gpu);
        let session = self.session.as_mut().ok_or(JobError::NotLoaded)?;
        // Beside the preview's posed keys, which may differ once the document is edited.
        session.add_poses(&run.job.poses);
        if run.sink.is_none() {
            first_step(session, run)?;
        } else if let Some(spec) = run.job.specs.get(run.next) {
            let sink = run.sink.as_mut().ok_or(JobError::NotLoaded)?;
            match &run.at_size {
                Some(at) => {
                    let planned = &at.planned[run.next];
                    let full = |r: crate::project::KeyRef| at.keys.get(&r).ok_or_else(|| unread(r.frame));
                    let keys = (full(spec.key.from)?, full(spec.key.to)?);
                    let shown = |n| session.shown(n);
                    let source = session.source(&shown);
                    let how = session.how(&spec.key, run.job.synthesis.lambda, backend);
                    let d = path::Drawer { model: session.model.as_deref(), res: session.res(), how: &how };
                    let at = path::At::Size(sized::FromSource { source: &source, size: sink.size(), full: &at.full, keys });
                    let mut failed = None;
                    let cancel = &run.job.cancel;
                    let done = path::segment(&d, (&planned.a, &planned.b), &planned.plan, at, &mut |f| match sink.emit(f.pixels.view()) {
                        Ok(()) => !cancel.is_cancelled(),
                        Err(e) => {
                            failed = Some(e);
                            false
                        }
                    })
                    .map_err(super::session::drawing_error)?;
                    if let Some(e) = failed {
                        return Err(e);
                    }
                    if !done {
                        return Err(JobError::Cancelled);
                    }
                    sink.emit(pixels::planar_sized(&keys.1.pixels, sink.size()).view())?;
                }
                None => {
                    let res = session.res();
                    let lambda = run.job.synthesis.lambda;
                    let cached = session.cache.get(&spec.key);
                    let fresh = cached
                        .is_none_or(|r| r.frames.len() != spec.key.inbetweens as usize || (!r.blends.is_empty() && r.lambda != lambda));
                    if fresh {
                        let r = session.render(&spec.key, &run.job.synthesis, backend, &run.job.cancel)?;
                        session.cache.insert(spec.key, r);
                    }
                    for f in session.cache.get(&spec.key).map_or(&[] as &[Vec<f32>], |r| &r.frames[..]) {
                        sink.emit(PlanarRef::new(f, 3, res, res))?;
                    }
                    sink.emit(PlanarRef::new(&planar(&session.key(spec.key.to)?.pixels, res), 3, res, res))?;
                }
            }
            run.next += 1;
        }
        let message = "rendering".into();
        self.emit(Event::Progress { task: Task::Export, done: run.written(), total: run.total() + 1, message });
        Ok(run.next < run.job.specs.len())
    }

    /// Writes the GIF and MP4 of an export whose PNGs are written, on a thread of its own.
    fn write_files(&mut self, mut run: ExportRun) {
        let (events, repaint) = (self.events.clone(), self.repaint.clone());
        let Some(sink) = run.sink.take() else { return };
        let spawned = std::thread::Builder::new().name("chad-export".into()).spawn(move || {
            let job = &run.job;
            let (total, message) = (run.total(), "writing the GIF and MP4".into());
            if job.settings.gif || job.settings.mp4 {
                let _ = events.send(Event::Progress { task: Task::Export, done: total, total: total + 1, message });
                repaint();
            }
            let result = finish(sink, &job.settings, job.fps, &job.cancel);
            let _ = events.send(outcome(job, result));
            repaint();
        });
        if let Err(e) = spawned {
            self.emit(Event::ExportFailed(JobError::Thread(Arc::new(e))));
        }
    }
}

/// A key's frame that the one pass over the source did not bring at the output size.
fn unread(number: u32) -> JobError {
    JobError::Path(Arc::new(crate::path::PathError::NotReadAtSize(number)))
}

/// The first step of an export: at another size than the model's, every segment planned and
/// checked (what cannot be drawn at that size is refused before anything is written) and the
/// full-size pictures cut from the source in one pass; then the sink opened and the first key
/// written.
fn first_step(session: &mut Session, run: &mut ExportRun) -> Result<(), JobError> {
    let job = &run.job;
    let size = job.settings.size;
    let res = session.res();
    let refused = |why| JobError::Unsized { size, why };
    let (w, h) = size.resolve(session.clip.crop_size(), res as u32).map_err(|e| refused(SizeRefusal::Size(e)))?;
    let hw = (h as usize, w as usize);
    // The model's size is the model's frames (the crop resampled to them, as the source cut at
    // that size is), whatever the method.
    if size == OutputSize::Model || hw == (res, res) {
        run.sink = Some(Sink::new(&job.folder, &job.settings, (res, res)));
        let first = planar(&session.key(job.first)?.pixels, res);
        return run.sink.as_mut().map_or(Ok(()), |s| s.emit(PlanarRef::new(&first, 3, res, res)));
    }
    let mut planned = Vec::with_capacity(job.specs.len());
    for (i, spec) in job.specs.iter().enumerate() {
        let p = session.planned(&spec.key)?;
        let warp = spec.key.warp.unwrap_or_default();
        if let Some(why) = sized::unsized_reason((spec.key.method, spec.key.structure()), &warp, &p.plan, true, session.model.as_deref()) {
            return Err(refused(SizeRefusal::Segment { segment: i + 1, why }));
        }
        planned.push(p);
    }
    let shown = |n| session.shown(n);
    let source = session.source(&shown);
    let mut numbers: Vec<u32> = std::iter::once(job.first.frame).chain(job.specs.iter().map(|s| s.key.to.frame)).collect();
    numbers.extend(source.nodes(planned.iter().map(|p| &p.plan)));
    let video = |e| JobError::Video { path: source.video.to_path_buf(), source: Arc::new(e) };
    let full = source.keys(&numbers, (w, h)).map_err(video)?;
    // Every key at the output size, a posed one warped by its pose's field at that size.
    let mut keys = HashMap::new();
    for r in std::iter::once(job.first).chain(job.specs.iter().flat_map(|s| [s.key.from, s.key.to])) {
        if let std::collections::hash_map::Entry::Vacant(slot) = keys.entry(r) {
            let frame = full.get(&r.frame).ok_or_else(|| unread(r.frame))?;
            slot.insert(session.key_at_size(r, frame, hw)?);
        }
    }
    let mut sink = Sink::new(&job.folder, &job.settings, hw);
    let first = keys.get(&job.first).ok_or_else(|| unread(job.first.frame))?;
    sink.emit(pixels::planar_sized(&first.pixels, hw).view())?;
    run.sink = Some(sink);
    run.at_size = Some(SizedExport { planned, full, keys });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_prefix_padding_and_start() {
        let s = ExportSettings { prefix: "walk_".into(), padding: 3, start_index: 98, ..ExportSettings::default() };
        assert_eq!(file_names(&s, 4), vec!["walk_098.png", "walk_099.png", "walk_100.png", "walk_101.png"]);
        let s = ExportSettings { prefix: "f".into(), padding: 1, start_index: 9, ..ExportSettings::default() };
        assert_eq!(file_names(&s, 2), vec!["f9.png", "f10.png"]);
    }
}
