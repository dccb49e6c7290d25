//! The one error type of the video module.
//!
//! Every variant names the file (and frame, where it matters) and, where there
//! is one, the fix, because these messages are shown to the user verbatim by
//! the CLI and the desktop tool.

use std::path::PathBuf;

/// Everything that can go wrong while reading and preparing a clip.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The input path does not exist.
    #[error("{}: no such file or folder", path.display())]
    NotFound {
        /// The path that was asked for.
        path: PathBuf,
    },
    /// A folder holds no numbered PNG/JPEG frames.
    #[error(
        "{}: folder has no numbered PNG/JPEG frames (expected names like frame_0001.png)",
        path.display()
    )]
    EmptyFolder {
        /// The folder.
        path: PathBuf,
    },
    /// Two files in a frame folder carry the same frame number.
    #[error(
        "{}: files {first:?} and {second:?} both carry frame number {number}; rename one",
        path.display()
    )]
    DuplicateNumber {
        /// The folder.
        path: PathBuf,
        /// The clashing number.
        number: u32,
        /// First file name.
        first: String,
        /// Second file name.
        second: String,
    },
    /// The file (or one frame of it) could not be decoded.
    #[error("{}: cannot decode {}: {reason}", path.display(), frame_desc(*frame))]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The frame number, when the failure is tied to one frame.
        frame: Option<u32>,
        /// What the decoder said.
        reason: String,
    },
    /// The file ends before its own structure says it does (a copy or download cut short).
    #[error(
        "{}: the file is truncated: it ends inside an MP4 box, so the copy or download stopped early{}; copy it again from its source",
        path.display(),
        if *ffmpeg_tried { " (ffmpeg could not read it either)" } else { "" }
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Whether ffmpeg was tried too.
        ffmpeg_tried: bool,
    },
    /// The file was cut short, and the whole clip was asked for.
    #[error("{}: {truncation}: the copy or download stopped early; copy it again from its source", path.display())]
    CutShort {
        /// The file.
        path: PathBuf,
        /// How much of it is there.
        truncation: super::Truncation,
    },
    /// A frame past the readable end of a file cut short was asked for.
    #[error(
        "{}: frame {frame} lies past the readable end: the file is damaged ({truncation}); copy it again from its source",
        path.display()
    )]
    PastCut {
        /// The file.
        path: PathBuf,
        /// The first frame asked for that is not there.
        frame: u32,
        /// How much of the file is there.
        truncation: super::Truncation,
    },
    /// The file is no video at all (a text file or a web page saved under a video's name).
    #[error("{}: this is not a video: the file holds {what}; open the video file itself", path.display())]
    NotVideo {
        /// The file.
        path: PathBuf,
        /// What it holds instead.
        what: String,
    },
    /// The file extension / content is not a format this module reads.
    #[error(
        "{}: unsupported format '{ext}'; use a folder of numbered PNG/JPEG frames, \
         an MP4/H.264 file, a GIF, or (with ffmpeg installed) WebM/MOV/AVI/MKV",
        path.display()
    )]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// Its extension (with the dot), or a description when it has none.
        ext: String,
    },
    /// The format needs the `ffmpeg` program and it could not be started.
    #[error(
        "{}: {what} needs ffmpeg on PATH (tried '{program}'): install it \
         (apt-get install ffmpeg) or convert the clip to MP4 with 8-bit H.264",
        path.display()
    )]
    FfmpegMissing {
        /// The file.
        path: PathBuf,
        /// The format, e.g. ".webm" or "HEVC video in .mp4".
        what: String,
        /// The program that was tried.
        program: String,
    },
    /// ffmpeg/ffprobe ran but failed.
    #[error("{}: ffmpeg could not decode the file: {message}", path.display())]
    FfmpegFailed {
        /// The file.
        path: PathBuf,
        /// Tail of ffmpeg's stderr.
        message: String,
    },
    /// The requested frame range does not lie inside the clip.
    #[error(
        "{}: frame range {first}..={last} is outside the clip (it has frames {min}..={max})",
        path.display()
    )]
    RangeOutOfBounds {
        /// The file.
        path: PathBuf,
        /// Requested first frame.
        first: u32,
        /// Requested last frame.
        last: u32,
        /// Smallest frame number in the clip.
        min: u32,
        /// Largest frame number in the clip.
        max: u32,
    },
    /// A preprocessing setting is invalid.
    #[error("invalid preprocessing setting: {0}")]
    InvalidPreprocess(String),
    /// Nothing was left to learn from.
    #[error("{}: no frames left after applying range and stride", path.display())]
    NoFrames {
        /// The file.
        path: PathBuf,
    },
    /// Reading the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The progress callback asked to stop.
    #[error("loading the clip was cancelled")]
    Cancelled,
}

fn frame_desc(frame: Option<u32>) -> String {
    match frame {
        Some(n) => format!("frame {n}"),
        None => "the file".to_string(),
    }
}

impl VideoError {
    /// Shorthand for [`VideoError::Corrupt`].
    pub(crate) fn corrupt(path: &std::path::Path, frame: Option<u32>, reason: impl std::fmt::Display) -> Self {
        VideoError::Corrupt { path: path.to_path_buf(), frame, reason: reason.to_string() }
    }

    /// A decoding error of the built-in reader, where ffmpeg (`program`, not installed) might
    /// have read the file: the reason says so.
    pub(crate) fn with_ffmpeg_hint(self, program: &str) -> Self {
        match self {
            VideoError::Corrupt { path, frame, reason } => VideoError::Corrupt {
                path,
                frame,
                reason: format!("{reason} (the built-in decoder cannot read it; with ffmpeg installed, tried as '{program}', it may be read: apt-get install ffmpeg)"),
            },
            other => other,
        }
    }

    /// Shorthand for [`VideoError::Io`].
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        VideoError::Io { path: path.to_path_buf(), source }
    }
}
