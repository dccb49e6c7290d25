//! Resolving keyframes against a model: a frame number is looked up in the model's own
//! training source (decoded only as far as needed and checked against the fingerprints in the
//! model file, so a model from another clip is refused); an image file is cropped and
//! resampled like the training frames and projected with the PCA encoder; a pose file (JSON,
//! `chad pose --save`) is its reference key with handles, solved for its code ([`posed`]).

use std::path::{Path, PathBuf};

use crate::model::{Model, ModelError, ModelMeta};
use crate::pose::{self, Handle, PoseError, PoseFile, Poser, Solution, SolveParams};
use crate::video::{self, fingerprint, Preprocess};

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
#[error("`{0}` is neither a frame number, an image file name nor a pose file (.json)")]
pub struct KeyParseError(pub String);

impl std::str::FromStr for Keyframe {
    type Err = KeyParseError;
    fn from_str(s: &str) -> Result<Self, KeyParseError> {
        match s.parse::<u32>() {
            Ok(n) => Ok(Self::Frame(n)),
            Err(_) if Path::new(s).extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) => Ok(Self::Pose(PathBuf::from(s))),
            Err(_) if Path::new(s).extension().is_some() => Ok(Self::Image(PathBuf::from(s))),
            Err(_) => Err(KeyParseError(s.to_string())),
        }
    }
}

/// A keyframe ready to interpolate: its pixels (u8 RGB, model resolution) and its code.
#[derive(Debug, Clone)]
pub struct Key {
    pub pixels: Vec<u8>,
    pub code: Vec<f32>,
}

/// Errors resolving keyframes.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("keyframe {number} is out of range: the model was trained on source frames {first}..={last}")]
    OutOfRange { number: u32, first: u32, last: u32 },
    #[error(
        "the source clip {path} is not the one this model was trained on (frame {number} differs); pass the training clip with --video"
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
            pre.range = Some((pre.range.map_or(first, |r| r.0), max));
            Some((video::load_clip(&path, &pre, true, &mut |_, _| true)?, path))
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
                    let i = model.meta.kept_for_number(*number).ok_or_else(wrong)?;
                    let j = clip.kept_for_number(*number).ok_or_else(wrong)?;
                    let pixels = clip.frame(j).to_vec();
                    if fingerprint(&pixels) != model.meta.hashes[i] {
                        return Err(wrong());
                    }
                    Key { pixels, code: model.code(i).to_vec() }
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

/// A key from an image file: cropped and resampled like the training frames, then encoded.
fn image_key(model: &Model, path: &Path) -> Result<Key, KeyError> {
    let img = image::open(path).map_err(|e| KeyError::Image { path: path.to_path_buf(), why: e.to_string() })?.to_rgb8();
    let pixels = video::preprocess_image(&img, &model.meta.preprocess);
    let code = model.pca.encode_u8(&pixels);
    Ok(Key { pixels, code })
}

/// A pose file's reference key; a relative image path is taken from the pose file's folder.
fn reference_of(file: &PoseFile, path: &Path) -> Result<Keyframe, KeyError> {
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
    Ok((Key { pixels, code: solution.code.clone() }, solution))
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
    let clip = video::load_clip(&path, &model.meta.preprocess, detect_held, progress)?;
    if let Some(i) = (0..model.meta.hashes.len()).find(|&i| i >= clip.len() || fingerprint(clip.frame(i)) != model.meta.hashes[i]) {
        return Err(KeyError::WrongClip { path, number: model.meta.numbers[i] });
    }
    if clip.len() != model.meta.hashes.len() {
        return Err(KeyError::WrongClip { path, number: clip.numbers.get(model.meta.hashes.len()).copied().unwrap_or(0) });
    }
    Ok(clip)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframe_parsing() {
        assert_eq!("12".parse::<Keyframe>(), Ok(Keyframe::Frame(12)));
        assert_eq!("a/b.png".parse::<Keyframe>(), Ok(Keyframe::Image("a/b.png".into())));
        assert_eq!("p/up.JSON".parse::<Keyframe>(), Ok(Keyframe::Pose("p/up.JSON".into())));
        assert!("abc".parse::<Keyframe>().is_err());
    }
}
