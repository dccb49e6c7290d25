//! The [`FrameSource`] trait, the facts every source reports ([`SourceInfo`]),
//! and [`open_source`], which picks the right reader for a path.
//!
//! Dispatch is by folder / extension first and magic bytes second, so that a
//! mislabelled file still reaches a decoder that names the real problem.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::VideoError;
use super::orient::Orientation;
use super::sniff::{sniff, Sniffed, SNIFF_LEN};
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
    /// Set when the file was cut short: how many frames can be read (known on opening an MP4
    /// from its sample table; for a GIF once the decoder reaches the cut).
    #[serde(default)]
    pub truncation: Option<Truncation>,
    /// Where a folder's frame numbering jumps (each jump starts a new segment of the clip).
    #[serde(default)]
    pub gaps: Vec<NumberGap>,
    /// How the file's pictures are turned to be shown (a phone's portrait video); the frames a
    /// source hands out, and `width` and `height`, are already upright.
    #[serde(default)]
    pub orientation: Orientation,
    /// The mean frame rate of a variable-rate file, whose frames are laid at `fps`, its regular
    /// rate, each showing the picture a player shows then; `None` at a constant rate.
    #[serde(default)]
    pub variable_rate: Option<f64>,
    /// The takes of a takes file, in order (empty for any other source).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub takes: Vec<super::takes::Take>,
}

impl SourceInfo {
    /// The facts of a source that holds all it promises and has no numbering gaps.
    pub fn whole(path: PathBuf, kind: SourceKind, (width, height): (u32, u32), frame_count: Option<usize>, fps: Option<f64>) -> Self {
        Self {
            path,
            kind,
            width,
            height,
            frame_count,
            fps,
            truncation: None,
            gaps: Vec::new(),
            orientation: Orientation::UPRIGHT,
            variable_rate: None,
            takes: Vec::new(),
        }
    }
}

/// A file cut short (a copy or download that stopped early): the frames before the cut can
/// be read, the rest are gone. Frames are numbered from 0, so frames `0..readable` are there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Truncation {
    /// Frames that can be read, a prefix of the clip in presentation order.
    pub readable: usize,
    /// Frames the file's own tables promise (an MP4's sample table); `None` where the format
    /// keeps no count (a GIF).
    pub promised: Option<usize>,
}

impl std::fmt::Display for Truncation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.promised {
            Some(n) => write!(f, "truncated: {} of {n} frames are readable", self.readable),
            None if self.readable == 0 => write!(f, "truncated: the file ends inside its first frame, so no frame is readable"),
            None => write!(f, "truncated: only the first {} frames are readable (the file ends inside the next one)", self.readable),
        }
    }
}

/// A jump in a folder's frame numbering: frame `after` is followed by frame `next`, and the
/// numbers between are missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NumberGap {
    /// The last number before the gap.
    pub after: u32,
    /// The first number after it.
    pub next: u32,
    /// Digits of the number in the file names (zero padding), to show it as they do.
    pub digits: usize,
}

impl std::fmt::Display for NumberGap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let w = self.digits;
        write!(f, "after {:0w$} (next {:0w$})", self.after, self.next)
    }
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
    /// Moves ahead, where the source can start reading later than where it is, so that the
    /// next frame is nearer frame `number` but never past it (an MP4 starts again at a sync
    /// sample); frames before it are then not read. By default nothing is skipped.
    ///
    /// # Errors
    /// The decoder cannot be started again.
    fn skip_to(&mut self, _number: u32) -> Result<(), VideoError> {
        Ok(())
    }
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
    if matches!(ext.as_str(), "png" | "jpg" | "jpeg") {
        return Ok(Box::new(folder::FolderSource::single_image(path)?));
    }
    if ext == super::takes::TAKES_EXT {
        return Ok(Box::new(super::takes::TakesSource::open(path, ffmpeg_program)?));
    }
    let sniffed = sniff(&read_head(path)?);
    let named_video = matches!(ext.as_str(), "mp4" | "mov" | "m4v" | "gif") || FFMPEG_EXTS.contains(&ext.as_str());
    match sniffed {
        Sniffed::Gif => Ok(Box::new(gif::GifSource::open(path)?)),
        Sniffed::IsoBmff => open_mp4(path, ffmpeg_program, ext == "mp4"),
        // Whatever its name says: a WebM saved as `.mp4` is still a WebM.
        Sniffed::Container(what) => open_ffmpeg(path, ffmpeg_program, what),
        Sniffed::NotVideo(what) if named_video => Err(VideoError::NotVideo { path: path.to_path_buf(), what }),
        Sniffed::Unknown if FFMPEG_EXTS.contains(&ext.as_str()) => open_ffmpeg(path, ffmpeg_program, &format!(".{ext}")),
        // Named as a video, no known signature: ffmpeg may know it; if not, it is no video.
        Sniffed::Unknown if named_video => match open_ffmpeg(path, ffmpeg_program, &format!(".{ext}")) {
            Ok(src) => Ok(src),
            Err(_) => Err(VideoError::NotVideo {
                path: path.to_path_buf(),
                what: format!("its first bytes are no .{ext} file's, nor any video format's this program knows"),
            }),
        },
        _ if ext.is_empty() => Err(VideoError::Unsupported { path: path.to_path_buf(), ext: "(no extension)".to_string() }),
        _ => Err(VideoError::Unsupported { path: path.to_path_buf(), ext: format!(".{ext}") }),
    }
}

/// The facts of the source at `path`, with its frame count and any cut known: a GIF, which
/// keeps no frame count and shows a cut only to its decoder, is decoded to the end (GIFs are
/// small); every other source says on opening.
pub fn survey_source(path: &Path) -> Result<SourceInfo, VideoError> {
    let mut src = open_source(path)?;
    if src.info().kind == SourceKind::Gif {
        while src.next_frame()?.is_some() {}
    }
    Ok(src.info().clone())
}

/// MP4-family file: in-process when it holds H.264, else ffmpeg.
/// `strict`: a file the demuxer cannot parse is reported as corrupt rather
/// than handed to ffmpeg (for `.mp4`, where the demuxer is authoritative).
fn open_mp4(path: &Path, program: &str, strict: bool) -> Result<Box<dyn FrameSource>, VideoError> {
    match mp4_h264::Mp4Source::open(path) {
        // The first picture is decoded now: a stream the built-in decoder cannot read (a
        // profile it does not name as unsupported, say) goes to ffmpeg instead.
        Ok(mut src) => match src.prime() {
            Ok(()) => Ok(Box::new(src)),
            Err(e) => match open_ffmpeg(path, program, "this file") {
                Ok(ff) => Ok(ff),
                Err(VideoError::FfmpegMissing { .. }) => Err(e.with_ffmpeg_hint(program)),
                Err(_) => Err(e),
            },
        },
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

fn read_head(path: &Path) -> Result<Vec<u8>, VideoError> {
    let mut f = std::fs::File::open(path).map_err(|e| VideoError::io(path, e))?;
    let mut buf = vec![0u8; SNIFF_LEN];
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

/// The full-size pictures of source frames `numbers`, decoded in one pass up to the largest
/// and kept for those numbers only (a few keys' worth of memory, whatever the clip's length).
/// A number the source does not reach is missing from the map.
///
/// # Errors
/// The source cannot be opened or decoded.
pub fn source_pictures(path: &Path, numbers: &[u32]) -> Result<std::collections::HashMap<u32, image::RgbImage>, VideoError> {
    source_pictures_with(path, numbers, &mut |_, picture| picture, &mut || true)
}

/// [`source_pictures`], each picture handed to `keep` as it is decoded and what it returns
/// kept instead (a crop of it, say), so that the source-size pictures are never all held;
/// `go_on` is asked before each frame is decoded.
///
/// # Errors
/// As [`source_pictures`]; [`VideoError::Cancelled`] once `go_on` said stop.
pub fn source_pictures_with<T>(
    path: &Path,
    numbers: &[u32],
    keep: &mut dyn FnMut(u32, image::RgbImage) -> T,
    go_on: &mut dyn FnMut() -> bool,
) -> Result<std::collections::HashMap<u32, T>, VideoError> {
    let mut out = std::collections::HashMap::new();
    let mut wanted = numbers.to_vec();
    wanted.sort_unstable();
    wanted.dedup();
    let Some(&last) = wanted.last() else { return Ok(out) };
    let mut src = open_source(path)?;
    // The next number wanted: the source skips ahead to it where it can.
    let mut next = 0;
    loop {
        if !go_on() {
            return Err(VideoError::Cancelled);
        }
        if let Some(&n) = wanted.get(next) {
            src.skip_to(n)?;
        }
        let Some(frame) = src.next_frame()? else { break };
        let number = frame.number;
        if wanted.binary_search(&number).is_ok() {
            out.insert(number, keep(number, frame.image));
        }
        while wanted.get(next).is_some_and(|&n| n <= number) {
            next += 1;
        }
        if number >= last {
            break;
        }
    }
    Ok(out)
}
