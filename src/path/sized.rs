//! Planned segments drawn at the output size (the crop's own size and shape in the source, or
//! one of that shape) rather than the model's: the keys, and the real frames a footage path
//! passes, are cut from the source's own frames at that size, never scaled up from the model's;
//! the motion is computed at the model's resolution and scaled up, each axis by its own factor
//! ([`warp::at_size`]). What [`super::draw::segment`] draws at another size than the model's:
//! the default warp (the flow motion), the generator's frames ([`gan::KeyResiduals::at_size`]),
//! and detail transfer onto either, on straight and footage paths ([`unsized_reason`]).

use std::collections::HashMap;
use std::path::Path;

use super::draw::Drawer;
use super::render::Node;
use super::{spans, PathError, PathKind, SegmentPlan};
use crate::image_buf::Planar;
use crate::inbetween::detail::DetailAtSize;
use crate::inbetween::gan;
use crate::inbetween::warp::{self, MotionKind, WarpOptions};
use crate::inbetween::{Frame, Method, Span, StageTimes, Structure};
use crate::keys::Key;
use crate::model::{Model, ModelError};
use crate::video::{self, Clip, Crop, VideoError};

/// The size of the output frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputSize {
    /// The crop's own size in source pixels.
    #[default]
    Source,
    /// The model's square frames (what every export was before sizes).
    Model,
    /// A given width and height, of the crop's shape.
    Size(u32, u32),
}

/// Why a size is not one that can be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SizeError {
    #[error("`{0}`: expected `source`, `model`, WxH or N (NxN)")]
    NotASize(String),
    #[error("`{0}`: width and height must be 16 to 8192 pixels")]
    OutOfRange(String),
    #[error("size source: the crop is {w}×{h} in the video, too small to draw (16 pixels a side at least)")]
    CropTooSmall { w: u32, h: u32 },
    #[error("size {w}x{h}: the crop is {cw}×{ch}; give a size of its shape (e.g. {}x{}), or `source`", .fits.0, .fits.1)]
    Shape { w: u32, h: u32, cw: u32, ch: u32, fits: (u32, u32) },
}

impl std::str::FromStr for OutputSize {
    type Err = SizeError;
    fn from_str(s: &str) -> Result<Self, SizeError> {
        let bad = || SizeError::NotASize(s.to_string());
        match s {
            "source" => return Ok(Self::Source),
            "model" => return Ok(Self::Model),
            _ => {}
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
            _ => Err(SizeError::OutOfRange(s.to_string())),
        }
    }
}

impl std::fmt::Display for OutputSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Source => f.write_str("source"),
            Self::Model => f.write_str("model"),
            Self::Size(w, h) => write!(f, "{w}x{h}"),
        }
    }
}

impl OutputSize {
    /// The output's `(width, height)` for a crop of `cw × ch` source pixels and a model of
    /// `res²`: the crop's own, the model's square, or the one asked for, which must have the
    /// crop's shape (one side the other's in the crop's ratio, rounded to a pixel) so that
    /// nothing is stretched.
    ///
    /// # Errors
    /// A crop under 16 pixels a side at `source`, a size of another shape (the message gives
    /// one of the crop's shape).
    pub fn resolve(self, (cw, ch): (u32, u32), res: u32) -> Result<(u32, u32), SizeError> {
        let (w, h) = match self {
            Self::Model => return Ok((res, res)),
            Self::Source if cw < 16 || ch < 16 => return Err(SizeError::CropTooSmall { w: cw, h: ch }),
            Self::Source => return Ok((cw, ch)),
            Self::Size(w, h) => (w, h),
        };
        let (fw, fh) = (f64::from(cw), f64::from(ch));
        let (fits_w, fits_h) = ((f64::from(h) * fw / fh).round(), (f64::from(w) * fh / fw).round());
        if f64::from(w) == fits_w || f64::from(h) == fits_h {
            return Ok((w, h));
        }
        let (sw, sh) = if (16.0..=8192.0).contains(&fits_w) { (fits_w, f64::from(h)) } else { (f64::from(w), fits_h) };
        Err(SizeError::Shape { w, h, cw, ch, fits: (sw as u32, sh as u32) })
    }
}

/// Whether `method` is drawn at the output size: the default warp (with the flow motion), the
/// generator's frames (whatever the warp's motion), or detail transfer onto either where the
/// training clip is at hand (`footage`). The one rule the command line, the export, and the
/// export window's warning follow.
pub fn drawn_at_size(method: Method, structure: Structure, warp: &WarpOptions, footage: bool) -> bool {
    let detail = method == Method::Detail && footage;
    let onto_gan = method == Method::Gan || (detail && structure == Structure::Gan);
    let onto_warp = method == Method::Warp || (detail && structure == Structure::Warp);
    onto_gan || (onto_warp && warp.motion.kind() == MotionKind::Flow)
}

/// Why a segment is drawn at the model's size only so far, with what can be drawn at any size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Unsized {
    #[error("the model's refiner ρ blends the warp at the model's size only so far (choose the model's size, or use a model trained without `--refiner`)")]
    Refiner,
    #[error("{} is drawn at the model's size only so far (the default warp with the flow motion, the generator's frames, and detail transfer onto either are drawn at any size)", .0.label())]
    Method(Method),
    #[error("detail transfer at another size takes its real frames from the model's training clip, which is not at hand (open the model with its clip, or choose the model's size)")]
    NoFootage,
    #[error("its {kind} path is drawn at the model's size only so far ({})", reason.describe())]
    Path { kind: PathKind, reason: super::Reason },
}

/// Why `method` (with its structure and warp settings) cannot be drawn at the output size yet,
/// or `None` when it can: the default warp (the flow motion), the generator's frames, or detail
/// transfer onto either with the training clip at hand (`footage`); not where the `model`'s
/// refiner ρ blends the warp, which is drawn at the model's size only. The part of [`unsized_reason`] that needs no plan
/// (the command line checks it before anything is read).
pub fn method_unsized(
    (method, structure): (Method, Structure),
    warp: &WarpOptions,
    footage: bool,
    model: Option<&Model>,
) -> Option<Unsized> {
    if method == Method::Warp && warp.refiner && model.is_some_and(|m| m.refiner.is_some()) {
        return Some(Unsized::Refiner);
    }
    if method == Method::Detail && !footage && drawn_at_size(method, structure, warp, true) {
        return Some(Unsized::NoFootage);
    }
    (!drawn_at_size(method, structure, warp, footage)).then_some(Unsized::Method(method))
}

/// Why a segment cannot be drawn at the output size yet, or `None` when it can: a method
/// [`method_unsized`] allows, on a straight path, or on a footage path with the training clip
/// (`footage`). The one rule the preview and the export both follow, so that neither changes
/// picture at a size.
pub fn unsized_reason(
    (method, structure): (Method, Structure),
    warp: &WarpOptions,
    plan: &SegmentPlan,
    footage: bool,
    model: Option<&Model>,
) -> Option<Unsized> {
    if let Some(why) = method_unsized((method, structure), warp, footage, model) {
        return Some(why);
    }
    let drawable = plan.kind == PathKind::Linear || (plan.kind == PathKind::Footage && footage);
    (!drawable).then_some(Unsized::Path { kind: plan.kind, reason: plan.reason })
}

/// Where the full-size pictures come from: the source, its frame size and its crop, which frame
/// a source frame number shows, and for footage paths the training clip.
pub struct Source<'a> {
    pub video: &'a Path,
    /// The source's frame size in pixels (what the crop is cut from).
    pub frame: (u32, u32),
    pub crop: &'a Crop,
    /// The source frame a source frame number shows: itself, or the frame a held repeat
    /// repeats (the one the model's key is).
    pub shown: &'a dyn Fn(u32) -> u32,
    /// The training clip, whose real frames footage paths pass.
    pub footage: Option<&'a Clip>,
}

impl Source<'_> {
    /// The source frames `numbers` show (through `shown`), cut by the crop and resampled to
    /// `(width, height)`, decoded in one pass: number → key (no code).
    ///
    /// # Errors
    /// The source cannot be read, or does not reach a number.
    pub fn keys(&self, numbers: &[u32], size: (u32, u32)) -> Result<HashMap<u32, Key>, VideoError> {
        self.keys_until(numbers, size, &mut || true)
    }

    /// [`Source::keys`], asking `go_on` before each frame is decoded.
    ///
    /// # Errors
    /// As [`Source::keys`]; [`VideoError::Cancelled`] once `go_on` said stop.
    pub fn keys_until(&self, numbers: &[u32], size: (u32, u32), go_on: &mut dyn FnMut() -> bool) -> Result<HashMap<u32, Key>, VideoError> {
        let shown: Vec<u32> = numbers.iter().map(|&n| (self.shown)(n)).collect();
        // Each picture is cut as it is decoded: the source-size pictures are never all held.
        let mut cut_one = |_, picture: image::RgbImage| Key::new(video::crop_resampled(&picture, self.crop, size), Vec::new());
        let cut = video::source_pictures_with(self.video, &shown, &mut cut_one, go_on)?;
        numbers
            .iter()
            .zip(&shown)
            .map(|(&n, s)| {
                let key = cut.get(s).cloned().ok_or_else(|| VideoError::Corrupt {
                    path: self.video.to_path_buf(),
                    frame: Some(*s),
                    reason: "the video ends before it, so it cannot be read at the output size".into(),
                })?;
                Ok((n, key))
            })
            .collect()
    }

    /// The source frame numbers of the real frames the footage paths of `plans` draw between
    /// (what [`Source::keys`] must also cut for `draw`).
    pub fn nodes<'p>(&self, plans: impl IntoIterator<Item = &'p SegmentPlan>) -> Vec<u32> {
        let Some(clip) = self.footage else { return Vec::new() };
        // The nodes its hops run between (a node no in-between is drawn next to is not read),
        // the keys at the ends left out.
        let hop_ends = |p: &SegmentPlan| {
            let last = p.nodes.len().saturating_sub(1);
            let inner: Vec<usize> = p.hops.iter().flat_map(|h| [h.from, h.from + 1]).filter(|&n| n > 0 && n < last).collect();
            inner.into_iter().filter_map(|n| p.nodes.get(n).copied()).filter(|&j| j < clip.len()).collect::<Vec<usize>>()
        };
        let mut out: Vec<u32> =
            plans.into_iter().filter(|p| p.kind == PathKind::Footage).flat_map(hop_ends).map(|j| clip.numbers[j]).collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// Where a segment is drawn at another size than the model's ([`super::draw::At::Size`]).
#[derive(Clone, Copy)]
pub struct FromSource<'a> {
    pub source: &'a Source<'a>,
    /// `(height, width)` of the output.
    pub size: (usize, usize),
    /// The full-size pictures by source frame number: at least the footage nodes' ([`Source::nodes`]).
    pub full: &'a HashMap<u32, Key>,
    /// The segment's two keys at that size (a posed key posed there).
    pub keys: (&'a Key, &'a Key),
}

/// The in-betweens of the segment from `a` to `b` (at the model's size, with `plan`) at
/// `at`'s size, keys excluded, handed to `each` as each is drawn; `Ok(false)` once `each` said
/// stop.
///
/// # Errors
/// A segment [`unsized_reason`] refuses (as [`PathError::Unsized`]), a footage node without its
/// full-size picture, drawing failures.
pub(super) fn draw(
    d: &Drawer,
    at: &FromSource,
    (a, b): (&Key, &Key),
    plan: &SegmentPlan,
    each: &mut dyn FnMut(Frame) -> bool,
) -> Result<bool, PathError> {
    let (how, clip) = (d.how, d.how.clip);
    if let Some(why) = unsized_reason((how.method, how.detail.structure), &how.warp, plan, clip.is_some(), d.model) {
        return Err(PathError::Unsized(why));
    }
    let codes = plan.code_rows(a.code.len());
    let (h, w) = at.size;
    // One span from key to key, or on a footage path one per hop between real frames: the
    // path's node is key A, key B or a training frame, at full size too.
    let node = |p: usize| -> Result<&Key, PathError> {
        match Node::of(plan, p) {
            Node::A => Ok(at.keys.0),
            Node::B => Ok(at.keys.1),
            Node::Frame(j) => {
                let number = clip.ok_or(PathError::NoFootage)?.numbers[j];
                at.full.get(&number).ok_or(PathError::NotReadAtSize(number))
            }
        }
    };
    for (j, (ka, kb, range)) in spans(d.model, clip, a, b, plan)?.iter().enumerate() {
        let ends = match plan.hops.get(j) {
            Some(h) => (node(h.from)?, node(h.from + 1)?),
            None => at.keys,
        };
        let span = Span { a: ka, b: kb, codes: &codes[range.clone()], ts: &plan.weights[range.clone()] };
        let mut emit = |f: Vec<f32>| each(Frame::plain(Planar::new(f, 3, h, w)));
        let going = match (how.method, d.model, clip) {
            (Method::Detail, Some(model), Some(clip)) => detail_span(d, at, (model, clip), &span, ends, each)?,
            (Method::Detail, None, _) => return Err(ModelError::Untrained("detail transfer").into()),
            (Method::Gan, Some(model), _) => gan_span(model, &span, ends, at.size, &mut emit)?,
            (Method::Gan, None, _) => return Err(ModelError::Untrained(Method::Gan.label()).into()),
            _ => {
                let flow = how.warp.flow_params();
                let sized = warp::AtSize { res: d.res, full: ends, size: at.size, backend: how.backend(), opts: &how.warp, flow: &flow };
                warp::at_size(&span, &sized, &mut emit)?
            }
        };
        if !going {
            return Ok(false);
        }
    }
    Ok(true)
}

/// One span's generator frames at `size` (`(h, w)`): γ's frames scaled up and the keys' detail
/// at that size carried in ([`gan::each_at_size`]), `ends` the span's keys there.
fn gan_span(
    model: &Model,
    span: &Span,
    ends: (&Key, &Key),
    size: (usize, usize),
    each: &mut dyn FnMut(Vec<f32>) -> bool,
) -> Result<bool, PathError> {
    let planar = |k: &Key| crate::pixels::planar_sized(&k.pixels, size);
    let (a, b) = (planar(ends.0), planar(ends.1));
    Ok(gan::each_at_size(model, span, (a.data(), b.data()), size, &mut StageTimes::default(), &mut |f| Ok(each(f)))?)
}

/// One span's detail transfer at the output size ([`DetailAtSize`]): chosen at the model's
/// size, the training frames it carries cut from the source at the output size (those not
/// among `at.full` decoded in one pass).
fn detail_span(
    d: &Drawer,
    at: &FromSource,
    (model, clip): (&Model, &Clip),
    span: &Span,
    ends: (&Key, &Key),
    each: &mut dyn FnMut(Frame) -> bool,
) -> Result<bool, PathError> {
    let detail = DetailAtSize::choose(model, d.how, span)?;
    let frames = detail.frames();
    let missing: Vec<u32> = frames.iter().map(|&j| clip.numbers[j]).filter(|n| !at.full.contains_key(n)).collect();
    let (h, w) = at.size;
    let extra = if missing.is_empty() { HashMap::new() } else { at.source.keys(&missing, (w as u32, h as u32))? };
    let frame = |j: usize| {
        let n = clip.numbers.get(j)?;
        let key = at.full.get(n).or_else(|| extra.get(n))?;
        Some(crate::pixels::planar_sized(&key.pixels, at.size))
    };
    Ok(detail.draw(ends, at.size, &frame, each)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_is_drawn_at_a_size_and_why_the_rest_is_not() {
        let flow = WarpOptions::default();
        let manifold = WarpOptions { motion: warp::Motion::of(MotionKind::Manifold), ..flow };
        let why = |m, s, w: &WarpOptions, footage| method_unsized((m, s), w, footage, None);
        for (m, s) in [
            (Method::Warp, Structure::Warp),
            (Method::Gan, Structure::Warp),
            (Method::Detail, Structure::Warp),
            (Method::Detail, Structure::Gan),
        ] {
            assert_eq!(why(m, s, &flow, true), None, "{m:?} onto {s:?}");
        }
        // γ and detail onto it do not use the warp's motion; the warp and detail onto it need the flow's.
        assert_eq!(why(Method::Gan, Structure::Warp, &manifold, true), None);
        assert_eq!(why(Method::Detail, Structure::Gan, &manifold, true), None);
        assert_eq!(why(Method::Warp, Structure::Warp, &manifold, true), Some(Unsized::Method(Method::Warp)));
        assert_eq!(why(Method::Detail, Structure::Warp, &manifold, true), Some(Unsized::Method(Method::Detail)));
        // Without the training clip, detail transfer says so, not that its method cannot be drawn.
        assert_eq!(why(Method::Detail, Structure::Gan, &flow, false), Some(Unsized::NoFootage));
        assert_eq!(why(Method::Detail, Structure::Warp, &flow, false), Some(Unsized::NoFootage));
        assert_eq!(why(Method::Gan, Structure::Warp, &flow, false), None);
        for m in [Method::Flow, Method::Crossfade] {
            assert_eq!(why(m, Structure::Warp, &flow, true), Some(Unsized::Method(m)));
        }
    }

    #[test]
    fn sizes_parse_and_must_have_the_crops_shape() {
        assert_eq!("source".parse(), Ok(OutputSize::Source));
        assert_eq!("model".parse(), Ok(OutputSize::Model));
        assert_eq!("480".parse(), Ok(OutputSize::Size(480, 480)));
        assert_eq!("1920x1080".parse(), Ok(OutputSize::Size(1920, 1080)));
        assert!("8".parse::<OutputSize>().is_err() && "big".parse::<OutputSize>().is_err());
        for s in [OutputSize::Source, OutputSize::Model, OutputSize::Size(640, 360)] {
            assert_eq!(s.to_string().parse(), Ok(s));
        }
        let crop = (1920, 1080);
        assert_eq!(OutputSize::Source.resolve(crop, 256), Ok(crop));
        assert_eq!(OutputSize::Model.resolve(crop, 256), Ok((256, 256)));
        assert_eq!(OutputSize::Size(1280, 720).resolve(crop, 256), Ok((1280, 720)));
        assert_eq!(OutputSize::Size(853, 480).resolve(crop, 256), Ok((853, 480)), "rounding one side is no stretch");
        let err = OutputSize::Size(1080, 1080).resolve(crop, 256).unwrap_err().to_string();
        assert!(err.contains("1920×1080") && err.contains("1920x1080"), "{err}");
        // A pixel off is a stretch, not a rounding: a 40×300 crop is 16×120, not 17×120.
        assert!(OutputSize::Size(17, 120).resolve((40, 300), 128).is_err());
        assert_eq!(OutputSize::Size(16, 120).resolve((40, 300), 128), Ok((16, 120)));
        // The suggestion stays within the limits: the width is kept where the height would not.
        let err = OutputSize::Size(16, 8192).resolve((300, 200), 128).unwrap_err().to_string();
        assert!(err.contains("e.g. 16x11"), "{err}");
        assert!(OutputSize::Source.resolve((5, 300), 128).is_err_and(|e| e.to_string().contains("too small")));
    }
}
