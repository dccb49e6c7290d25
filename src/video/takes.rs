//! Several takes of one character as one clip. A character is rarely filmed in one perfect
//! take; a takes file (`actor.takes`: one video, GIF or folder of frames a line, `#` starts a
//! comment, relative paths from the file's folder) makes them one training set. Each take is a
//! stretch of it (training windows never cross a take), so a model learns every take's poses
//! and a footage path moves between takes where their poses meet.
//!
//! Frames are numbered by take: frame `n` of take `t` (counted from 1) is number
//! `(t − 1) · TAKE_STRIDE + n`, so the first take keeps its own numbers (a one-take file is
//! the clip itself) and a key is written `2:120` ([`take_number`]).

use std::path::{Path, PathBuf};

use super::error::VideoError;
use super::source::{open_source_with, FrameSource, SourceFrame, SourceInfo, SourceKind};

/// The gap between the numbers of consecutive takes: a take holds at most this many frames
/// (11 hours at 25 fps).
pub const TAKE_STRIDE: u32 = 1_000_000;

/// The extension of a takes file.
pub const TAKES_EXT: &str = "takes";

/// The number of frame `frame` of take `take` (counted from 1), or `None` past the numbers a
/// take can hold.
pub fn take_number(take: u32, frame: u32) -> Option<u32> {
    (take >= 1 && frame < TAKE_STRIDE).then(|| (take - 1).checked_mul(TAKE_STRIDE)?.checked_add(frame)).flatten()
}

/// The take (from 1) and frame of a number.
pub fn split_number(number: u32) -> (u32, u32) {
    (number / TAKE_STRIDE + 1, number % TAKE_STRIDE)
}

/// A frame number as an artist reads it: `120`, or `2:120` past the first take.
pub fn number_label(number: u32) -> String {
    match split_number(number) {
        (1, n) => n.to_string(),
        (t, n) => format!("{t}:{n}"),
    }
}

/// A frame number as an artist types it (`120`, or `2:120` for frame 120 of take 2; spaces
/// around either part allowed), the inverse of [`number_label`]; `None` for anything else.
pub fn parse_number(text: &str) -> Option<u32> {
    match text.trim().split_once(':') {
        Some((t, n)) => take_number(t.trim().parse().ok()?, n.trim().parse().ok()?),
        None => text.trim().parse().ok(),
    }
}

/// One take of a takes file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Take {
    /// The video, GIF or folder, resolved against the takes file's folder.
    pub path: PathBuf,
    /// Its frames, when known without decoding.
    pub frames: Option<usize>,
}

/// The takes a takes file lists, in order, resolved against its folder.
///
/// # Errors
/// The file cannot be read, or lists no take.
pub fn read_takes(path: &Path) -> Result<Vec<PathBuf>, VideoError> {
    let text = std::fs::read_to_string(path).map_err(|e| VideoError::io(path, e))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let takes: Vec<PathBuf> = text
        .lines()
        .map(|l| l.split_once('#').map_or(l, |(before, _)| before).trim())
        .filter(|l| !l.is_empty())
        .map(|l| if Path::new(l).is_absolute() { PathBuf::from(l) } else { dir.join(l) })
        .collect();
    if takes.is_empty() {
        return Err(VideoError::corrupt(path, None, "the takes file lists no take (one video, GIF or folder of frames a line)"));
    }
    Ok(takes)
}

/// Writes a takes file at `path` listing `takes` (atomically), each by a path relative to the
/// file's folder where it lies inside it.
///
/// # Errors
/// The file cannot be written.
pub fn write_takes(path: &Path, takes: &[PathBuf]) -> Result<(), VideoError> {
    let dir = path.parent().unwrap_or(Path::new(""));
    let dir_abs = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut text = String::from("# CHAD Studio takes: one take a line, in order (keys name a take and a frame: 2:120)\n");
    for take in takes {
        let abs = std::path::absolute(take).unwrap_or_else(|_| take.clone());
        let shown = abs.strip_prefix(&dir_abs).map_or(abs.clone(), Path::to_path_buf);
        text.push_str(&shown.to_string_lossy());
        text.push('\n');
    }
    crate::fs::write_atomic(path, text.as_bytes()).map_err(|e| VideoError::io(path, std::io::Error::other(e.to_string())))
}

/// The frames of every take in turn, numbered by take.
pub struct TakesSource {
    info: SourceInfo,
    paths: Vec<PathBuf>,
    program: String,
    current: Box<dyn FrameSource>,
    take: usize,
}

impl TakesSource {
    /// Opens every take (each is checked now: its size must be the first's, and none may be
    /// cut short), and the first for reading.
    ///
    /// # Errors
    /// A take cannot be opened, is of another frame size, is cut short, or is itself a takes
    /// file; the error names the take.
    pub fn open(path: &Path, program: &str) -> Result<Self, VideoError> {
        let paths = read_takes(path)?;
        let mut takes = Vec::with_capacity(paths.len());
        let mut first: Option<Box<dyn FrameSource>> = None;
        let mut size = (0, 0);
        for (i, p) in paths.iter().enumerate() {
            if p.extension().is_some_and(|e| e.eq_ignore_ascii_case(TAKES_EXT)) {
                return Err(VideoError::corrupt(path, None, format!("take {} is itself a takes file ({})", i + 1, p.display())));
            }
            let src = open_source_with(p, program)?;
            let info = src.info();
            if let Some(truncation) = info.truncation {
                return Err(VideoError::CutShort { path: p.clone(), truncation });
            }
            if i == 0 {
                size = (info.width, info.height);
            } else if (info.width, info.height) != size {
                let why = format!(
                    "take {} ({}) is {}×{}, take 1 {}×{}: the takes of one model share a frame size",
                    i + 1,
                    p.display(),
                    info.width,
                    info.height,
                    size.0,
                    size.1
                );
                return Err(VideoError::corrupt(path, None, why));
            }
            takes.push(Take { path: p.clone(), frames: info.frame_count });
            if i == 0 {
                first = Some(src);
            }
        }
        let current = first.ok_or_else(|| VideoError::corrupt(path, None, "the takes file lists no take"))?;
        let total = takes.iter().map(|t| t.frames).sum::<Option<usize>>();
        let fps = current.info().fps;
        // Numbered as its takes say, with a jump between takes, as a folder with gaps is.
        let mut info = SourceInfo::whole(path.to_path_buf(), SourceKind::Folder, size, total, fps);
        info.takes = takes;
        Ok(Self { info, paths, program: program.to_string(), current, take: 0 })
    }
}

impl FrameSource for TakesSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError> {
        loop {
            if let Some(frame) = self.current.next_frame()? {
                let take = self.take as u32 + 1;
                let number = take_number(take, frame.number).ok_or_else(|| {
                    let why = format!("take {take}: frame number {} is past the {TAKE_STRIDE} a take can hold", frame.number);
                    VideoError::corrupt(&self.info.path, None, why)
                })?;
                return Ok(Some(SourceFrame { number, image: frame.image }));
            }
            if self.take + 1 >= self.paths.len() {
                return Ok(None);
            }
            self.take += 1;
            self.current = open_source_with(&self.paths[self.take], &self.program)?;
        }
    }

    /// The takes before frame `number`'s are not read: its take is opened, and skips ahead
    /// within itself where it can.
    fn skip_to(&mut self, number: u32) -> Result<(), VideoError> {
        let (take, within) = split_number(number);
        let i = take as usize - 1;
        if i < self.take || i >= self.paths.len() {
            return Ok(());
        }
        if i > self.take {
            self.take = i;
            self.current = open_source_with(&self.paths[i], &self.program)?;
        }
        self.current.skip_to(within)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_name_their_take() {
        assert_eq!(take_number(1, 120), Some(120));
        assert_eq!(take_number(2, 120), Some(TAKE_STRIDE + 120));
        assert_eq!((take_number(0, 1), take_number(1, TAKE_STRIDE), take_number(5000, 0)), (None, None, None));
        assert_eq!(split_number(2 * TAKE_STRIDE + 7), (3, 7));
        assert_eq!((number_label(42), number_label(TAKE_STRIDE + 42)), ("42".to_string(), "2:42".to_string()));
        for n in [0, 42, TAKE_STRIDE + 42, 3 * TAKE_STRIDE] {
            assert_eq!(parse_number(&number_label(n)), Some(n));
        }
        assert_eq!((parse_number(" 2 : 7 "), parse_number("1:7"), parse_number("7")), (Some(TAKE_STRIDE + 7), Some(7), Some(7)));
        assert_eq!((parse_number("0:7"), parse_number("2:"), parse_number("x"), parse_number("-3")), (None, None, None, None));
    }

    /// A skip to a frame of a later take opens that take without reading the ones before, and
    /// skips within it; a skip back is none.
    #[test]
    fn a_skip_to_a_later_take_reads_none_before_it() {
        let dir = tempfile::tempdir().unwrap();
        let mut takes = Vec::new();
        for (t, shade) in [("a", 40u8), ("b", 160u8)] {
            let folder = dir.path().join(t);
            std::fs::create_dir_all(&folder).unwrap();
            for i in 1..=4u8 {
                image::RgbImage::from_pixel(8, 8, image::Rgb([shade + i, 0, 0])).save(folder.join(format!("f_{i:02}.png"))).unwrap();
            }
            takes.push(folder);
        }
        let list = dir.path().join("two.takes");
        write_takes(&list, &takes).unwrap();
        let mut src = TakesSource::open(&list, "ffmpeg").unwrap();
        src.skip_to(take_number(2, 3).unwrap()).unwrap();
        let next = src.next_frame().unwrap().unwrap();
        assert_eq!((next.number, next.image.get_pixel(0, 0)[0]), (take_number(2, 3).unwrap(), 163));
        src.skip_to(take_number(1, 2).unwrap()).unwrap();
        assert_eq!(src.next_frame().unwrap().map(|f| f.number), take_number(2, 4));
    }

    #[test]
    fn a_takes_file_round_trips_with_paths_relative_to_it() {
        let dir = tempfile::tempdir().unwrap();
        let list = dir.path().join("actor.takes");
        let outside = std::env::temp_dir().join("elsewhere.mp4");
        let takes = vec![dir.path().join("a.mp4"), dir.path().join("shots/b"), outside];
        write_takes(&list, &takes).unwrap();
        let text = std::fs::read_to_string(&list).unwrap_or_default();
        assert!(text.contains("\na.mp4\nshots/b\n"), "{text}");
        assert_eq!(read_takes(&list).ok(), Some(takes));
        std::fs::write(&list, "# nothing\n\n").unwrap();
        assert!(read_takes(&list).is_err());
    }
}
