//! Reader for a folder of numbered PNG/JPEG frames (`frame_0007.png` -> 7).
//!
//! Frames are ordered by the last run of digits in each file stem, so that
//! exporters that do not zero-pad still sort right. A jump in the numbers is
//! kept visible to the caller (it becomes a new segment in the clip), which is
//! why numbers are reported rather than re-indexed.

use std::path::{Path, PathBuf};

use super::error::VideoError;
use super::source::{FrameSource, NumberGap, SourceFrame, SourceInfo, SourceKind};

/// Frames read one by one from numbered image files.
pub struct FolderSource {
    info: SourceInfo,
    files: Vec<(u32, PathBuf)>,
    next: usize,
}

/// The frame number in a file name: the last run of ASCII digits in the stem.
pub fn number_in_name(stem: &str) -> Option<u32> {
    let bytes = stem.as_bytes();
    let end = bytes.iter().rposition(|b| b.is_ascii_digit())? + 1;
    let start = bytes[..end].iter().rposition(|b| !b.is_ascii_digit()).map_or(0, |p| p + 1);
    stem[start..end].parse().ok()
}

fn is_frame_file(path: &Path) -> bool {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).is_some_and(|e| matches!(e.as_str(), "png" | "jpg" | "jpeg"))
}

impl FolderSource {
    /// Lists the folder; decodes nothing but the first frame's header.
    pub fn open(dir: &Path) -> Result<Self, VideoError> {
        let entries = std::fs::read_dir(dir).map_err(|e| VideoError::io(dir, e))?;
        let mut files = Vec::new();
        for entry in entries {
            let p = entry.map_err(|e| VideoError::io(dir, e))?.path();
            if !p.is_file() || !is_frame_file(&p) {
                continue;
            }
            let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned());
            if let Some(n) = stem.as_deref().and_then(number_in_name) {
                files.push((n, p));
            }
        }
        if files.is_empty() {
            return Err(VideoError::EmptyFolder { path: dir.to_path_buf() });
        }
        files.sort();
        for w in files.windows(2) {
            if w[0].0 == w[1].0 {
                return Err(VideoError::DuplicateNumber {
                    path: dir.to_path_buf(),
                    number: w[0].0,
                    first: file_name(&w[0].1),
                    second: file_name(&w[1].1),
                });
            }
        }
        let (first_num, first_path) = &files[0];
        let (width, height) = image::image_dimensions(first_path).map_err(|e| VideoError::corrupt(first_path, Some(*first_num), e))?;
        let mut info = SourceInfo::whole(dir.to_path_buf(), SourceKind::Folder, (width, height), Some(files.len()), None);
        info.gaps = files
            .windows(2)
            .filter(|w| w[1].0 != w[0].0.wrapping_add(1))
            .map(|w| NumberGap { after: w[0].0, next: w[1].0, digits: digits_in_name(&w[0].1) })
            .collect();
        Ok(Self { info, files, next: 0 })
    }

    /// A single image file as a one-frame clip (numbered from its name, else 0).
    pub fn single_image(path: &Path) -> Result<Self, VideoError> {
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        let number = stem.as_deref().and_then(number_in_name).unwrap_or(0);
        let (width, height) = image::image_dimensions(path).map_err(|e| VideoError::corrupt(path, Some(number), e))?;
        Ok(Self {
            info: SourceInfo::whole(path.to_path_buf(), SourceKind::Folder, (width, height), Some(1), None),
            files: vec![(number, path.to_path_buf())],
            next: 0,
        })
    }

    /// The frame numbers found, in order.
    pub fn numbers(&self) -> Vec<u32> {
        self.files.iter().map(|(n, _)| *n).collect()
    }
}

/// How many digits the frame number takes in the file name (its zero padding).
fn digits_in_name(p: &Path) -> usize {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    stem.bytes().rev().skip_while(|b| !b.is_ascii_digit()).take_while(u8::is_ascii_digit).count()
}

fn file_name(p: &Path) -> String {
    p.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

impl FrameSource for FolderSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError> {
        let Some((number, path)) = self.files.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        let img = image::open(path).map_err(|e| VideoError::corrupt(path, Some(*number), e))?.to_rgb8();
        if img.dimensions() != (self.info.width, self.info.height) {
            return Err(VideoError::corrupt(
                path,
                Some(*number),
                format!(
                    "frame is {}x{} but the first frame is {}x{}; all frames must be the same size",
                    img.width(),
                    img.height(),
                    self.info.width,
                    self.info.height
                ),
            ));
        }
        Ok(Some(SourceFrame { number: *number, image: img }))
    }

    /// The files before frame `number` are not read.
    fn skip_to(&mut self, number: u32) -> Result<(), VideoError> {
        self.next = self.next.max(self.files.partition_point(|(n, _)| *n < number));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{digits_in_name, number_in_name};

    #[test]
    fn digits_of_the_number_in_a_name() {
        assert_eq!(digits_in_name(std::path::Path::new("dir/frame_0041.png")), 4);
        assert_eq!(digits_in_name(std::path::Path::new("take2_frame7.jpg")), 1);
        assert_eq!(digits_in_name(std::path::Path::new("00120.png")), 5);
    }

    #[test]
    fn numbers_from_names() {
        assert_eq!(number_in_name("frame_0007"), Some(7));
        assert_eq!(number_in_name("take2_frame12"), Some(12));
        assert_eq!(number_in_name("42"), Some(42));
        assert_eq!(number_in_name("cover"), None);
    }
}
