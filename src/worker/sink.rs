//! Where an export's frames go ([`Sink`]): staged PNGs, the GIF and the MP4 read back from
//! them, everything moved into the export's folder only when whole ([`finish`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::export::names;
use super::{Cancel, JobError};
use crate::image_buf::PlanarRef;
use crate::pixels;
use crate::project::ExportSettings;

/// Where an export's frames go as they are drawn: a [`pixels::PngSequence`], staged inside the
/// export's folder and moved into place only when the whole export (its GIF and MP4 too) is
/// written. A failed or cancelled export, or one cut off by closing, removes what it staged and
/// leaves an earlier export of the same names whole.
#[derive(Debug)]
pub struct Sink {
    seq: pixels::PngSequence,
}

impl Sink {
    pub fn new(folder: &Path, settings: &ExportSettings, size: (usize, usize)) -> Self {
        Self { seq: pixels::PngSequence::new(folder, names(settings), size) }
    }

    /// `(height, width)` of every frame.
    pub fn size(&self) -> (usize, usize) {
        self.seq.size()
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.seq.frames()
    }

    /// Writes the next frame (planar RGB f32 of the sink's size).
    ///
    /// # Errors
    /// A frame of another size, the folder cannot be made or the file written.
    pub fn emit(&mut self, frame: PlanarRef<'_>) -> Result<(), JobError> {
        Ok(self.seq.emit(frame)?)
    }

    /// Removes everything written (the export failed or was cancelled).
    pub fn abandon(&mut self) {
        self.seq.abandon();
    }
}

/// Writes the GIF and the MP4 an export asks for beside its PNGs (`<prefix>.gif` / `.mp4`),
/// each read back from the staged PNGs one frame at a time, then moves every file into the
/// export's folder; returns them. On a failure or a cancel nothing of the export is left.
///
/// # Errors
/// The encoders' failures, a cancel.
pub fn finish(mut sink: Sink, settings: &ExportSettings, fps: f32, cancel: &Cancel) -> Result<Vec<PathBuf>, JobError> {
    let pngs = sink.seq.pngs().to_vec();
    let stem = settings.prefix.trim_end_matches(['_', '-', '.']).to_string();
    let (h, w) = sink.size();
    let read = |p: &PathBuf| image::open(p).map_err(|e| JobError::Gif(Arc::new(e)));
    let mut result = Ok(());
    if settings.gif && !cancel.is_cancelled() {
        result = encode_gif(&pngs, fps, &read, cancel).and_then(|bytes| Ok(sink.seq.staged().write(&format!("{stem}.gif"), &bytes)?));
    }
    if result.is_ok() && settings.mp4 {
        let path = sink.seq.staged().path(&format!("{stem}.mp4"))?;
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
            sink.seq.staged().add(path);
        }
    }
    if cancel.is_cancelled() {
        result = Err(JobError::Cancelled);
    }
    result.and_then(|()| Ok(sink.seq.publish()?))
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

#[cfg(test)]
mod tests {
    use super::*;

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
            sink.emit(PlanarRef::new(&frame, 3, h, w)).unwrap();
            assert_eq!(sink.frames(), i + 1);
            assert!(sink.seq.pngs()[i].exists());
        }
        let cancel = Cancel::default();
        cancel.cancel();
        assert!(matches!(finish(sink, &s, 25.0, &cancel), Err(JobError::Cancelled)));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "only the earlier file is left");
        assert_eq!(std::fs::read(&earlier).unwrap(), b"an earlier export");
        let mut sink = Sink::new(dir.path(), &s, (h, w));
        (0..2).for_each(|_| sink.emit(PlanarRef::new(&frame, 3, h, w)).unwrap());
        drop(sink);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "a dropped sink leaves nothing");
        let mut sink = Sink::new(dir.path(), &s, (h, w));
        (0..5).for_each(|_| sink.emit(PlanarRef::new(&frame, 3, h, w)).unwrap());
        let files = finish(sink, &s, 25.0, &Cancel::default()).unwrap();
        assert_eq!(files.len(), 6);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 6, "no staging folder is left");
        assert!(files[5].ends_with("frame.gif") && files.iter().all(|f| f.parent() == Some(dir.path())));
        // A folder the export made is removed with it.
        let new = dir.path().join("new");
        let mut sink = Sink::new(&new, &s, (h, w));
        sink.emit(PlanarRef::new(&frame, 3, h, w)).unwrap();
        assert!(new.exists());
        drop(sink);
        assert!(!new.exists());
        let img = image::open(&files[0]).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height(), img.get_pixel(1, 1)[0]), (6, 4, 128));
        let gif = image::open(&files[5]).unwrap();
        assert_eq!((gif.width(), gif.height()), (6, 4));
    }
}
