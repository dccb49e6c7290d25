//! The [`FrameSource`] trait, the facts every source reports ([`SourceInfo`]),
//! and [`open_source`], which picks the right reader for a path.
//!
//! Dispatch is by folder / extension first and magic bytes second, so that a
//! mislabelled file still reaches a decoder that names the real problem.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::VideoError;
use super::{ffmpeg, folder, gif, mp4_h264};

/// Which reader produced a clip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SourceKind {
    /// A folder of numbered PNG/JPEG frames (or one image file).
    Folder,
    /// MP4/H.264 decoded in-process.
    Mp4,
    /// An animated GIF.
    Gif,
    /// Anything else, decoded by the external `ffmpeg` program.
    Ffmpeg,
}

/// What a source knows about itself before decoding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    /// The file or folder.
    pub path: PathBuf,
    /// The reader in use.
    pub kind: SourceKind,
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Number of frames, when known without decoding.
    pub frame_count: Option<usize>,
    /// Frames per second, when the container says.
    pub fps: Option<f64>,
}

/// One decoded frame.
#[derive(Debug, Clone)]
pub struct SourceFrame {
    /// The number in the file name (folders) or the 0-based frame index (videos, GIFs).
    pub number: u32,
    /// The full-size RGB picture.
    pub image: image::RgbImage,
}

/// A stream of frames in presentation order.
pub trait FrameSource {
    /// Facts known when the source was opened.
    fn info(&self) -> &SourceInfo;
    /// The next frame, or `None` at the end.
    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError>;
}

/// Extensions handed to ffmpeg (when it is installed).
const FFMPEG_EXTS: &[&str] = &[
    "webm", "mkv", "avi", "mov", "flv", "wmv", "mpg", "mpeg", "ts", "m2ts", "mts", "ogv", "3gp", "h264", "264", "hevc", "h265", "y4m",
    "vob",
];

/// Opens `path` with the reader that fits it.
///
/// Folders are read as numbered frames; `.mp4`/`.m4v` with H.264 in-process;
/// `.gif` with the image crate; everything in a list of common video
/// extensions through ffmpeg (program from `CHAD_FFMPEG`, else `ffmpeg`).
pub fn open_source(path: &Path) -> Result<Box<dyn FrameSource>, VideoError> {
    open_source_with(path, &ffmpeg::ffmpeg_program())
}

/// [`open_source`] with an explicit ffmpeg program (for tests and callers that
/// configure it themselves).
pub fn open_source_with(path: &Path, ffmpeg_program: &str) -> Result<Box<dyn FrameSource>, VideoError> {
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => VideoError::NotFound { path: path.to_path_buf() },
        _ => VideoError::io(path, e),
    })?;
    if meta.is_dir() {
        return Ok(Box::new(folder::FolderSource::open(path)?));
    }
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let magic = read_magic(path)?;
    let is_gif = magic.starts_with(b"GIF8");
    let is_isobmff = magic.len() >= 8 && &magic[4..8] == b"ftyp";
    match ext.as_str() {
        "png" | "jpg" | "jpeg" => Ok(Box::new(folder::FolderSource::single_image(path)?)),
        "gif" => Ok(Box::new(gif::GifSource::open(path)?)),
        "mp4" => open_mp4(path, ffmpeg_program, true),
        "mov" | "m4v" => open_mp4(path, ffmpeg_program, false),
        _ if is_gif => Ok(Box::new(gif::GifSource::open(path)?)),
        _ if is_isobmff => open_mp4(path, ffmpeg_program, false),
        e if FFMPEG_EXTS.contains(&e) => open_ffmpeg(path, ffmpeg_program, &format!(".{e}")),
        "" => Err(VideoError::Unsupported { path: path.to_path_buf(), ext: "(no extension)".to_string() }),
        e => Err(VideoError::Unsupported { path: path.to_path_buf(), ext: format!(".{e}") }),
    }
}

/// MP4-family file: in-process when it holds H.264, else ffmpeg.
/// `strict`: a file the demuxer cannot parse is reported as corrupt rather
/// than handed to ffmpeg (for `.mp4`, where the demuxer is authoritative).
fn open_mp4(path: &Path, program: &str, strict: bool) -> Result<Box<dyn FrameSource>, VideoError> {
    match mp4_h264::Mp4Source::open(path) {
        Ok(src) => Ok(Box::new(src)),
        Err(mp4_h264::OpenError::NotH264(codec)) => open_ffmpeg(path, program, &codec),
        // A cut-short file goes to ffmpeg even for `.mp4`: it may salvage the frames before
        // the cut; if not, our diagnosis is the more useful one.
        Err(mp4_h264::OpenError::Video(VideoError::Truncated { path: p, .. })) => match open_ffmpeg(path, program, "this file") {
            Ok(src) => Ok(src),
            Err(VideoError::FfmpegMissing { .. }) => Err(VideoError::Truncated { path: p, ffmpeg_tried: false }),
            Err(_) => Err(VideoError::Truncated { path: p, ffmpeg_tried: true }),
        },
        Err(mp4_h264::OpenError::Video(e)) if strict => Err(e),
        Err(mp4_h264::OpenError::Video(e)) => match open_ffmpeg(path, program, "this file") {
            Err(VideoError::FfmpegMissing { .. }) => Err(e),
            other => other,
        },
    }
}

fn open_ffmpeg(path: &Path, program: &str, what: &str) -> Result<Box<dyn FrameSource>, VideoError> {
    Ok(Box::new(ffmpeg::FfmpegSource::open(path, program, what)?))
}

fn read_magic(path: &Path) -> Result<Vec<u8>, VideoError> {
    let mut f = std::fs::File::open(path).map_err(|e| VideoError::io(path, e))?;
    let mut buf = vec![0u8; 16];
    let mut n = 0;
    while n < buf.len() {
        match f.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(VideoError::io(path, e)),
        }
    }
    buf.truncate(n);
    Ok(buf)
}
