//! `chad interpolate --size`: the default warp's in-betweens drawn at the output size (the
//! crop's own size and shape in the source, or one given of that shape), the keys taken from
//! the source at that size rather than scaled up from the model's. The motion is computed at the
//! model's resolution and scaled up, each axis by its own factor ([`warp::at_size`]). So far
//! only the default warp on straight paths is drawn this way.

use std::path::Path;

use anyhow::Context;

use chad::inbetween::warp::{self, MotionKind, WarpOptions};
use chad::inbetween::Method;
use chad::keys::{Key, Keyframe};
use chad::path::{KeyAt, PathKind, SegmentPlan, TimedKey};
use chad::video::{self, Crop};

use super::Drawn;

/// `--size`: the size of the output frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputSize {
    /// The crop's own size in source pixels.
    Source,
    /// A given width and height (N: a square).
    Size(u32, u32),
}

impl std::str::FromStr for OutputSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected `source`, WxH or N (NxN)");
        if s == "source" {
            return Ok(Self::Source);
        }
        let (w, h) = match s.split_once(['x', 'X']) {
            Some((w, h)) => (w.parse::<u32>().map_err(|_| bad())?, h.parse::<u32>().map_err(|_| bad())?),
            None => {
                let n = s.parse::<u32>().map_err(|_| bad())?;
                (n, n)
            }
        };
        match (w, h) {
            (16..=8192, 16..=8192) => Ok(Self::Size(w, h)),
            _ => Err(format!("`{s}`: width and height must be 16 to 8192 pixels")),
        }
    }
}

/// The output's `(width, height)`: the crop's own (`cw × ch`), or the one asked for, which
/// must have the crop's shape (within a pixel's rounding) so that nothing is stretched.
fn output_size(size: OutputSize, (cw, ch): (u32, u32)) -> anyhow::Result<(u32, u32)> {
    let (w, h) = match size {
        OutputSize::Source => return Ok((cw, ch)),
        OutputSize::Size(w, h) => (w, h),
    };
    // w/h against cw/ch, as far apart as rounding one side to whole pixels can make them.
    let off = (f64::from(w) * f64::from(ch) - f64::from(h) * f64::from(cw)).abs();
    let slack = f64::from(cw.max(ch)) * 1.01;
    anyhow::ensure!(
        off <= slack,
        "--size {w}x{h}: the crop is {cw}×{ch}; give a size of its shape (e.g. {}x{}), or `source`",
        (f64::from(cw) * f64::from(h) / f64::from(ch)).round(),
        h
    );
    Ok((w, h))
}

/// What the frames at the output size are drawn from: the source and its crop, the keys at
/// the model's size (`res`) with their plans, and how.
pub struct Job<'a> {
    pub video: &'a Path,
    pub crop: &'a Crop,
    pub spec: &'a [KeyAt],
    /// The source frame a source frame number shows: itself, or the frame a held repeat
    /// repeats (the one the model's key is).
    pub shown: &'a dyn Fn(u32) -> u32,
    pub timed: &'a [TimedKey],
    pub plans: &'a [SegmentPlan],
    pub res: usize,
    pub method: Method,
    pub warp: WarpOptions,
    pub backend: &'a chad::gpu::Backend,
    /// The model and its training clip, for footage paths (their hops' real frames).
    pub footage: Option<(&'a chad::model::Model, &'a chad::video::Clip)>,
}

impl<'a> Job<'a> {
    /// The job of the keys `spec` (resolved as `timed`, planned as `plans`) from `video`.
    #[allow(clippy::too_many_arguments, reason = "each is one of the job's fields, named at the call")]
    pub fn new(
        video: &'a Path,
        crop: &'a Crop,
        shown: &'a dyn Fn(u32) -> u32,
        (spec, timed, plans): (&'a [KeyAt], &'a [TimedKey], &'a [SegmentPlan]),
        res: usize,
        method: Method,
        warp: WarpOptions,
        backend: &'a chad::gpu::Backend,
    ) -> Self {
        Self { video, crop, spec, shown, timed, plans, res, method, warp, backend, footage: None }
    }
}

/// Every frame from the first key's time to the last at `size` (planar f32), and their
/// `(height, width)`.
///
/// # Errors
/// A method, motion, path or key that is drawn at the model's size only (named, with what to
/// use instead), an unreadable source or image.
pub fn draw(job: &Job, size: OutputSize) -> anyhow::Result<Drawn> {
    anyhow::ensure!(
        job.method == Method::Warp && job.warp.motion.kind() == MotionKind::Flow,
        "--size: only the default warp (--method warp, --motion flow) is drawn at the output size so far; leave out --size for the model's size"
    );
    let drawable = |p: &SegmentPlan| p.kind == PathKind::Linear || (p.kind == PathKind::Footage && job.footage.is_some());
    if let Some(i) = job.plans.iter().position(|p| !drawable(p)) {
        anyhow::bail!(
            "--size: segment {}: its {} path is drawn at the model's size only so far ({}); leave out --size, or give --path linear",
            i + 1,
            job.plans[i].kind,
            job.plans[i].reason.describe()
        );
    }
    let info = video::survey_source(job.video).with_context(|| format!("reading {}", job.video.display()))?;
    let (_, _, cw, ch) = video::crop_area(job.crop, info.width, info.height);
    let (w, h) = output_size(size, (cw, ch))?;
    let full = full_keys(job, (w, h))?;
    let nodes = footage_nodes(job, (w, h))?;
    let size = (h as usize, w as usize);
    let planar = |k: &Key| chad::pixels::planar_sized(&k.pixels, size).into_vec();
    let mut frames = vec![planar(&full[0])];
    for (i, plan) in job.plans.iter().enumerate() {
        let (a, b) = (&job.timed[i].key, &job.timed[i + 1].key);
        let codes = plan.code_rows(a.code.len());
        let (model, clip) = job.footage.map_or((None, None), |(m, c)| (Some(m), Some(c)));
        // One span from key to key, or on a footage path one per hop between real frames: the
        // path's node p is key A (0), key B (last) or training frame via[p], at full size too.
        let spans = chad::path::spans(model, clip, a, b, plan)?;
        let last = plan.via.len().saturating_sub(1);
        let node = |p: usize| match p {
            0 => &full[i],
            p if p == last => &full[i + 1],
            p => &nodes[&plan.via[p]],
        };
        let ends = |j: usize| plan.hops.get(j).map_or((&full[i], &full[i + 1]), |h| (node(h.from), node(h.from + 1)));
        for (j, (ka, kb, range)) in spans.iter().enumerate() {
            let span = chad::inbetween::Span { a: ka, b: kb, codes: &codes[range.clone()], ts: &plan.weights[range.clone()] };
            let drawn = warp::at_size(&span, job.res, ends(j), size, job.backend, &job.warp, &job.warp.flow_params())
                .with_context(|| format!("segment {}", i + 1))?;
            frames.extend(drawn);
        }
        frames.push(planar(&full[i + 1]));
    }
    Ok((frames, size))
}

/// The real frames the footage paths pass (training frame index → its key at `(width,
/// height)`), cropped from the source's own frames.
fn footage_nodes(job: &Job, size: (u32, u32)) -> anyhow::Result<std::collections::HashMap<usize, Key>> {
    let Some((_, clip)) = job.footage else { return Ok(std::collections::HashMap::new()) };
    let mut wanted: Vec<usize> = job.plans.iter().filter(|p| p.kind == PathKind::Footage).flat_map(|p| p.passes(clip.len())).collect();
    wanted.sort_unstable();
    wanted.dedup();
    let numbers: Vec<u32> = wanted.iter().map(|&j| clip.numbers[j]).collect();
    let pictures = video::source_pictures(job.video, &numbers).with_context(|| format!("reading {}", job.video.display()))?;
    wanted
        .iter()
        .zip(&numbers)
        .map(|(&j, n)| {
            let picture = pictures.get(n).with_context(|| format!("source frame {n} could not be read at full size"))?;
            Ok((j, Key::new(video::crop_resampled(picture, job.crop, size), Vec::new())))
        })
        .collect()
}

/// The keys at `(width, height)`, cropped from the source's own frames (or the key's image) as
/// the model's are, never scaled up from them.
fn full_keys(job: &Job, size: (u32, u32)) -> anyhow::Result<Vec<Key>> {
    let numbers: Vec<u32> =
        job.spec.iter().filter_map(|k| if let Keyframe::Frame(f) = k.key { Some((job.shown)(f)) } else { None }).collect();
    let pictures = video::source_pictures(job.video, &numbers).with_context(|| format!("reading {}", job.video.display()))?;
    job.spec
        .iter()
        .map(|k| {
            let picture = match &k.key {
                Keyframe::Frame(f) => {
                    let f = (job.shown)(*f);
                    pictures.get(&f).cloned().with_context(|| format!("source frame {f} could not be read at full size"))?
                }
                Keyframe::Image(path) => image::open(path).with_context(|| format!("reading {}", path.display()))?.to_rgb8(),
                Keyframe::Pose(_) => anyhow::bail!("--size: a pose key is drawn at the model's size only so far"),
            };
            Ok(Key::new(video::crop_resampled(&picture, job.crop, size), Vec::new()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_must_have_the_crops_shape() {
        assert_eq!("source".parse(), Ok(OutputSize::Source));
        assert_eq!("480".parse(), Ok(OutputSize::Size(480, 480)));
        assert_eq!("1920x1080".parse(), Ok(OutputSize::Size(1920, 1080)));
        assert!("8".parse::<OutputSize>().is_err() && "big".parse::<OutputSize>().is_err());
        let crop = (1920, 1080);
        assert_eq!(output_size(OutputSize::Source, crop).ok(), Some(crop));
        assert_eq!(output_size(OutputSize::Size(1280, 720), crop).ok(), Some((1280, 720)));
        assert_eq!(output_size(OutputSize::Size(853, 480), crop).ok(), Some((853, 480)), "rounding one side is no stretch");
        let err = output_size(OutputSize::Size(1080, 1080), crop).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("1920×1080") && err.contains("1920x1080"), "{err}");
    }
}
