//! Export of an animation: every frame from the first key to the last, one segment per
//! [`State::export_step`] (between the previews), each frame written as a PNG as soon as it is
//! drawn (atomically), so an export never holds the animation in memory, whatever its size.
//! At the model's size cached segments are reused; at the source's size (the default) or
//! another of the crop's shape the keys and the footage's frames are cut from the source at
//! that size and the segments drawn there ([`crate::path::sized`]). Optionally a GIF and an
//! MP4 ([`crate::video::write_mp4`]) follow, read back from the PNGs one by one on a thread of
//! their own. On an error or a cancel everything written is removed again, so a folder never
//! holds half an export.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::session::{Planned, Session};
use super::{active, Cancel, Event, ExportJob, JobError, State, Task};
use crate::keys::Key;
use crate::path::sized::{self, OutputSize};
use crate::pixels::{self, planar, PixelsError, SequenceNames};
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

/// Where an export's frames go as they are drawn: numbered PNGs, each written atomically into
/// a hidden staging folder inside the export's folder, moved into place only when the whole
/// export (its GIF and MP4 too) is written. A failed or cancelled export, or one cut off by
/// closing, removes its staging folder and leaves an earlier export of the same names whole.
pub struct Sink {
    folder: PathBuf,
    staging: PathBuf,
    names: SequenceNames,
    /// `(height, width)` of every frame.
    size: (usize, usize),
    /// The PNGs written so far, in the staging folder.
    pub written: Vec<PathBuf>,
    /// The export's folder did not exist before this export made it.
    made_folder: bool,
}

impl Sink {
    pub fn new(folder: &Path, settings: &ExportSettings, size: (usize, usize)) -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let staging = folder.join(format!(".chad-export-{}-{n}", std::process::id()));
        Self { folder: folder.to_path_buf(), staging, names: names(settings), size, written: Vec::new(), made_folder: false }
    }

    /// Writes the next frame (planar f32 of the sink's size).
    ///
    /// # Errors
    /// The folder cannot be made or the file written.
    pub fn emit(&mut self, frame: &[f32]) -> Result<(), JobError> {
        if self.written.is_empty() {
            self.made_folder |= !self.folder.exists();
            std::fs::create_dir_all(&self.staging).map_err(|source| PixelsError::Folder { path: self.folder.clone(), source })?;
        }
        let path = self.staging.join(self.names.name(self.written.len()));
        let bytes = pixels::planar_png_sized(frame, self.size)?;
        crate::fs::write_atomic(&path, &bytes)?;
        self.written.push(path);
        Ok(())
    }

    /// Removes everything written (the export failed or was cancelled).
    pub fn abandon(&mut self) {
        crate::fs::remove_all(&self.written);
        self.written.clear();
        let _ = std::fs::remove_dir_all(&self.staging);
        if self.made_folder {
            // Only when empty: a folder this export made holds nothing else of its own.
            let _ = std::fs::remove_dir(&self.folder);
        }
    }

    /// Moves the staged files into the export's folder: their paths there.
    fn publish(&mut self) -> Result<Vec<PathBuf>, JobError> {
        let mut out = Vec::with_capacity(self.written.len());
        for staged in &self.written {
            let name = staged.file_name().map(std::path::Path::new).unwrap_or(staged);
            let to = self.folder.join(name);
            std::fs::rename(staged, &to).map_err(|e| crate::fs::FsError::new(&to, e))?;
            out.push(to);
        }
        self.written.clear();
        self.made_folder = false;
        let _ = std::fs::remove_dir_all(&self.staging);
        Ok(out)
    }
}

impl Drop for Sink {
    /// A sink dropped before its export was published (the worker closed) leaves nothing.
    fn drop(&mut self) {
        self.abandon();
    }
}

/// Writes the GIF and the MP4 an export asks for beside its PNGs (`<prefix>.gif` / `.mp4`),
/// each read back from the staged PNGs one frame at a time, then moves every file into the
/// export's folder; returns them. On a failure or a cancel nothing of the export is left.
///
/// # Errors
/// The encoders' failures, a cancel.
pub fn finish(mut sink: Sink, settings: &ExportSettings, fps: f32, cancel: &Cancel) -> Result<Vec<PathBuf>, JobError> {
    let pngs = sink.written.clone();
    let beside = |ext: &str| sink.staging.join(format!("{}.{ext}", settings.prefix.trim_end_matches(['_', '-', '.'])));
    let (h, w) = sink.size;
    let read = |p: &PathBuf| image::open(p).map_err(|e| JobError::Gif(Arc::new(e)));
    let mut result = Ok(());
    if settings.gif && !cancel.is_cancelled() {
        let path = beside("gif");
        result = encode_gif(&pngs, fps, &read, cancel).and_then(|bytes| Ok(crate::fs::write_atomic(&path, &bytes)?));
        if result.is_ok() {
            sink.written.push(path);
        }
    }
    if result.is_ok() && settings.mp4 {
        let path = beside("mp4");
        // A PNG that cannot be read back stops the MP4 and fails the export (no frame is lost
        // silently).
        let unread = std::cell::RefCell::new(None);
        let rgb = pngs.iter().map_while(|p| match read(p) {
            Ok(i) => Some(i.to_rgb8().into_raw()),
            Err(e) => {
                *unread.borrow_mut() = Some(e);
                None
            }
        });
        let program = crate::video::ffmpeg_program();
        result = crate::video::write_mp4(&program, rgb, (w, h), fps, &path, &|| !cancel.is_cancelled()).map_err(JobError::from);
        if let Some(e) = unread.into_inner() {
            crate::fs::remove_all(std::slice::from_ref(&path));
            result = Err(e);
        }
        if result.is_ok() {
            sink.written.push(path);
        }
    }
    if cancel.is_cancelled() {
        result = Err(JobError::Cancelled);
    }
    result.and_then(|()| sink.publish())
}

fn encode_gif(
    pngs: &[PathBuf],
    fps: f32,
    read: &dyn Fn(&PathBuf) -> Result<image::DynamicImage, JobError>,
    cancel: &Cancel,
) -> Result<Vec<u8>, JobError> {
    let gif = |e| JobError::Gif(Arc::new(e));
    let mut bytes = Vec::new();
    {
        let mut enc = image::codecs::gif::GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(image::codecs::gif::Repeat::Infinite).map_err(gif)?;
        let delay = image::Delay::from_numer_denom_ms(1000, fps.max(0.1).round() as u32);
        for p in pngs {
            if cancel.is_cancelled() {
                return Err(JobError::Cancelled);
            }
            enc.encode_frame(image::Frame::from_parts(read(p)?.to_rgba8(), 0, 0, delay)).map_err(gif)?;
        }
    }
    Ok(bytes)
}

/// An export at the output size, once planned: the segments' plans and every full-size
/// picture they need (by source frame number).
struct AtSize {
    planned: Vec<Planned>,
    full: HashMap<u32, Key>,
}

/// An export under way: where its frames go and the next segment to add.
pub struct ExportRun {
    job: ExportJob,
    /// Open once the first key is written.
    sink: Option<Sink>,
    /// The index in `job.specs` of the next segment.
    next: usize,
    /// Planned at the first step of an export at another size than the model's.
    at_size: Option<AtSize>,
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
        self.sink.as_ref().map_or(0, |s| s.written.len() as u64)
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
                    let full = |r: crate::project::KeyRef| at.full.get(&r.frame).ok_or(JobError::NotLoaded);
                    let (fa, fb) = (full(spec.key.from)?, full(spec.key.to)?);
                    let shown = |n| session.shown(n);
                    let source = session.source(&shown);
                    let warp = spec.key.warp.unwrap_or_default();
                    let params = run.job.synthesis.detail();
                    let detail = (spec.key.method == crate::inbetween::Method::Detail).then_some(&params);
                    let drawing = sized::Drawing {
                        source: &source,
                        res: session.res(),
                        size: sink.size,
                        warp: &warp,
                        backend,
                        full: &at.full,
                        detail,
                    };
                    let mut failed = None;
                    let cancel = &run.job.cancel;
                    let done = sized::draw(&drawing, (&planned.a, &planned.b), (fa, fb), &planned.plan, &mut |f| match sink.emit(&f) {
                        Ok(()) => !cancel.is_cancelled(),
                        Err(e) => {
                            failed = Some(e);
                            false
                        }
                    })
                    .map_err(|e| JobError::Path(Arc::new(e)))?;
                    if let Some(e) = failed {
                        return Err(e);
                    }
                    if !done {
                        return Err(JobError::Cancelled);
                    }
                    sink.emit(&pixels::planar_sized(&fb.pixels, sink.size).into_vec())?;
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
                        sink.emit(f)?;
                    }
                    sink.emit(&planar(&session.key(spec.key.to)?.pixels, res))?;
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

/// The first step of an export: at another size than the model's, every segment planned and
/// checked (what cannot be drawn at that size is refused before anything is written) and the
/// full-size pictures cut from the source in one pass; then the sink opened and the first key
/// written.
fn first_step(session: &mut Session, run: &mut ExportRun) -> Result<(), JobError> {
    let job = &run.job;
    let size = job.settings.size;
    let res = session.res();
    let refused = |why: String| JobError::Unsized { size, why };
    let (w, h) = size.resolve(session.clip.crop_size(), res as u32).map_err(refused)?;
    let hw = (h as usize, w as usize);
    // The model's size is the model's frames (the crop resampled to them, as the source cut at
    // that size is), whatever the method.
    if size == OutputSize::Model || hw == (res, res) {
        run.sink = Some(Sink::new(&job.folder, &job.settings, (res, res)));
        let first = planar(&session.key(job.first)?.pixels, res);
        return run.sink.as_mut().map_or(Ok(()), |s| s.emit(&first));
    }
    if job.first.pose != 0 {
        return Err(refused("the first key is posed, and a posed key is drawn at the model's size only so far".into()));
    }
    let mut planned = Vec::with_capacity(job.specs.len());
    for (i, spec) in job.specs.iter().enumerate() {
        if spec.key.from.pose != 0 || spec.key.to.pose != 0 {
            return Err(refused(format!("segment {}: a posed key is drawn at the model's size only so far", i + 1)));
        }
        let p = session.plan(&spec.key)?;
        let warp = spec.key.warp.unwrap_or_default();
        let structure = job.synthesis.detail().structure;
        if let Some(why) = sized::unsized_reason(spec.key.method, structure, &warp, &p.plan, session.model.is_some()) {
            return Err(refused(format!("segment {}: {why}", i + 1)));
        }
        planned.push(p);
    }
    let shown = |n| session.shown(n);
    let source = session.source(&shown);
    let mut numbers: Vec<u32> = std::iter::once(job.first.frame).chain(job.specs.iter().map(|s| s.key.to.frame)).collect();
    numbers.extend(source.nodes(&planned.iter().map(|p| p.plan.clone()).collect::<Vec<_>>()));
    let video = |e| JobError::Video { path: source.video.to_path_buf(), source: Arc::new(e) };
    let full = source.keys(&numbers, (w, h)).map_err(video)?;
    let mut sink = Sink::new(&job.folder, &job.settings, hw);
    let first = full.get(&job.first.frame).ok_or(JobError::NotLoaded)?;
    sink.emit(&pixels::planar_sized(&first.pixels, hw).into_vec())?;
    run.sink = Some(sink);
    run.at_size = Some(AtSize { planned, full });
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

    /// Frames are written as they come, in the sink's size, into a staging folder; a cancel
    /// before the GIF leaves nothing (an earlier export of the same names stays whole), and a
    /// finished export has its PNGs and GIF, of that size, in the folder and nothing else.
    #[test]
    fn a_sink_writes_as_it_goes_and_a_cancel_leaves_no_files() {
        let dir = tempfile::tempdir().unwrap();
        let (h, w) = (4, 6);
        let frame = vec![0.5f32; 3 * h * w];
        let s = ExportSettings { gif: true, ..ExportSettings::default() };
        let earlier = dir.path().join("frame_0001.png");
        std::fs::write(&earlier, b"an earlier export").unwrap();
        let mut sink = Sink::new(dir.path(), &s, (h, w));
        for i in 0..3 {
            sink.emit(&frame).unwrap();
            assert_eq!(sink.written.len(), i + 1);
            assert!(sink.written[i].exists());
        }
        let cancel = Cancel::default();
        cancel.cancel();
        assert!(matches!(finish(sink, &s, 25.0, &cancel), Err(JobError::Cancelled)));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "only the earlier file is left");
        assert_eq!(std::fs::read(&earlier).unwrap(), b"an earlier export");
        let mut sink = Sink::new(dir.path(), &s, (h, w));
        (0..2).for_each(|_| sink.emit(&frame).unwrap());
        drop(sink);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "a dropped sink leaves nothing");
        let mut sink = Sink::new(dir.path(), &s, (h, w));
        (0..5).for_each(|_| sink.emit(&frame).unwrap());
        let files = finish(sink, &s, 25.0, &Cancel::default()).unwrap();
        assert_eq!(files.len(), 6);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 6, "no staging folder is left");
        assert!(files[5].ends_with("frame.gif") && files.iter().all(|f| f.parent() == Some(dir.path())));
        // A folder the export made is removed with it.
        let new = dir.path().join("new");
        let mut sink = Sink::new(&new, &s, (h, w));
        sink.emit(&frame).unwrap();
        assert!(new.exists());
        drop(sink);
        assert!(!new.exists());
        let img = image::open(&files[0]).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height(), img.get_pixel(1, 1)[0]), (6, 4, 128));
        let gif = image::open(&files[5]).unwrap();
        assert_eq!((gif.width(), gif.height()), (6, 4));
    }
}
