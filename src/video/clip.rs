//! [`Clip`]: a whole clip decoded, cropped, resampled and stripped of held
//! frames, ready for training; and [`load_clip`], which builds it.
//!
//! Frames are stored as one flat `Vec<u8>` (RGB, `res*res*3` per frame) so a
//! 53 s clip at 128² is ~17 MB, not the ~200 MB it would be as f32.
//! Segments mark runs of truly consecutive source frames; training windows
//! must not cross them.

use std::ops::Range;
use std::path::Path;

use super::error::VideoError;
use super::held::{is_held, HELD_THRESHOLD};
use super::preprocess::{preprocess_image, Preprocess};
use super::source::{open_source, FrameSource, SourceFrame, SourceInfo, SourceKind};

/// Looks a source frame number up in a sorted `(number, kept index)` map such as
/// [`Clip::held_to_kept`] (also stored in model files).
pub fn kept_for_number(map: &[(u32, usize)], number: u32) -> Option<usize> {
    map.binary_search_by_key(&number, |&(n, _)| n).ok().map(|i| map[i].1)
}

/// The source frame that source frame number `n` shows, by a clip's (or a model's) map of
/// source frame numbers to kept frames and its kept frames' numbers: itself, or the frame a
/// held repeat repeats.
pub fn shown(map: &[(u32, usize)], numbers: &[u32], n: u32) -> u32 {
    kept_for_number(map, n).map_or(n, |i| numbers[i])
}

/// A preprocessed clip.
#[derive(Clone)]
pub struct Clip {
    /// Side of every frame in pixels.
    pub res: u32,
    /// Kept frames, each `res*res*3` bytes RGB, row-major.
    pub pixels: Vec<u8>,
    /// Source frame number of each kept frame.
    pub numbers: Vec<u32>,
    /// Segment id of each kept frame (a new id after a numbering gap).
    pub segments: Vec<u32>,
    /// Every source frame number read (within the range) -> index of the kept
    /// frame showing it, sorted by number. Held repeats map to the frame they
    /// repeat; frames skipped by `stride` map to the last kept frame before them.
    pub held_to_kept: Vec<(u32, usize)>,
    /// Where the clip came from.
    pub source: SourceInfo,
    /// How it was prepared.
    pub preprocess: Preprocess,
}

impl Clip {
    /// The crop's own width and height in the source's pixels (what `--size source` draws at;
    /// the frames themselves are that area resampled to `res²`).
    pub fn crop_size(&self) -> (u32, u32) {
        let (_, _, w, h) = super::crop_area(&self.preprocess.crop, self.source.width, self.source.height);
        (w, h)
    }

    /// A clip of `res²` RGB frames held in memory (generated, or assembled from other clips),
    /// all consecutive in one segment and numbered from 0.
    pub fn in_memory(res: u32, pixels: Vec<u8>, name: &str) -> Self {
        let n = pixels.len() / (res as usize * res as usize * 3).max(1);
        Self {
            res,
            pixels,
            numbers: (0..n as u32).collect(),
            segments: vec![0; n],
            held_to_kept: (0..n).map(|i| (i as u32, i)).collect(),
            source: SourceInfo::whole(name.into(), SourceKind::Folder, (res, res), Some(n), None),
            preprocess: Preprocess { res, ..Preprocess::default() },
        }
    }

    /// Bytes per frame.
    pub fn frame_len(&self) -> usize {
        self.res as usize * self.res as usize * 3
    }

    /// Number of kept frames.
    pub fn len(&self) -> usize {
        self.numbers.len()
    }

    /// Whether no frame was kept.
    pub fn is_empty(&self) -> bool {
        self.numbers.is_empty()
    }

    /// Kept frame `i` (RGB bytes). Panics if `i >= len()`.
    pub fn frame(&self, i: usize) -> &[u8] {
        let n = self.frame_len();
        &self.pixels[i * n..(i + 1) * n]
    }

    /// The kept frame that shows source frame `number`, if it was read.
    pub fn kept_for_number(&self, number: u32) -> Option<usize> {
        kept_for_number(&self.held_to_kept, number)
    }

    /// The source frame that source frame number `n` shows: itself, or the frame a held
    /// repeat repeats (the kept frame's own number).
    pub fn shown(&self, n: u32) -> u32 {
        shown(&self.held_to_kept, &self.numbers, n)
    }

    /// First and last source frame number read (0, 0 for an empty clip).
    pub fn source_range(&self) -> (u32, u32) {
        (self.held_to_kept.first().map_or(0, |p| p.0), self.held_to_kept.last().map_or(0, |p| p.0))
    }

    /// Maximal runs of kept frames with equal segment id.
    pub fn segment_ranges(&self) -> Vec<Range<usize>> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 1..=self.segments.len() {
            if i == self.segments.len() || self.segments[i] != self.segments[start] {
                out.push(start..i);
                start = i;
            }
        }
        out
    }

    /// Kept frame `i` as an image. Panics if `i >= len()`.
    pub fn to_image(&self, i: usize) -> image::RgbImage {
        image::RgbImage::from_raw(self.res, self.res, self.frame(i).to_vec()).unwrap_or_else(|| image::RgbImage::new(self.res, self.res))
    }
}

impl Clip {
    /// Takes in a source frame of segment `segment`: one the stride skips (`keep` false) or one
    /// held from the last kept frame of its segment maps to that frame; any other is
    /// preprocessed and kept.
    fn take(&mut self, frame: &SourceFrame, segment: u32, keep: bool, held_threshold: Option<f32>) {
        let n = frame.number;
        let last = self.len().checked_sub(1);
        if !keep {
            if let Some(k) = last {
                self.held_to_kept.push((n, k));
            }
            return;
        }
        let buf = preprocess_image(&frame.image, &self.preprocess);
        if let Some(k) = last {
            let same_segment = self.segments[k] == segment;
            let held = held_threshold.is_some_and(|t| is_held(self.frame(k), &buf, t));
            if same_segment && held {
                self.held_to_kept.push((n, k));
                return;
            }
        }
        debug_assert_eq!(buf.len(), self.frame_len());
        self.pixels.extend_from_slice(&buf);
        self.numbers.push(n);
        self.segments.push(segment);
        self.held_to_kept.push((n, self.numbers.len() - 1));
    }
}

/// Summarises instead of dumping megabytes of pixels.
impl std::fmt::Debug for Clip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Clip")
            .field("res", &self.res)
            .field("frames", &self.len())
            .field("segments", &self.segment_ranges().len())
            .field("source_frames", &self.held_to_kept.len())
            .field("source", &self.source)
            .field("preprocess", &self.preprocess)
            .finish_non_exhaustive()
    }
}

/// What [`load_clip_with`] does with a file cut short ([`SourceInfo::truncation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnTruncated {
    /// Refuse it with [`VideoError::CutShort`]: a clip that is not all there is not the clip
    /// the artist meant to give.
    #[default]
    Refuse,
    /// Use the frames before the cut. A frame range that reaches past the cut is shortened to
    /// them (callers check the frames they need); one that starts past it is
    /// [`VideoError::PastCut`].
    UseReadable,
}

/// Decode, preprocess and drop held frames; a file cut short is refused
/// ([`OnTruncated::Refuse`]). `progress(done, total_or_none)` is called after every source
/// frame; returning false cancels (-> [`VideoError::Cancelled`]).
pub fn load_clip(
    path: &Path,
    pre: &Preprocess,
    detect_held: bool,
    progress: &mut dyn FnMut(usize, Option<usize>) -> bool,
) -> Result<Clip, VideoError> {
    load_clip_with(path, pre, detect_held, OnTruncated::Refuse, progress)
}

/// [`load_clip`] with a choice of what to do with a file cut short.
pub fn load_clip_with(
    path: &Path,
    pre: &Preprocess,
    detect_held: bool,
    on_truncated: OnTruncated,
    progress: &mut dyn FnMut(usize, Option<usize>) -> bool,
) -> Result<Clip, VideoError> {
    pre.validate()?;
    let src = open_source(path)?;
    load_clip_from(src, pre, detect_held.then_some(HELD_THRESHOLD), on_truncated, progress)
}

/// The verdict on a source cut short, before decoding (`truncation` known on opening) or after
/// (known once the decoder reached the cut).
fn check_truncation(info: &SourceInfo, on_truncated: OnTruncated, range: Option<(u32, u32)>) -> Result<(), VideoError> {
    let Some(truncation) = info.truncation else {
        return Ok(());
    };
    let path = info.path.clone();
    if on_truncated == OnTruncated::Refuse || truncation.readable == 0 {
        return Err(VideoError::CutShort { path, truncation });
    }
    match range {
        Some((first, _)) if first as usize >= truncation.readable => Err(VideoError::PastCut { path, frame: first, truncation }),
        _ => Ok(()),
    }
}

/// [`load_clip`] on an already opened source, with an explicit held-frame
/// threshold (mean absolute difference, 0..255 units; `None` keeps every frame).
pub fn load_clip_from(
    mut src: Box<dyn FrameSource>,
    pre: &Preprocess,
    held_threshold: Option<f32>,
    on_truncated: OnTruncated,
    progress: &mut dyn FnMut(usize, Option<usize>) -> bool,
) -> Result<Clip, VideoError> {
    pre.validate()?;
    let info = src.info().clone();
    let out_of_bounds = |first, last, min, max| VideoError::RangeOutOfBounds { path: info.path.clone(), first, last, min, max };
    // Videos are numbered 0..count: a bad range is known before decoding.
    if let (Some((a, b)), Some(n), false) = (pre.range, info.frame_count, info.kind == SourceKind::Folder) {
        let max = (n as u32).saturating_sub(1);
        if n == 0 || b > max {
            return Err(out_of_bounds(a, b, 0, max));
        }
    }
    check_truncation(&info, on_truncated, pre.range)?;
    let total = info.truncation.map(|t| t.readable).or(info.frame_count);
    let (lo, hi) = pre.range.unwrap_or((0, u32::MAX));
    let stride = pre.stride.max(1);
    let mut clip = Clip {
        res: pre.res,
        pixels: Vec::new(),
        numbers: Vec::new(),
        segments: Vec::new(),
        held_to_kept: Vec::new(),
        source: info.clone(),
        preprocess: pre.clone(),
    };
    let (mut seen_min, mut seen_max) = (u32::MAX, 0u32);
    let mut prev_number: Option<u32> = None;
    let (mut segment, mut index_in_segment) = (0u32, 0u32);
    let mut done = 0usize;
    while let Some(frame) = src.next_frame()? {
        done += 1;
        if !progress(done, total) {
            return Err(VideoError::Cancelled);
        }
        let n = frame.number;
        seen_min = seen_min.min(n);
        seen_max = seen_max.max(n);
        if n < lo {
            continue;
        }
        if n > hi {
            break;
        }
        if let Some(p) = prev_number {
            if n != p.wrapping_add(1) {
                segment += 1;
                index_in_segment = 0;
            }
        }
        prev_number = Some(n);
        clip.take(&frame, segment, index_in_segment % stride == 0, held_threshold);
        index_in_segment += 1;
    }
    // A GIF learns of its cut only on reaching it.
    if src.info().truncation != info.truncation {
        clip.source = src.info().clone();
        check_truncation(&clip.source, on_truncated, pre.range)?;
    }
    if let Some((a, b)) = pre.range {
        // A range that runs on past a cut ends at the cut (check_truncation let it through).
        let cut_short = clip.source.truncation.is_some() && done > 0 && a <= seen_max;
        if done == 0 || a < seen_min || (b > seen_max && !cut_short) {
            return Err(out_of_bounds(a, b, seen_min.min(seen_max), seen_max));
        }
    }
    if clip.is_empty() {
        return Err(VideoError::NoFrames { path: info.path });
    }
    clip.held_to_kept.sort_by_key(|&(n, _)| n);
    Ok(clip)
}
