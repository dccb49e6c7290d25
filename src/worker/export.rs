//! Export of an animation: every frame from the first key to the last (cached segments reused,
//! missing ones rendered one per [`State::export_step`], between the previews), written on a
//! thread of its own as a PNG sequence through [`crate::pixels::write_sequence`] (each file
//! atomic) and optionally a GIF and an MP4 ([`crate::video::write_mp4`]). On an error or a
//! cancel everything written is removed again, so a folder never holds half an export.

use std::path::{Path, PathBuf};

use std::sync::Arc;

use super::{active, Cancel, Event, ExportJob, JobError, State, Task};
use crate::pixels::{self, planar, Rgba, SequenceNames};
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

fn encode_gif(frames: &[Vec<f32>], res: usize, fps: f32) -> Result<Vec<u8>, JobError> {
    let gif = |e| JobError::Gif(Arc::new(e));
    let mut bytes = Vec::new();
    {
        let mut enc = image::codecs::gif::GifEncoder::new_with_speed(&mut bytes, 10);
        enc.set_repeat(image::codecs::gif::Repeat::Infinite).map_err(gif)?;
        let delay = image::Delay::from_numer_denom_ms(1000, fps.max(0.1).round() as u32);
        for f in frames {
            let img = Rgba::from_planar(f, res).to_image();
            enc.encode_frame(image::Frame::from_parts(img, 0, 0, delay)).map_err(gif)?;
        }
    }
    Ok(bytes)
}

/// Writes `frames` (planar f32) into `folder`. On error or cancel, the files written so far are
/// removed again. `progress(files_done)`.
pub fn write_sequence(
    frames: &[Vec<f32>],
    res: usize,
    folder: &Path,
    settings: &ExportSettings,
    fps: f32,
    cancel: &Cancel,
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<PathBuf>, JobError> {
    let mut written = pixels::write_sequence(folder, &names(settings), frames, res, &mut |done| {
        progress(done);
        !cancel.is_cancelled()
    })?;
    // The GIF and the MP4 sit beside the PNGs as `<prefix>.gif` / `.mp4`; a failure removes
    // everything this export wrote.
    let beside = |ext: &str| folder.join(format!("{}.{ext}", settings.prefix.trim_end_matches(['_', '-', '.'])));
    let mut also = |path: PathBuf, result: Result<(), JobError>| match result {
        Ok(()) => {
            written.push(path);
            Ok(())
        }
        Err(e) => {
            crate::fs::remove_all(&written);
            Err(e)
        }
    };
    if settings.gif {
        let path = beside("gif");
        let result = encode_gif(frames, res, fps).and_then(|bytes| Ok(crate::fs::write_atomic(&path, &bytes)?));
        also(path, result)?;
    }
    if settings.mp4 {
        let path = beside("mp4");
        let rgb = frames.iter().map(|f| pixels::to_image(f, res).into_raw());
        let program = crate::video::ffmpeg_program();
        let result = crate::video::write_mp4(&program, rgb, res, fps, &path, &|| !cancel.is_cancelled()).map_err(JobError::from);
        also(path, result)?;
    }
    Ok(written)
}

/// An export under way: the frames gathered so far and the next segment to add.
pub struct ExportRun {
    job: ExportJob,
    frames: Vec<Vec<f32>>,
    /// The index in `job.specs` of the next segment.
    next: usize,
    res: usize,
}

impl ExportRun {
    pub(super) fn new(job: ExportJob) -> Self {
        Self { job, frames: Vec::new(), next: 0, res: 0 }
    }

    /// Progress steps: the first key, each segment (in-betweens and its last key), then as
    /// many for writing the files.
    fn total(&self) -> u64 {
        self.job.specs.iter().map(|s| u64::from(s.key.inbetweens) + 1).sum::<u64>() + 1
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
    /// One unit of the first export under way: its first key, or its next segment (reused
    /// from the cache or rendered); once it has every frame, its files are written on a
    /// `chad-export` thread while the worker goes back to previews.
    pub(super) fn export_step(&mut self) {
        let Some(mut run) = self.exports.pop_front() else { return };
        match self.advance(&mut run) {
            Ok(true) => self.exports.push_front(run),
            Ok(false) => self.write_files(run),
            Err(e) => self.emit(outcome(&run.job, Err(e))),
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
        for run in std::mem::take(&mut self.exports) {
            self.emit(outcome(&run.job, Err(error.clone())));
        }
    }

    /// Adds the next frames of `run`; whether there are more to add.
    fn advance(&mut self, run: &mut ExportRun) -> Result<bool, JobError> {
        if run.job.cancel.is_cancelled() {
            return Err(JobError::Cancelled);
        }
        let backend = active(self.gpu.as_ref(), self.use_gpu);
        let session = self.session.as_mut().ok_or(JobError::NotLoaded)?;
        // Beside the preview's posed keys, which may differ once the document is edited.
        session.add_poses(&run.job.poses);
        run.res = session.res();
        let job = &run.job;
        if run.frames.is_empty() {
            run.frames.push(planar(&session.key(job.first)?.pixels, run.res));
        } else if let Some(spec) = job.specs.get(run.next) {
            let lambda = job.synthesis.lambda;
            let cached = session.cache.get(&spec.key);
            let fresh =
                cached.is_none_or(|r| r.frames.len() != spec.key.inbetweens as usize || (!r.blends.is_empty() && r.lambda != lambda));
            if fresh {
                let r = session.render(&spec.key, &job.synthesis, backend, &job.cancel)?;
                session.cache.insert(spec.key, r);
            }
            if let Some(r) = session.cache.get(&spec.key) {
                run.frames.extend(r.frames.iter().cloned());
            }
            run.frames.push(planar(&session.key(spec.key.to)?.pixels, run.res));
            run.next += 1;
        }
        let message = "rendering".into();
        self.emit(Event::Progress { task: Task::Export, done: run.frames.len() as u64, total: run.total() * 2, message });
        Ok(run.next < run.job.specs.len())
    }

    /// Writes the files of a rendered export on a thread of its own.
    fn write_files(&mut self, run: ExportRun) {
        let (events, repaint) = (self.events.clone(), self.repaint.clone());
        let spawned = std::thread::Builder::new().name("chad-export".into()).spawn(move || {
            let total = run.total();
            let job = &run.job;
            let result = write_sequence(&run.frames, run.res, &job.folder, &job.settings, job.fps, &job.cancel, &mut |done| {
                let message = "writing files".into();
                let _ = events.send(Event::Progress { task: Task::Export, done: total + done as u64, total: total * 2, message });
                repaint();
            });
            let _ = events.send(outcome(job, result));
            repaint();
        });
        if let Err(e) = spawned {
            self.emit(Event::ExportFailed(JobError::Thread(Arc::new(e))));
        }
    }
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

    #[test]
    fn a_cancelled_export_leaves_no_files() {
        let dir = tempfile::tempdir().unwrap();
        let frames = vec![vec![0.5f32; 3 * 4 * 4]; 5];
        let cancel = Cancel::default();
        let mut seen = 0;
        let err = write_sequence(&frames, 4, dir.path(), &ExportSettings::default(), 25.0, &cancel, &mut |n| {
            seen = n;
            if n == 3 {
                cancel.cancel();
            }
        })
        .unwrap_err();
        assert!(matches!(err, JobError::Cancelled), "{err}");
        assert_eq!(seen, 3);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let s = ExportSettings { gif: true, ..ExportSettings::default() };
        let files = write_sequence(&frames, 4, dir.path(), &s, 25.0, &Cancel::default(), &mut |_| {}).unwrap();
        assert_eq!(files.len(), 6);
        assert!(files[5].ends_with("frame.gif"));
        let img = image::open(&files[0]).unwrap().to_rgb8();
        assert_eq!((img.width(), img.get_pixel(1, 1)[0]), (4, 128));
    }
}
