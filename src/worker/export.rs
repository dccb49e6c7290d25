//! Export of an animation: every frame from the first key to the last (cached segments reused,
//! missing ones rendered), written as a PNG sequence through [`crate::pixels::write_sequence`]
//! (each file atomic) and optionally a GIF and an MP4 ([`crate::video::write_mp4`]). On an error or a cancel everything written is
//! removed again, so a folder never holds half an export.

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
        let result = crate::video::write_mp4(rgb, res, fps, &path, &|| !cancel.is_cancelled()).map_err(JobError::from);
        also(path, result)?;
    }
    Ok(written)
}

impl State {
    /// Renders whatever the export needs that is not cached, then writes the files.
    pub(super) fn export(&mut self, job: &ExportJob) -> Result<Vec<PathBuf>, JobError> {
        let backend = active(self.gpu.as_ref(), self.use_gpu);
        let session = self.session.as_mut().ok_or(JobError::NotLoaded)?;
        session.set_poses(&job.poses);
        let res = session.model.meta.res();
        let lambda = job.synthesis.lambda;
        let mut frames: Vec<Vec<f32>> = Vec::new();
        let total = job.specs.iter().map(|s| u64::from(s.key.inbetweens) + 1).sum::<u64>() + 1;
        frames.push(planar(&session.key(job.first)?.pixels, res));
        for spec in &job.specs {
            if job.cancel.is_cancelled() {
                return Err(JobError::Cancelled);
            }
            let cached = session.cache.get(&spec.key);
            let fresh =
                cached.is_none_or(|r| r.frames.len() != spec.key.inbetweens as usize || (!r.blends.is_empty() && r.lambda != lambda));
            if fresh {
                let r = session.render(&spec.key, &job.synthesis, backend, &job.cancel)?;
                session.cache.insert(spec.key, r);
            }
            if let Some(r) = session.cache.get(&spec.key) {
                frames.extend(r.frames.iter().cloned());
            }
            frames.push(planar(&session.key(spec.key.to)?.pixels, res));
            let message = "rendering".into();
            let _ = self.events.send(Event::Progress { task: Task::Export, done: frames.len() as u64, total: total * 2, message });
            (self.repaint)();
        }
        let events = self.events.clone();
        let repaint = self.repaint.clone();
        write_sequence(&frames, res, &job.folder, &job.settings, job.fps, &job.cancel, &mut |done| {
            let message = "writing files".into();
            let _ = events.send(Event::Progress { task: Task::Export, done: total + done as u64, total: total * 2, message });
            repaint();
        })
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
