//! In-between synthesis methods (paper §3.2–3.3) for one segment from key A to key B, given
//! the codes of the in-betweens along a path in Z and their blend weights t:
//! - `warp`: (1 − t)·D(f_A, x(z) − x(z_A)) + t·D(f_B, x(z) − x(z_B)) (§3.2);
//! - `gan`: the generator's frame γ(x(z)) (§3.3);
//! - `detail`: detail transfer (§3.3.1): the k nearest training frames of each in-between in Z,
//!   each warped onto γ's frame (by dense optical flow, or by the manifold's own field
//!   x(z) − x(z_s)); a min-cost path through those candidates from key A to key B
//!   (α·data + β·smoothness); a screened-Poisson blend of the chosen candidate (detail) with
//!   γ's frame (structure), weighted by λ;
//! - `crossfade`: (1 − t)·f_A + t·f_B, a baseline.
//!
//! Frames are planar f32 (`3 × res × res`, [0, 1]).

use std::time::Instant;

use crate::gpu::Backend;
use crate::interp::{self, planar, Key};
use crate::model::warp::warp_cpu;
use crate::model::{Model, ModelError};
use crate::synth::{blend, flow, knn, select};
use crate::video::Clip;

/// How in-betweens are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    #[default]
    Warp,
    Gan,
    Detail,
    Crossfade,
}

impl Method {
    /// All methods, in menu order.
    pub const ALL: [Method; 4] = [Method::Warp, Method::Gan, Method::Detail, Method::Crossfade];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Warp => "warp",
            Self::Gan => "gan",
            Self::Detail => "detail",
            Self::Crossfade => "crossfade",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "warp" => Ok(Self::Warp),
            "gan" => Ok(Self::Gan),
            "detail" => Ok(Self::Detail),
            "crossfade" => Ok(Self::Crossfade),
            _ => Err(format!("unknown method `{s}`: expected warp, gan, detail or crossfade")),
        }
    }
}

/// How detail-transfer candidates are aligned with the generated frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Align {
    /// Dense optical flow (DIS) from the generated frame to the candidate.
    Flow,
    /// The manifold's own displacement x(z) − x(z_s).
    Manifold,
}

impl std::str::FromStr for Align {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "flow" => Ok(Self::Flow),
            "manifold" => Ok(Self::Manifold),
            _ => Err(format!("unknown alignment `{s}`: expected flow or manifold")),
        }
    }
}

/// Detail-transfer settings.
#[derive(Debug, Clone)]
pub struct DetailParams {
    pub k: usize,
    pub alpha: f32,
    pub beta: f32,
    pub lambda: f32,
    pub align: Align,
    pub flow: flow::FlowParams,
}

impl Default for DetailParams {
    fn default() -> Self {
        Self { k: 4, alpha: 1.0, beta: 1.0, lambda: 0.2, align: Align::Manifold, flow: flow::FlowParams::default() }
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
    #[error("this model has no generator: train one with `chad train --resume` (without --no-gan), or use --method warp")]
    NoGenerator,
    #[error("detail transfer needs the model's training frames")]
    NeedsFrames,
    #[error(transparent)]
    Model(#[from] ModelError),
}

fn split(t: &candle_core::Tensor, n: usize) -> Result<Vec<Vec<f32>>, ModelError> {
    let v: Vec<f32> = t.flatten_all().map_err(ModelError::from)?.to_vec1().map_err(ModelError::from)?;
    let per = v.len() / n.max(1);
    Ok(v.chunks_exact(per.max(1)).map(<[f32]>::to_vec).collect())
}

fn timed<T>(slot: &mut f64, f: impl FnOnce() -> T) -> T {
    let t0 = Instant::now();
    let out = f();
    *slot += t0.elapsed().as_secs_f64();
    out
}

/// The in-betweens of one segment. `codes[i]` is the code of in-between i and `ts[i]` its
/// blend weight between A (0) and B (1). `frames` (the training clip) is needed for `detail`.
#[allow(clippy::too_many_arguments)]
pub fn synthesize(
    model: &Model,
    frames: Option<&Clip>,
    a: &Key,
    b: &Key,
    codes: &[Vec<f32>],
    ts: &[f32],
    method: Method,
    params: &DetailParams,
    times: &mut StageTimes,
) -> Result<Vec<Vec<f32>>, SynthError> {
    synthesize_on(model, frames, a, b, codes, ts, method, params, &Backend::Cpu, times)
}

/// [`synthesize`] with the warp method's warps on `backend` (the GPU when there is one).
#[allow(clippy::too_many_arguments)]
pub fn synthesize_on(
    model: &Model,
    frames: Option<&Clip>,
    a: &Key,
    b: &Key,
    codes: &[Vec<f32>],
    ts: &[f32],
    method: Method,
    params: &DetailParams,
    backend: &Backend,
    times: &mut StageTimes,
) -> Result<Vec<Vec<f32>>, SynthError> {
    let res = model.meta.res();
    let (fa, fb) = (planar(&a.pixels, res), planar(&b.pixels, res));
    match method {
        Method::Crossfade => Ok(ts.iter().map(|&t| fa.iter().zip(&fb).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect()),
        Method::Warp => Ok(timed(&mut times.warp, || interp::interpolate_codes_on(model, a, b, &codes.concat(), ts, backend))?),
        Method::Gan => generate(model, codes, times),
        Method::Detail => {
            let clip = frames.ok_or(SynthError::NeedsFrames)?;
            let generated = generate(model, codes, times)?;
            let parts = detail_parts(model, clip, &fa, &fb, codes, &generated, params, times)?;
            Ok(blend_parts(&parts, res, params.lambda, times))
        }
    }
}

/// γ's frames for `codes` (planar, one per code).
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, or decoder failures.
pub fn generate(model: &Model, codes: &[Vec<f32>], times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    let flat: Vec<f32> = codes.concat();
    let t0 = Instant::now();
    let low = model.low_fields(&flat)?;
    times.decoder += t0.elapsed().as_secs_f64();
    let gan = model.gan.as_ref().ok_or(SynthError::NoGenerator)?;
    let out = timed(&mut times.generator, || candle_core::Module::forward(&gan.generator, &low).map_err(ModelError::from))?;
    Ok(split(&out, codes.len())?)
}

/// Blends each detail pair at λ (one-shot screened-Poisson solves, clamped to [0, 1]).
fn blend_parts(parts: &[BlendPair], res: usize, lambda: f32, times: &mut StageTimes) -> Vec<Vec<f32>> {
    timed(&mut times.blend, || {
        let plan = blend::BlendPlan::new(res, res);
        parts
            .iter()
            .map(|(source, target)| {
                let spectra = blend::BlendSpectra::new(&plan, source, target, 3);
                spectra.blend(&plan, lambda).into_iter().map(|v| v.clamp(0.0, 1.0)).collect()
            })
            .collect()
    })
}

/// A blend's source (the chosen real frame, warped) and target (the generated frame).
pub type BlendPair = (Vec<f32>, Vec<f32>);

/// Detail transfer up to the blend: for each in-between, the chosen real frame warped onto
/// the generated frame (the blend's source) and the generated frame (its target), so that a
/// caller can keep their spectra and re-blend at any λ. `generated` is γ's output for `codes`.
///
/// # Errors
/// Decoder failures.
#[allow(clippy::too_many_arguments)]
pub fn detail_parts(
    model: &Model,
    clip: &Clip,
    fa: &[f32],
    fb: &[f32],
    codes: &[Vec<f32>],
    generated: &[Vec<f32>],
    params: &DetailParams,
    times: &mut StageTimes,
) -> Result<Vec<BlendPair>, SynthError> {
    let res = model.meta.res();
    let k = model.k();
    let neighbours: Vec<Vec<usize>> = timed(&mut times.knn, || {
        codes
            .iter()
            .map(|z| {
                knn::knn_excluding(&model.codes, k, z, params.k.max(1), |i| model.meta.is_held_out(i)).into_iter().map(|(i, _)| i).collect()
            })
            .collect()
    });
    let mut candidates: Vec<Vec<Vec<f32>>> = Vec::with_capacity(codes.len());
    for (i, near) in neighbours.iter().enumerate() {
        let sources: Vec<Vec<f32>> = near.iter().map(|&s| planar(clip.frame(s), res)).collect();
        let fields: Vec<Vec<f32>> = match params.align {
            Align::Flow => {
                timed(&mut times.flow, || sources.iter().map(|src| flow::dis_flow(&generated[i], src, 3, res, res, &params.flow)).collect())
            }
            Align::Manifold => {
                let mut all = codes[i].clone();
                for &s in near {
                    all.extend_from_slice(model.code(s));
                }
                let f = timed(&mut times.decoder, || model.fields(&all).and_then(|f| split(&f, near.len() + 1)))?;
                f[1..].iter().map(|xs| f[0].iter().zip(xs).map(|(p, q)| p - q).collect()).collect()
            }
        };
        candidates.push(timed(&mut times.warp, || sources.iter().zip(&fields).map(|(src, u)| warp_cpu(src, 3, res, res, u)).collect()));
    }
    let choice = timed(&mut times.path, || select::select_candidates(generated, &candidates, fa, fb, params.alpha, params.beta));
    Ok(choice.iter().enumerate().map(|(i, &j)| (candidates[i][j].clone(), generated[i].clone())).collect())
}
