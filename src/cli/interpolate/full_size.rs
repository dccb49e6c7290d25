//! `chad interpolate --size`: the default warp's in-betweens drawn at the output size (the
//! crop's own size and shape in the source, or one given of that shape), the keys taken from
//! the source at that size rather than scaled up from the model's. The motion is computed at the
//! model's resolution and scaled up ([`chad::path::sized`]). So far only the default warp on
//! straight and footage paths is drawn this way.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;

use chad::image_buf::PlanarRef;
use chad::inbetween::warp::WarpOptions;
use chad::inbetween::{Method, Structure};
use chad::keys::{Key, Keyframe};
use chad::path::{sized, KeyAt, SegmentPlan, TimedKey};
use chad::pixels::SequenceNames;
use chad::video;

use super::Drawn;

pub use chad::path::sized::{OutputSize, Source};

/// What the frames at the output size are drawn from: the source, the keys at the model's size
/// (`res`) with their plans, and how.
pub struct Job<'a> {
    pub source: Source<'a>,
    /// The model (none: drawn from the video alone).
    pub model: Option<&'a chad::model::Model>,
    pub spec: &'a [KeyAt],
    pub timed: &'a [TimedKey],
    pub plans: &'a [SegmentPlan],
    pub res: usize,
    /// The method and its settings, the backend and the training clip: what the model's size
    /// draws with too.
    pub how: &'a chad::path::Render<'a>,
}

/// Where the frames drawn at the output size go: a [`chad::pixels::PngSequence`], one PNG at a
/// time as they are drawn, so that a full-size animation is never held in memory, and published
/// only when whole: every frame from the first key's time to the last, the two keys left out
/// with `trim`.
pub struct Output {
    folder: PathBuf,
    names: SequenceNames,
    total: usize,
    trim: bool,
    next: usize,
    seq: Option<chad::pixels::PngSequence>,
}

impl Output {
    pub fn new(folder: &Path, prefix: &str, total: usize, trim: bool) -> Self {
        let names = SequenceNames::numbered(prefix, total.saturating_sub(if trim { 2 } else { 0 }));
        Self { folder: folder.to_path_buf(), names, total, trim, next: 0, seq: None }
    }

    /// Writes the next frame, unless it is a key left out; the sequence takes the first
    /// frame's size.
    fn emit(&mut self, frame: PlanarRef<'_>) -> anyhow::Result<()> {
        let i = self.next;
        self.next += 1;
        if self.trim && (i == 0 || i + 1 == self.total) {
            return Ok(());
        }
        let size = (frame.h(), frame.w());
        let seq = self.seq.get_or_insert_with(|| chad::pixels::PngSequence::new(&self.folder, self.names.clone(), size));
        seq.emit(frame).with_context(|| format!("writing frames to {}", self.folder.display()))
    }

    /// Moves the frames written into the folder: how many.
    ///
    /// # Errors
    /// A file cannot be moved.
    pub fn publish(self) -> anyhow::Result<usize> {
        let folder = self.folder.display().to_string();
        Ok(self
            .seq
            .map(chad::pixels::PngSequence::publish)
            .transpose()
            .with_context(|| format!("writing frames to {folder}"))?
            .map_or(0, |f| f.len()))
    }
}

/// Refuses, before anything is decoded, what is drawn at the model's size only so far: a
/// method other than the default warp, the generator's frames and detail transfer onto either
/// (by the rule the editor's preview and export follow, [`sized::method_unsized`]).
///
/// # Errors
/// Named, with what to do instead.
pub fn check(method: Method, structure: Structure, warp: &WarpOptions) -> anyhow::Result<()> {
    // Whether detail has the model and its clip is found later; here what the flags say.
    match sized::method_unsized((method, structure), warp, true, None) {
        Some(why) => anyhow::bail!("--size: {why}; leave out --size for the model's size"),
        None => Ok(()),
    }
}

/// The size to draw at, `None` for the model's: `given` (`--size`), or without it the source's (the crop's own size and
/// shape, as the editor's export), where the method, every key and every segment can be drawn
/// there; else `None`, the model's size, with a note on stderr that says why.
pub fn size_for(given: Option<OutputSize>, job: &Job) -> Option<OutputSize> {
    match given {
        // The model's square, drawn by the model's own pipeline for every method.
        Some(OutputSize::Model) => return None,
        Some(size) => return Some(size),
        None => {}
    }
    match why_not_at_size(job) {
        None => Some(OutputSize::Source),
        Some(why) => {
            eprintln!("note: drawn at the model's size ({0}²), not the footage's: {why}", job.res);
            None
        }
    }
}

/// Why `job` cannot be drawn at the output size, or `None`.
fn why_not_at_size(job: &Job) -> Option<String> {
    if check(job.how.method, job.how.detail.structure, &job.how.warp).is_err() {
        return Some(format!("{} is drawn at the model's size only so far", job.how.method.label()));
    }
    if let Some((i, why)) = unsized_segment(job) {
        return Some(format!("segment {}: {why}", i + 1));
    }
    job.spec.iter().find_map(|k| match &k.key {
        Keyframe::Image(path) => match image::image_dimensions(path) {
            Ok(dims) if dims == job.source.frame => None,
            _ => Some(format!("the image key {} is not a frame of the video's size", path.display())),
        },
        Keyframe::Pose(_) => pose_reference(&k.key).err().map(|e| e.to_string()),
        Keyframe::Frame(_) => None,
    })
}

/// The first segment of `job` drawn at the model's size only, and why.
fn unsized_segment(job: &Job) -> Option<(usize, sized::Unsized)> {
    let footage = job.source.footage.is_some();
    job.plans.iter().enumerate().find_map(|(i, p)| {
        sized::unsized_reason((job.how.method, job.how.detail.structure), &job.how.warp, p, footage, job.model).map(|w| (i, w))
    })
}

/// Every frame from the first key's time to the last at `size`, written into `out` as each is
/// drawn.
///
/// # Errors
/// A method, motion, path or key that is drawn at the model's size only (named, with what to
/// use instead), an unreadable source or image.
pub fn draw(job: &Job, size: OutputSize, out: &mut Output) -> anyhow::Result<Drawn> {
    check(job.how.method, job.how.detail.structure, &job.how.warp)?;
    if let Some((i, why)) = unsized_segment(job) {
        anyhow::bail!("--size: segment {}: {why}; leave out --size, or give --path linear", i + 1);
    }
    let (_, _, cw, ch) = video::crop_area(job.source.crop, job.source.frame.0, job.source.frame.1);
    let (w, h) = size.resolve((cw, ch), job.res as u32).map_err(|e| anyhow::anyhow!("--{e}"))?;
    let (full, nodes) = full_size_keys(job, job.source.frame, (w, h))?;
    let size = (h as usize, w as usize);
    let planar = |k: &Key| chad::pixels::planar_sized(&k.pixels, size);
    out.emit(planar(&full[0]).view())?;
    let d = chad::path::Drawer { model: job.model, res: job.res, how: job.how };
    for (i, plan) in job.plans.iter().enumerate() {
        let (a, b) = (&job.timed[i].key, &job.timed[i + 1].key);
        let at = chad::path::At::Size(sized::FromSource { source: &job.source, size, full: &nodes, keys: (&full[i], &full[i + 1]) });
        let mut failed = None;
        chad::path::segment(&d, (a, b), plan, at, &mut |frame| match out.emit(frame.pixels.view()) {
            Ok(()) => true,
            Err(e) => {
                failed = Some(e);
                false
            }
        })
        .with_context(|| format!("segment {}", i + 1))?;
        if let Some(e) = failed {
            return Err(e);
        }
        out.emit(planar(&full[i + 1]).view())?;
    }
    Ok(Drawn::Written)
}

/// The keys in order, and the real frames the footage paths pass (source frame number → key),
/// at `(width, height)`: cropped from the source's own frames (`source` pixels large; an image
/// key must be that size too), decoded in one pass, never scaled up from the model's.
fn full_size_keys(job: &Job, source: (u32, u32), size: (u32, u32)) -> anyhow::Result<(Vec<Key>, HashMap<u32, Key>)> {
    // A pose key is drawn on its reference frame, cut at the output size too.
    let references: Vec<Option<u32>> = job.spec.iter().map(|k| pose_reference(&k.key)).collect::<anyhow::Result<_>>()?;
    let frames = job.spec.iter().filter_map(|k| if let Keyframe::Frame(f) = k.key { Some(f) } else { None });
    let numbers: Vec<u32> = frames.chain(references.iter().flatten().copied()).chain(job.source.nodes(job.plans)).collect();
    let pictures = job.source.keys(&numbers, size).with_context(|| format!("reading {}", job.source.video.display()))?;
    let keys = job
        .spec
        .iter()
        .zip(job.timed.iter())
        .zip(&references)
        .map(|((k, timed), reference)| match &k.key {
            Keyframe::Frame(f) => pictures.get(f).cloned().with_context(|| format!("source frame {f} could not be read at full size")),
            Keyframe::Image(path) => {
                let picture = image::open(path).with_context(|| format!("reading {}", path.display()))?.to_rgb8();
                anyhow::ensure!(
                    picture.dimensions() == source,
                    "--size: the image key {} is {}×{}, the video's frames {}×{}: at the output size an image key must be a frame of the video's size",
                    path.display(),
                    picture.width(),
                    picture.height(),
                    source.0,
                    source.1
                );
                Ok(Key::new(video::crop_resampled(&picture, job.source.crop, size), Vec::new()))
            }
            Keyframe::Pose(path) => {
                let (model, f) = (job.model.context("--size: a pose key needs the model")?, reference.unwrap_or_default());
                let picture = pictures.get(&f).with_context(|| format!("source frame {f} could not be read at full size"))?;
                let z_ref = model.meta.kept_for_number(f).map(|i| model.code(i)).context("the pose's reference frame is not in the model")?;
                let (w, h) = size;
                let pixels = chad::pose::posed_frame_sized(model, &picture.pixels, (h as usize, w as usize), z_ref, &timed.key.code)
                    .with_context(|| format!("drawing the pose {} at the output size", path.display()))?;
                Ok(Key::new(pixels, timed.key.code.clone()))
            }
        })
        .collect::<anyhow::Result<_>>()?;
    Ok((keys, pictures))
}

/// A pose key's reference frame, or `None` for another key. A pose on an image key is drawn
/// at the model's size only.
fn pose_reference(key: &Keyframe) -> anyhow::Result<Option<u32>> {
    let Keyframe::Pose(path) = key else { return Ok(None) };
    let file = chad::pose::PoseFile::load(path).with_context(|| format!("reading {}", path.display()))?;
    match chad::keys::reference_of(&file, path)? {
        Keyframe::Frame(f) => Ok(Some(f)),
        _ => anyhow::bail!("--size: a pose on an image key is drawn at the model's size only so far; leave out --size"),
    }
}
