//! `chad interpolate --size`: the default warp's in-betweens drawn at the output size (the
//! crop's own size and shape in the source, or one given of that shape), the keys taken from
//! the source at that size rather than scaled up from the model's. The motion is computed at the
//! model's resolution and scaled up, each axis by its own factor ([`warp::at_size`]). So far
//! only the default warp on straight paths is drawn this way.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;

use chad::inbetween::warp::{self, MotionKind, WarpOptions};
use chad::inbetween::Method;
use chad::keys::{Key, Keyframe};
use chad::path::{KeyAt, PathKind, SegmentPlan, TimedKey};
use chad::pixels::SequenceNames;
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
        OutputSize::Source => {
            anyhow::ensure!(
                cw >= 16 && ch >= 16,
                "--size source: the crop is {cw}×{ch} in the video, too small to draw (16 pixels a side at least)"
            );
            return Ok((cw, ch));
        }
        OutputSize::Size(w, h) => (w, h),
    };
    // The crop's shape: one side is the other's in the crop's ratio, rounded to a pixel.
    let (cw, ch) = (f64::from(cw), f64::from(ch));
    let (fits_w, fits_h) = ((f64::from(h) * cw / ch).round(), (f64::from(w) * ch / cw).round());
    if f64::from(w) == fits_w || f64::from(h) == fits_h {
        return Ok((w, h));
    }
    let (sw, sh) = if (16.0..=8192.0).contains(&fits_w) { (fits_w, f64::from(h)) } else { (f64::from(w), fits_h) };
    anyhow::bail!("--size {w}x{h}: the crop is {cw}×{ch}; give a size of its shape (e.g. {sw}x{sh}), or `source`")
}

/// Where the full-size pictures come from: the source, its frame size and its crop, which frame a source frame
/// number shows, and for footage paths the model and its training clip (their hops' real
/// frames).
pub struct Source<'a> {
    pub video: &'a Path,
    /// The source's frame size in pixels (what the crop is cut from).
    pub frame: (u32, u32),
    pub crop: &'a Crop,
    /// The source frame a source frame number shows: itself, or the frame a held repeat
    /// repeats (the one the model's key is).
    pub shown: &'a dyn Fn(u32) -> u32,
    pub footage: Option<(&'a chad::model::Model, &'a chad::video::Clip)>,
}

/// What the frames at the output size are drawn from: the source, the keys at the model's size
/// (`res`) with their plans, and how.
pub struct Job<'a> {
    pub source: Source<'a>,
    pub spec: &'a [KeyAt],
    pub timed: &'a [TimedKey],
    pub plans: &'a [SegmentPlan],
    pub res: usize,
    pub method: Method,
    pub warp: WarpOptions,
    pub backend: &'a chad::gpu::Backend,
}

/// Where the frames drawn at the output size go: one PNG at a time as they are drawn (each
/// written atomically), so that a full-size animation is never held in memory: every frame from
/// the first key's time to the last, the two keys left out with `trim`.
pub struct Output {
    folder: PathBuf,
    names: SequenceNames,
    total: usize,
    trim: bool,
    next: usize,
    pub written: Vec<PathBuf>,
}

impl Output {
    pub fn new(folder: &Path, prefix: &str, total: usize, trim: bool) -> Self {
        let names = SequenceNames::numbered(prefix, total.saturating_sub(if trim { 2 } else { 0 }));
        Self { folder: folder.to_path_buf(), names, total, trim, next: 0, written: Vec::new() }
    }

    /// Writes the next frame (`(height, width)`), unless it is a key left out.
    fn emit(&mut self, frame: &[f32], size: (usize, usize)) -> anyhow::Result<()> {
        let i = self.next;
        self.next += 1;
        if self.trim && (i == 0 || i + 1 == self.total) {
            return Ok(());
        }
        if self.written.is_empty() {
            std::fs::create_dir_all(&self.folder).with_context(|| format!("creating {}", self.folder.display()))?;
        }
        let path = self.folder.join(self.names.name(i - usize::from(self.trim)));
        let bytes = chad::pixels::planar_png_sized(frame, size)?;
        chad::fs::write_atomic(&path, &bytes).with_context(|| format!("writing frames to {}", self.folder.display()))?;
        self.written.push(path);
        Ok(())
    }

    /// Removes what was written (the drawing failed: no half an animation is left).
    pub fn abandon(&mut self) {
        chad::fs::remove_all(&self.written);
        self.written.clear();
    }
}

/// Refuses, before anything is decoded, what is drawn at the model's size only so far: a
/// method other than the default warp, and pose keys.
///
/// # Errors
/// Named, with what to do instead.
pub fn check(method: Method, warp: &WarpOptions, spec: &[KeyAt]) -> anyhow::Result<()> {
    anyhow::ensure!(
        method == Method::Warp && warp.motion.kind() == MotionKind::Flow,
        "--size: only the default warp (--method warp, --motion flow) is drawn at the output size so far; leave out --size for the model's size"
    );
    anyhow::ensure!(
        !spec.iter().any(|k| matches!(k.key, Keyframe::Pose(_))),
        "--size: a pose key is drawn at the model's size only so far"
    );
    Ok(())
}

/// Every frame from the first key's time to the last at `size`, written into `out` as each is
/// drawn.
///
/// # Errors
/// A method, motion, path or key that is drawn at the model's size only (named, with what to
/// use instead), an unreadable source or image.
pub fn draw(job: &Job, size: OutputSize, out: &mut Output) -> anyhow::Result<Drawn> {
    check(job.method, &job.warp, job.spec)?;
    let drawable = |p: &SegmentPlan| p.kind == PathKind::Linear || (p.kind == PathKind::Footage && job.source.footage.is_some());
    if let Some(i) = job.plans.iter().position(|p| !drawable(p)) {
        anyhow::bail!(
            "--size: segment {}: its {} path is drawn at the model's size only so far ({}); leave out --size, or give --path linear",
            i + 1,
            job.plans[i].kind,
            job.plans[i].reason.describe()
        );
    }
    let (_, _, cw, ch) = video::crop_area(job.source.crop, job.source.frame.0, job.source.frame.1);
    let (w, h) = output_size(size, (cw, ch))?;
    let (full, nodes) = full_size_keys(job, job.source.frame, (w, h))?;
    let size = (h as usize, w as usize);
    let planar = |k: &Key| chad::pixels::planar_sized(&k.pixels, size).into_vec();
    out.emit(&planar(&full[0]), size)?;
    for (i, plan) in job.plans.iter().enumerate() {
        let (a, b) = (&job.timed[i].key, &job.timed[i + 1].key);
        let codes = plan.code_rows(a.code.len());
        let (model, clip) = job.source.footage.map_or((None, None), |(m, c)| (Some(m), Some(c)));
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
            for frame in &drawn {
                out.emit(frame, size)?;
            }
        }
        out.emit(&planar(&full[i + 1]), size)?;
    }
    Ok(Drawn::Written)
}

/// The keys, and the real frames the footage paths pass (training frame index → key), at
/// `(width, height)`: cropped from the source's own frames (`source` pixels large; an image key
/// must be that size too), decoded in one pass, never scaled up from the model's.
#[allow(clippy::type_complexity, reason = "the keys in order, and the path nodes by index")]
fn full_size_keys(job: &Job, source: (u32, u32), size: (u32, u32)) -> anyhow::Result<(Vec<Key>, HashMap<usize, Key>)> {
    let mut nodes: Vec<usize> = match job.source.footage {
        Some((_, clip)) => job.plans.iter().filter(|p| p.kind == PathKind::Footage).flat_map(|p| p.passes(clip.len())).collect(),
        None => Vec::new(),
    };
    nodes.sort_unstable();
    nodes.dedup();
    let node_number = |j: usize| job.source.footage.map_or(0, |(_, clip)| clip.numbers[j]);
    let key_numbers = job.spec.iter().filter_map(|k| if let Keyframe::Frame(f) = k.key { Some((job.source.shown)(f)) } else { None });
    let numbers: Vec<u32> = key_numbers.chain(nodes.iter().map(|&j| node_number(j))).collect();
    let pictures = video::source_pictures(job.source.video, &numbers).with_context(|| format!("reading {}", job.source.video.display()))?;
    let frame = |n: u32| -> anyhow::Result<Key> {
        let picture = pictures.get(&n).with_context(|| format!("source frame {n} could not be read at full size"))?;
        Ok(Key::new(video::crop_resampled(picture, job.source.crop, size), Vec::new()))
    };
    let keys = job
        .spec
        .iter()
        .map(|k| match &k.key {
            Keyframe::Frame(f) => frame((job.source.shown)(*f)),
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
            Keyframe::Pose(_) => anyhow::bail!("--size: a pose key is drawn at the model's size only so far"),
        })
        .collect::<anyhow::Result<_>>()?;
    let nodes = nodes.iter().map(|&j| Ok((j, frame(node_number(j))?))).collect::<anyhow::Result<_>>()?;
    Ok((keys, nodes))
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
        // A pixel off is a stretch, not a rounding: a 40×300 crop is 16×120, not 17×120.
        assert!(output_size(OutputSize::Size(17, 120), (40, 300)).is_err());
        assert_eq!(output_size(OutputSize::Size(16, 120), (40, 300)).ok(), Some((16, 120)));
        // The suggestion stays within the limits: the width is kept where the height would not.
        let err = output_size(OutputSize::Size(16, 8192), (300, 200)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("e.g. 16x11"), "{err}");
        assert!(output_size(OutputSize::Source, (5, 300)).is_err_and(|e| e.to_string().contains("too small")));
    }
}
