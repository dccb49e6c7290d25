//! In-between synthesis (paper §3.2–3.3) for one segment from key A to key B, given the codes
//! of the in-betweens along a path in Z and their blend weights t. One file per method, one
//! dispatch, [`draw_each`] (which [`crate::path::segment`] calls for every caller):
//! - [`warp`]: (1 − t)·D(f_A, x(z) − x(z_A)) + t·D(f_B, x(z) − x(z_B)) (§3.2);
//! - [`gan`]: the generator's frame γ(x(z)) (§3.3);
//! - [`detail`]: detail transfer (§3.3.1) from the keys and the nearest real frames onto the
//!   warp's frame (or γ's, as in the paper);
//! - [`flow`]: classical optical flow (DIS) between the two keys with Super SloMo's
//!   intermediate flows, the baseline a learned method has to beat;
//! - [`crossfade`]: (1 − t)·f_A + t·f_B, a baseline.
//!
//! Frames are planar f32 (`3 × res × res`, [0, 1]).

pub mod crossfade;
pub mod detail;
pub mod flow;
pub mod gan;
pub mod refine;
pub mod tangents;
pub mod trust;
pub mod warp;

use std::time::Instant;

use crate::gpu::Backend;
use crate::image_buf::Planar;
use crate::keys::Key;
use crate::model::{Model, ModelError};
use crate::pixels::planar_image;
use crate::video::Clip;

pub use detail::{detail_parts, Align, BlendPair, DetailAtSize, DetailParams, Structure};

/// How in-betweens are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    #[default]
    Warp,
    Gan,
    Detail,
    Flow,
    Crossfade,
}

impl Method {
    /// All methods, in menu order.
    pub const ALL: [Method; 5] = [Method::Warp, Method::Gan, Method::Detail, Method::Flow, Method::Crossfade];

    /// Whether the method needs a trained model (its decoder, generator or training codes):
    /// the generator's frames and detail transfer do; warp, flow and cross-fade draw from the
    /// keys alone on a straight path.
    pub fn needs_model(self) -> bool {
        matches!(self, Self::Gan | Self::Detail)
    }

    /// The method in words, for messages.
    pub fn label(self) -> &'static str {
        match self {
            Self::Warp => "the warp",
            Self::Gan => "the generator's frames",
            Self::Detail => "detail transfer",
            Self::Flow => "optical flow",
            Self::Crossfade => "the cross-fade",
        }
    }

    /// The command-line (and file) name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Warp => "warp",
            Self::Gan => "gan",
            Self::Detail => "detail",
            Self::Flow => "flow",
            Self::Crossfade => "crossfade",
        }
    }
}

/// Wall time per stage, accumulated over calls (seconds).
#[derive(Debug, Clone, Default)]
pub struct StageTimes {
    pub decoder: f64,
    pub generator: f64,
    pub knn: f64,
    pub flow: f64,
    pub path: f64,
    pub blend: f64,
    pub warp: f64,
}

/// Errors of in-between synthesis.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(
        "this model has no generator γ: fit one with `chad train --resume --gan --out MODEL --video CLIP` (seconds), or use --method warp"
    )]
    NoGenerator,
    #[error("detail transfer needs the model's training frames")]
    NeedsFrames,
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("GPU warp: {0}")]
    Gpu(#[from] crate::gpu::GpuError),
}

/// How the in-betweens are drawn: the method and its settings, and what it runs on.
#[derive(Debug, Clone, Default)]
pub struct Render<'a> {
    pub method: Method,
    pub detail: DetailParams,
    /// The model's training clip: the real frames detail transfer takes its texture from and
    /// footage paths pass.
    pub clip: Option<&'a Clip>,
    /// Where the warp method's warps run (`None`: the CPU).
    pub backend: Option<&'a Backend>,
    /// `warp`: sampling and flow refinement ([`warp::along_with`]).
    pub warp: warp::WarpOptions,
}

impl<'a> Render<'a> {
    /// `method` with default settings, on the CPU, without the training clip.
    pub fn new(method: Method) -> Self {
        Self { method, ..Self::default() }
    }

    /// The backend the warps run on.
    pub fn backend(&self) -> &'a Backend {
        const CPU: &Backend = &Backend::Cpu;
        self.backend.unwrap_or(CPU)
    }
}

/// The in-betweens asked for between two keys: `codes[i]` is the code of in-between i and
/// `ts[i]` its blend weight between A (0) and B (1).
#[derive(Debug, Clone, Copy)]
pub struct Span<'a> {
    pub a: &'a Key,
    pub b: &'a Key,
    pub codes: &'a [Vec<f32>],
    pub ts: &'a [f32],
}

impl Span<'_> {
    /// Both keys' pixels as planar f32 (`3 × res × res`).
    pub fn planar_keys(&self, res: usize) -> (Planar, Planar) {
        (planar_image(&self.a.pixels, res), planar_image(&self.b.pixels, res))
    }
}

/// The in-betweens of one segment, by `how.method`, with the model ([`draw`]).
///
/// # Errors
/// [`SynthError::NoGenerator`] for `gan` (and `detail` on γ's structure) on a model without γ,
/// [`SynthError::NeedsFrames`] for `detail` without the training clip, decoder failures.
pub fn synthesize(model: &Model, how: &Render, span: &Span, times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    draw(Some(model), model.meta.res(), how, span, times)
}

/// The in-betweens of one segment, by `how.method`, collected ([`draw_each`]).
///
/// # Errors
/// As [`draw_each`].
pub fn draw(model: Option<&Model>, res: usize, how: &Render, span: &Span, times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    let mut out = Vec::with_capacity(span.ts.len());
    draw_each(model, res, how, span, times, &mut |f| {
        out.push(f.pixels.into_vec());
        true
    })?;
    Ok(out)
}

/// One in-between as drawn: its pixels (with their size), and for detail transfer the blend
/// they were solved from, which the editor keeps to re-blend at another λ, and how much λ's
/// whole travel changes it ([`crate::synth::blend::travel`], 0–1).
pub struct Frame {
    pub pixels: Planar,
    pub blend: Option<crate::gpu::BlendFrame>,
    pub travel: Option<f32>,
}

impl Frame {
    /// A frame drawn without a blend to keep.
    pub fn plain(pixels: Planar) -> Self {
        Self { pixels, blend: None, travel: None }
    }
}

/// The generator's in-betweens drawn per forward pass, so that a long segment can stop between
/// passes.
pub const GAN_CHUNK: usize = 16;

/// The in-betweens of one segment, by `how.method`, handed to `each` as they are drawn; `Ok(false)`
/// once `each` said stop (it returns whether to go on): the one method dispatch at the model's
/// size. With a model, every method; before any is trained (`model` `None`, keys of `res²`
/// pixels with empty codes), what needs no decoder: cross-fade, flow, and the warp's flow
/// motion on the straight line. With a model, `res` is the model's. Detail transfer is blended
/// on `how`'s backend, its blend handed on with the frame.
///
/// # Errors
/// [`SynthError::NoGenerator`] for `gan` (and `detail` on γ's structure) on a model without γ,
/// [`SynthError::NeedsFrames`] for `detail` without the training clip; without a model,
/// [`ModelError::Untrained`] (as [`SynthError::Model`]) for a method or warp motion that needs
/// the decoder ([`Method::needs_model`], [`warp::Motion::Manifold`]), or codes off the straight
/// line; decoder and GPU failures.
pub fn draw_each(
    model: Option<&Model>,
    res: usize,
    how: &Render,
    span: &Span,
    times: &mut StageTimes,
    each: &mut dyn FnMut(Frame) -> bool,
) -> Result<bool, SynthError> {
    let res = model.map_or(res, |m| m.meta.res());
    let mut plain = |frames: Vec<Vec<f32>>| frames.into_iter().all(|f| each(Frame::plain(Planar::new(f, 3, res, res))));
    match (how.method, model) {
        (Method::Crossfade, _) => Ok(plain(crossfade::crossfade(res, span))),
        (Method::Flow, _) => Ok(plain(timed(&mut times.flow, || flow::flow(res, span, &how.detail.flow, how.backend()))?)),
        (Method::Warp, model) => {
            let (opts, backend) = (&how.warp, how.backend());
            let mut one = |f: Vec<f32>| each(Frame::plain(Planar::new(f, 3, res, res)));
            Ok(timed(&mut times.warp, || warp::each(model, res, span, backend, opts, &opts.flow_params(), &mut one))?)
        }
        (Method::Gan, Some(model)) => {
            let keys = span.planar_keys(res);
            gan::each_at_size(model, span, (keys.0.data(), keys.1.data()), (res, res), times, &mut |f| Ok(plain(vec![f])))
        }
        (Method::Detail, Some(model)) => {
            let backend = how.backend();
            for (source, target) in detail_parts(model, how, span, times)? {
                let blended = timed(&mut times.blend, || -> Result<_, crate::gpu::GpuError> {
                    let blend = backend.prepare_blend(&source, &target, 3, (res, res))?;
                    let mut pixels = backend.reblend(&blend, how.detail.lambda)?;
                    pixels.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
                    let travel = Some(crate::synth::blend::travel(&source, &target, 3));
                    Ok(Frame { pixels: Planar::new(pixels, 3, res, res), blend: Some(blend), travel })
                })?;
                if !each(blended) {
                    return Ok(false);
                }
            }
            Ok(true)
        }
        (method, None) => Err(ModelError::Untrained(method.label()).into()),
    }
}

/// The times of N in-betweens, optionally with both keys: k/(N + 1).
pub fn times(n: usize, include_keys: bool) -> Vec<f32> {
    let ks = if include_keys { 0..=n + 1 } else { 1..=n };
    ks.map(|k| k as f32 / (n + 1) as f32).collect()
}

/// The rows of a decoded batch, one `Vec` per code.
fn split(t: &candle_core::Tensor, n: usize) -> Result<Vec<Vec<f32>>, ModelError> {
    let v: Vec<f32> = t.flatten_all()?.to_vec1()?;
    let per = v.len() / n.max(1);
    Ok(v.chunks_exact(per.max(1)).map(<[f32]>::to_vec).collect())
}

/// Runs `f`, adding its wall time to `slot`.
fn timed<T>(slot: &mut f64, f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let out = f();
    *slot += t0.elapsed().as_secs_f64();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_k_over_n_plus_one() {
        assert_eq!(times(3, false), vec![0.25, 0.5, 0.75]);
        assert_eq!(times(1, true), vec![0.0, 0.5, 1.0]);
    }

    #[test]
    fn method_names_are_clap_and_serde_names() {
        use clap::ValueEnum;
        for m in Method::ALL {
            assert_eq!(m.to_possible_value().map(|v| v.get_name().to_string()), Some(m.name().to_string()));
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
        }
        assert_eq!(Method::value_variants(), &Method::ALL);
    }
}
