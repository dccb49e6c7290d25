//! Resolving keyframes against a model: a frame number is looked up in the model's own
//! training source (decoded only as far as needed and checked against the fingerprints in the
//! model file, so a model from another clip is refused); an image file is cropped and
//! resampled like the training frames and projected with the PCA encoder.

use std::path::{Path, PathBuf};

use crate::model::{Model, ModelError, ModelMeta};
use crate::video::{self, fingerprint, Preprocess};

/// A keyframe: a frame of the training source, or a picture to project with the PCA.
#[derive(Debug, Clone, PartialEq)]
pub enum Keyframe {
    /// A source frame number (file-name number for folders, 0-based index for videos).
    Frame(u32),
    /// An image file.
    Image(PathBuf),
}

/// A keyframe argument that is neither a frame number nor an image file name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is neither a frame number nor an image file name")]
pub struct KeyParseError(pub String);

impl std::str::FromStr for Keyframe {
    type Err = KeyParseError;
    fn from_str(s: &str) -> Result<Self, KeyParseError> {
        match s.parse::<u32>() {
            Ok(n) => Ok(Self::Frame(n)),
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
    let numbers: Vec<u32> = keys.iter().filter_map(|k| if let Keyframe::Frame(n) = k { Some(*n) } else { None }).collect();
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
    keys.iter()
        .map(|key| match key {
            Keyframe::Frame(number) => {
                let (clip, path) = clip.as_ref().ok_or_else(|| KeyError::SourceMissing(model.meta.source.path.clone()))?;
                let wrong = || KeyError::WrongClip { path: path.clone(), number: *number };
                let i = model.meta.kept_for_number(*number).ok_or_else(wrong)?;
                let j = clip.kept_for_number(*number).ok_or_else(wrong)?;
                let pixels = clip.frame(j).to_vec();
                if fingerprint(&pixels) != model.meta.hashes[i] {
                    return Err(wrong());
                }
                Ok(Key { pixels, code: model.code(i).to_vec() })
            }
            Keyframe::Image(path) => {
                let img = image::open(path).map_err(|e| KeyError::Image { path: path.clone(), why: e.to_string() })?.to_rgb8();
                let pixels = video::preprocess_image(&img, &model.meta.preprocess);
                let code = model.pca.encode_u8(&pixels);
                Ok(Key { pixels, code })
            }
        })
        .collect()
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
        assert!("abc".parse::<Keyframe>().is_err());
    }
}
