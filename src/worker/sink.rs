//! Where an export's frames go ([`Sink`]): staged PNGs, the GIF and the MP4 read back from
//! them, everything moved into the export's folder only when whole ([`finish`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::export::names;
use super::{Cancel, JobError};
use crate::pixels::{self, PixelsError, SequenceNames};
use crate::project::ExportSettings;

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

    /// `(height, width)` of every frame.
    pub fn size(&self) -> (usize, usize) {
        self.size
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
