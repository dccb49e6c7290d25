//! `chad interpolate --size`: the default warp's in-betweens drawn at the output size (the
//! crop's own size in the source, or one given), the keys taken from the source at that size
//! rather than scaled up from the model's. The motion is computed at the model's resolution and
//! scaled up ([`warp::at_size`]). So far the crop is square, so is the output, and only the
//! default warp on straight paths is drawn this way.

use std::path::Path;

use anyhow::Context;

use chad::inbetween::warp::{self, MotionKind, WarpOptions};
use chad::inbetween::Method;
use chad::keys::{Key, Keyframe};
use chad::path::{KeyAt, PathKind, SegmentPlan, TimedKey};
use chad::video::{self, Crop};

/// `--size`: the side of the output frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputSize {
    /// The crop's own side in source pixels.
    Source,
    /// A given side.
    Side(u32),
}

impl std::str::FromStr for OutputSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected `source`, a side N or a square size NxN");
        if s == "source" {
            return Ok(Self::Source);
        }
        let side = match s.split_once(['x', 'X']) {
            Some((w, h)) => {
                let (w, h) = (w.parse::<u32>().map_err(|_| bad())?, h.parse::<u32>().map_err(|_| bad())?);
                if w != h {
                    return Err(format!("`{s}`: the crop is square, so is the output: give NxN (rectangles come with rectangular crops)"));
                }
                w
            }
            None => s.parse().map_err(|_| bad())?,
        };
        match side {
            16..=8192 => Ok(Self::Side(side)),
            _ => Err(format!("`{s}`: the side must be 16 to 8192 pixels")),
        }
    }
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
}

/// Every frame from the first key's time to the last at `size` (planar f32), and their side.
///
/// # Errors
/// A method, motion, path or key that is drawn at the model's size only (named, with what to
/// use instead), an unreadable source or image.
pub fn draw(job: &Job, size: OutputSize) -> anyhow::Result<(Vec<Vec<f32>>, usize)> {
    anyhow::ensure!(
        job.method == Method::Warp && job.warp.motion.kind() == MotionKind::Flow,
        "--size: only the default warp (--method warp, --motion flow) is drawn at the output size so far; leave out --size for the model's size"
    );
    if let Some(i) = job.plans.iter().position(|p| p.kind != PathKind::Linear) {
        anyhow::bail!(
            "--size: segment {}: its {} path is drawn at the model's size only so far ({}); leave out --size, or give --path linear",
            i + 1,
            job.plans[i].kind,
            job.plans[i].reason.describe()
        );
    }
    let info = video::survey_source(job.video).with_context(|| format!("reading {}", job.video.display()))?;
    let (_, _, side) = video::crop_rect(job.crop, info.width, info.height);
    let n = match size {
        OutputSize::Source => side,
        OutputSize::Side(n) => n,
    };
    let full = full_keys(job, n)?;
    let n = n as usize;
    let mut frames = vec![chad::pixels::planar(&full[0].pixels, n)];
    for (i, plan) in job.plans.iter().enumerate() {
        let (a, b) = (&job.timed[i].key, &job.timed[i + 1].key);
        let codes = plan.code_rows(a.code.len());
        let span = chad::inbetween::Span { a, b, codes: &codes, ts: &plan.weights };
        let drawn = warp::at_size(&span, job.res, (&full[i], &full[i + 1]), n, job.backend, &job.warp, &job.warp.flow_params())
            .with_context(|| format!("segment {}", i + 1))?;
        frames.extend(drawn);
        frames.push(chad::pixels::planar(&full[i + 1].pixels, n));
    }
    Ok((frames, n))
}

/// The keys at `n × n`, cropped from the source's own frames (or the key's image) as the
/// model's are, never scaled up from them.
fn full_keys(job: &Job, n: u32) -> anyhow::Result<Vec<Key>> {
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
            Ok(Key::new(video::crop_resampled(&picture, job.crop, n), Vec::new()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_rectangles_are_refused_for_square_crops() {
        assert_eq!("source".parse(), Ok(OutputSize::Source));
        assert_eq!("480".parse(), Ok(OutputSize::Side(480)));
        assert_eq!("1080x1080".parse(), Ok(OutputSize::Side(1080)));
        assert!("1920x1080".parse::<OutputSize>().is_err_and(|e| e.contains("square")));
        assert!("8".parse::<OutputSize>().is_err() && "big".parse::<OutputSize>().is_err());
    }
}
