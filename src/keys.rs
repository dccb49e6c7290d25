//! Resolving keyframes against a model: a frame number is looked up in the model's own
//! training source (decoded only as far as needed and checked against the fingerprints in the
//! model file, so a model from another clip is refused); an image file is cropped and
//! resampled like the training frames and projected with the PCA encoder; a pose file (JSON,
//! `chad pose --save`) is its reference key with handles, solved for its code ([`posed`]).

use std::path::{Path, PathBuf};

use crate::hash::fingerprint;
use crate::model::{Model, ModelError, ModelMeta};
use crate::pose::{self, Handle, PoseError, PoseFile, Poser, Solution, SolveParams};
use crate::video::{self, OnTruncated, Preprocess, VideoError};

/// A keyframe: a frame of the training source, or a picture to project with the PCA.
#[derive(Debug, Clone, PartialEq)]
pub enum Keyframe {
    /// A source frame number (file-name number for folders, 0-based index for videos).
    Frame(u32),
    /// An image file.
    Image(PathBuf),
    /// A pose file (`.json`): a reference key and handles.
    Pose(PathBuf),
}

/// A keyframe argument that is neither a frame number nor an image file name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is neither a frame number (`120`, or `2:120` for a frame of take 2, takes counted from 1), an image file name nor a pose file (.json)")]
pub struct KeyParseError(pub String);

impl std::str::FromStr for Keyframe {
    type Err = KeyParseError;
    fn from_str(s: &str) -> Result<Self, KeyParseError> {
        // `TAKE:FRAME`: a frame of one take of several (a bare number is the first take's).
        if let Some((t, n)) = s.split_once(':') {
            if let (Ok(take), Ok(frame)) = (t.trim().parse::<u32>(), n.trim().parse::<u32>()) {
                return video::take_number(take, frame).map(Self::Frame).ok_or_else(|| KeyParseError(s.to_string()));
            }
        }
        match s.parse::<u32>() {
            Ok(n) => Ok(Self::Frame(n)),
            Err(_) if Path::new(s).extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) => Ok(Self::Pose(PathBuf::from(s))),
            Err(_) if Path::new(s).extension().is_some() => Ok(Self::Image(PathBuf::from(s))),
            Err(_) => Err(KeyParseError(s.to_string())),
        }
    }
}

/// A keyframe ready to interpolate: its pixels (u8 RGB, model resolution) and its code, and
/// for a frame of the clip, the footage around it ([`Footage`]).
#[derive(Debug, Clone)]
pub struct Key {
    pub pixels: Vec<u8>,
    pub code: Vec<f32>,
    /// Where the key stands in its clip, with the frames either side: what says how the
    /// footage moves at the key (the warp's `tangents`). `None` for an image, a pose, or a
    /// frame whose clip is not at hand.
    pub footage: Option<Footage>,
}

impl Key {
    /// A key that is no frame of a clip at hand (an image, a pose, a test's picture).
    pub fn new(pixels: Vec<u8>, code: Vec<f32>) -> Self {
        Self { pixels, code, footage: None }
    }

    /// Kept frame `i` of `clip` with the code `code`, and the footage around it.
    pub fn from_clip(clip: &video::Clip, i: usize, code: Vec<f32>) -> Self {
        Self { pixels: clip.frame(i).to_vec(), code, footage: Some(Footage::of(clip, i)) }
    }
}

/// How many kept frames either side of a key its [`Footage`] holds: the frame that far away
/// (or the farthest in the key's segment) measures how the clip moves at the key. Over three
/// frames rather than one, the webcam's irregular frame delivery and the flow's noise average
/// out (on the held-out gaps of the demo and the dev clips three measured better than one or two;
/// `docs/methods.md`).
pub const FOOTAGE_SPAN: usize = 3;

/// A key's place in its clip: its kept index and segment, and the kept frame
/// [`FOOTAGE_SPAN`] before and after it within the segment (nearer at a segment's ends).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Footage {
    pub index: usize,
    pub segment: u32,
    pub before: Option<Neighbour>,
    pub after: Option<Neighbour>,
}

/// A frame beside a key: its pixels (u8 RGB) and how many kept frames away it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighbour {
    pub pixels: Vec<u8>,
    pub distance: usize,
}

impl Footage {
    /// The footage around kept frame `i` of `clip`.
    pub fn of(clip: &video::Clip, i: usize) -> Self {
        let segment = clip.segments[i];
        let same = |j: usize| clip.segments.get(j) == Some(&segment);
        let after = (1..=FOOTAGE_SPAN).rev().find(|&d| same(i + d));
        let before = (1..=FOOTAGE_SPAN.min(i)).rev().find(|&d| same(i - d));
        let neighbour = |j: usize, distance: usize| Neighbour { pixels: clip.frame(j).to_vec(), distance };
        Self { index: i, segment, before: before.map(|d| neighbour(i - d, d)), after: after.map(|d| neighbour(i + d, d)) }
    }

    /// The neighbour on the far side from `other`, the key at the segment's other end: the
    /// footage that leads into (or out of) the segment, never a frame inside it. `None` when the
    /// keys are in different segments, the same frame, or the key has no frame on that side.
    pub fn outside(&self, other: &Footage) -> Option<&Neighbour> {
        if self.segment != other.segment || self.index == other.index {
            return None;
        }
        if other.index > self.index {
            self.before.as_ref()
        } else {
            self.after.as_ref()
        }
    }
}

/// Errors resolving keyframes.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("keyframe {} is out of range: the model was trained on source frames {}..={}", video::number_label(*number), video::number_label(*first), video::number_label(*last))]
    OutOfRange { number: u32, first: u32, last: u32 },
    #[error("keyframe {} is out of range: the clip has source frames {}..={}", video::number_label(*number), video::number_label(*first), video::number_label(*last))]
    NotInClip { number: u32, first: u32, last: u32 },
    #[error(
        "the source clip {} is not the one this model was trained on (frame {} differs); pass the training clip with --video", path.display(), video::number_label(*number)
    )]
    WrongClip { path: PathBuf, number: u32 },
    #[error("cannot find the model's training source `{0}`; pass it with --video")]
    SourceMissing(String),
    #[error(transparent)]
    Video(#[from] video::VideoError),
    #[error("{path}: cannot read the image: {why}")]
    Image { path: PathBuf, why: String },
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Pose(#[from] PoseError),
    #[error("{path}: a pose's reference cannot be another pose")]
    NestedPose { path: PathBuf },
}

/// Where the model's training source is: `explicit` if given, else the stored path resolved
/// against the model's folder, then against the working directory.
pub fn source_path(model_path: &Path, meta: &ModelMeta, explicit: Option<&Path>) -> Result<PathBuf, KeyError> {
    if let Some(p) = explicit {
        return Ok(p.to_path_buf());
    }
    let stored = Path::new(&meta.source.path);
    let beside = model_path.parent().map(|d| d.join(stored));
    beside
        .filter(|p| p.exists())
        .or_else(|| stored.exists().then(|| stored.to_path_buf()))
        .ok_or_else(|| KeyError::SourceMissing(meta.source.path.clone()))
}

/// Source frames decoded past the last key for its [`Footage`].
pub const FOOTAGE_MARGIN: u32 = 16 * FOOTAGE_SPAN as u32;

/// Resolves keyframes. Frame numbers need the source (`source`), decoded up to the largest
/// requested number.
pub fn resolve(model: &Model, keys: &[Keyframe], source: impl FnOnce() -> Result<PathBuf, KeyError>) -> Result<Vec<Key>, KeyError> {
    // A pose stands on its reference key: read the pose files first, so that every frame number
    // (a pose's reference included) is decoded in one pass over the clip.
    let poses: Vec<Option<(PoseFile, Keyframe)>> = keys
        .iter()
        .map(|key| match key {
            Keyframe::Pose(path) => {
                let file = PoseFile::load(path)?;
                let reference = reference_of(&file, path)?;
                Ok(Some((file, reference)))
            }
            _ => Ok(None),
        })
        .collect::<Result<_, KeyError>>()?;
    let plain: Vec<Keyframe> =
        keys.iter().zip(&poses).map(|(k, p)| p.as_ref().map_or_else(|| k.clone(), |(_, reference)| reference.clone())).collect();
    let numbers: Vec<u32> = plain.iter().filter_map(|k| if let Keyframe::Frame(n) = k { Some(*n) } else { None }).collect();
    let (first, last) = model.meta.source_range();
    for &number in &numbers {
        if model.meta.kept_for_number(number).is_none() {
            return Err(KeyError::OutOfRange { number, first, last });
        }
    }
    let clip = match numbers.iter().max() {
        Some(&max) => {
            let path = source()?;
            let mut pre: Preprocess = model.meta.preprocess.clone();
            // A little past the last key, for the footage after it (held repeats take source
            // numbers without adding kept frames).
            pre.range = Some((pre.range.map_or(first, |r| r.0), max.saturating_add(FOOTAGE_MARGIN).min(last)));
            // A file cut short still gives the keys before the cut; one past it is named below.
            Some((video::load_clip_with(&path, &pre, true, OnTruncated::UseReadable, &mut |_, _| true)?, path))
        }
        None => None,
    };
    let poser = if poses.iter().any(Option::is_some) { Some(Poser::new(model)?) } else { None };
    plain
        .iter()
        .zip(&poses)
        .map(|(key, pose)| {
            let key = match key {
                Keyframe::Frame(number) => {
                    let (clip, path) = clip.as_ref().ok_or_else(|| KeyError::SourceMissing(model.meta.source.path.clone()))?;
                    let wrong = || KeyError::WrongClip { path: path.clone(), number: *number };
                    if let Some(truncation) = clip.source.truncation.filter(|t| *number as usize >= t.readable) {
                        return Err(VideoError::PastCut { path: path.clone(), frame: *number, truncation }.into());
                    }
                    let i = model.meta.kept_for_number(*number).ok_or_else(wrong)?;
                    let j = clip.kept_for_number(*number).ok_or_else(wrong)?;
                    let pixels = clip.frame(j).to_vec();
                    if fingerprint(&pixels) != model.meta.hashes[i] {
                        return Err(wrong());
                    }
                    Key { pixels, code: model.code(i).to_vec(), footage: Some(Footage::of(clip, j)) }
                }
                Keyframe::Image(path) => image_key(model, path)?,
                Keyframe::Pose(path) => return Err(KeyError::NestedPose { path: path.clone() }),
            };
            match (pose, &poser) {
                (Some((file, _)), Some(poser)) => Ok(posed(poser, &key, &file.handles, &SolveParams::default())?.0),
                _ => Ok(key),
            }
        })
        .collect()
}

/// Resolves keyframes against a decoded clip alone, before any model is trained: a frame
/// number is the clip's frame (with its footage), an image is cropped and resampled as the clip
/// was; codes are empty, so only what needs no model can draw them
/// ([`crate::inbetween::draw`]).
///
/// # Errors
/// A frame outside the clip (or past the cut of a file cut short), an unreadable image, and a
/// pose key, which is solved for by the manifold ([`ModelError::Untrained`]).
pub fn resolve_in_clip(clip: &video::Clip, keys: &[Keyframe]) -> Result<Vec<Key>, KeyError> {
    let (first, last) = clip.source_range();
    keys.iter()
        .map(|key| match key {
            Keyframe::Frame(number) => {
                if let Some(truncation) = clip.source.truncation.filter(|t| *number as usize >= t.readable) {
                    return Err(VideoError::PastCut { path: clip.source.path.clone(), frame: *number, truncation }.into());
                }
                let i = clip.kept_for_number(*number).ok_or(KeyError::NotInClip { number: *number, first, last })?;
                Ok(Key::from_clip(clip, i, Vec::new()))
            }
            Keyframe::Image(path) => Ok(Key::new(image_pixels(path, &clip.preprocess)?, Vec::new())),
            Keyframe::Pose(_) => Err(ModelError::Untrained("a pose key").into()),
        })
        .collect()
}

/// A key from an image file: cropped and resampled like the training frames, then encoded.
fn image_key(model: &Model, path: &Path) -> Result<Key, KeyError> {
    let pixels = image_pixels(path, &model.meta.preprocess)?;
    let code = model.pca.encode_u8(&pixels);
    Ok(Key::new(pixels, code))
}

/// An image file cropped and resampled as `pre` says.
fn image_pixels(path: &Path, pre: &Preprocess) -> Result<Vec<u8>, KeyError> {
    let img = image::open(path).map_err(|e| KeyError::Image { path: path.to_path_buf(), why: e.to_string() })?.to_rgb8();
    Ok(video::preprocess_image(&img, pre))
}

/// A pose file's reference key; a relative image path is taken from the pose file's folder.
pub fn reference_of(file: &PoseFile, path: &Path) -> Result<Keyframe, KeyError> {
    match file.from.parse::<Keyframe>() {
        Ok(Keyframe::Image(p)) if p.is_relative() => Ok(Keyframe::Image(path.parent().map_or(p.clone(), |d| d.join(&p)))),
        Ok(Keyframe::Pose(_)) => Err(KeyError::NestedPose { path: path.to_path_buf() }),
        Ok(k) => Ok(k),
        Err(e) => Err(PoseError::File { path: path.to_path_buf(), why: format!("its reference key: {e}") }.into()),
    }
}

/// The key `reference` posed by `handles` (the handles not yet dragged are left out): its code
/// solved by `poser`, its pixels the reference warped onto it ([`pose::posed_frame`]).
///
/// # Errors
/// [`PoseError`] for bad handles or a solve that fails.
pub fn posed(poser: &Poser, reference: &Key, handles: &[Handle], params: &SolveParams) -> Result<(Key, Solution), PoseError> {
    let model = poser.model();
    let solution = poser.solve(&reference.code, &pose::active(handles), params)?;
    let pixels = pose::posed_frame(model, &reference.pixels, &reference.code, &solution.code)?;
    Ok((Key::new(pixels, solution.code.clone()), solution))
}

/// The model's whole training clip, decoded and checked frame by frame against the model's
/// fingerprints (needed by detail transfer and evaluation).
pub fn training_clip(model_path: &Path, model: &Model, explicit: Option<&Path>) -> Result<video::Clip, KeyError> {
    let path = source_path(model_path, &model.meta, explicit)?;
    load_training_clip(model, path, &mut |_, _| true)
}

/// Decodes `path` the way `model` was trained (crop, resolution, held frames) and checks every
/// frame's fingerprint: a clip that is not the model's is [`KeyError::WrongClip`]. `progress`
/// as in [`video::load_clip`] (returning `false` cancels).
pub fn load_training_clip(
    model: &Model,
    path: PathBuf,
    progress: &mut dyn FnMut(usize, Option<usize>) -> bool,
) -> Result<video::Clip, KeyError> {
    let detect_held = model.meta.held_to_kept.len() != model.meta.numbers.len();
    // A model trained on the readable part of a file cut short (`--allow-truncated`) still
    // opens on it; one that needs frames past the cut is told so.
    let clip = video::load_clip_with(&path, &model.meta.preprocess, detect_held, OnTruncated::UseReadable, progress)?;
    if let Some(i) = (0..model.meta.hashes.len()).find(|&i| i >= clip.len() || fingerprint(clip.frame(i)) != model.meta.hashes[i]) {
        let number = model.meta.numbers[i];
        if let Some(truncation) = clip.source.truncation.filter(|_| i >= clip.len()) {
            return Err(VideoError::PastCut { path, frame: number, truncation }.into());
        }
        return Err(KeyError::WrongClip { path, number });
    }
    if clip.len() != model.meta.hashes.len() {
        return Err(KeyError::WrongClip { path, number: clip.numbers.get(model.meta.hashes.len()).copied().unwrap_or(0) });
    }
    Ok(clip)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The footage around a key stays in its segment, is nearer at a segment's ends, and the
    /// neighbour used for a segment between two keys is the one on the far side from the other
    /// key, never a frame between them.
    #[test]
    fn footage_stays_in_its_segment_and_outside_the_keys_span() {
        // 12 frames of 2×2, frame i filled with i; segments 0 (frames 0…7) and 1 (8…11).
        let pixels: Vec<u8> = (0..12u8).flat_map(|i| [i; 12]).collect();
        let mut clip = video::Clip::in_memory(2, pixels, "two segments");
        clip.segments = (0..12).map(|i| u32::from(i >= 8)).collect();
        let at = |i: usize| Footage::of(&clip, i);
        let (f1, f5, f7, f9) = (at(1), at(5), at(7), at(9));
        let dist = |n: &Option<Neighbour>| n.as_ref().map(|n| (n.pixels[0], n.distance));
        assert_eq!((dist(&f1.before), dist(&f1.after)), (Some((0, 1)), Some((4, FOOTAGE_SPAN))));
        assert_eq!((dist(&f5.before), dist(&f5.after)), (Some((2, 3)), Some((7, 2))));
        assert_eq!((dist(&f7.before), dist(&f7.after)), (Some((4, 3)), None));
        assert_eq!((dist(&f9.before), dist(&f9.after)), (Some((8, 1)), Some((11, 2))));
        assert_eq!(at(0).before, None);
        // Key 1 before key 5: 1 looks back (frame 0), 5 looks ahead (frame 7); reversed, the
        // other way round.
        assert_eq!(f1.outside(&f5).map(|n| n.pixels[0]), Some(0));
        assert_eq!(f5.outside(&f1).map(|n| n.pixels[0]), Some(7));
        assert_eq!(f5.outside(&at(7)).map(|n| n.pixels[0]), Some(2));
        assert_eq!(f7.outside(&f5), None, "frame 7 is the segment's last");
        // Across segments, or to itself: nothing.
        assert_eq!(f5.outside(&f9), None);
        assert_eq!(f5.outside(&f5), None);
    }

    #[test]
    fn keyframe_parsing() {
        assert_eq!("12".parse::<Keyframe>(), Ok(Keyframe::Frame(12)));
        assert_eq!("a/b.png".parse::<Keyframe>(), Ok(Keyframe::Image("a/b.png".into())));
        assert_eq!("p/up.JSON".parse::<Keyframe>(), Ok(Keyframe::Pose("p/up.JSON".into())));
        assert!("abc".parse::<Keyframe>().is_err());
    }
}
