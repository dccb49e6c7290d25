//! `detail`: detail transfer (paper §3.3.1). For each in-between: the k nearest training
//! frames in Z, each warped onto γ's frame (by dense optical flow, or by the manifold's own
//! field x(z) − x(z_s)); a min-cost path through those candidates from key A to key B
//! (α·data + β·smoothness); a screened-Poisson blend of the chosen candidate (detail) with γ's
//! frame (structure), weighted by λ.

use super::{generate, split, timed, Span, StageTimes, SynthError};
use crate::model::warp::warp_cpu;
use crate::model::Model;
use crate::pixels::planar;
use crate::synth::{blend, flow, knn, select};
use crate::video::Clip;

/// How detail-transfer candidates are aligned with the generated frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Align {
    /// Dense optical flow (DIS) from the generated frame to the candidate.
    Flow,
    /// The manifold's own displacement x(z) − x(z_s).
    Manifold,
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

/// A blend's source (the chosen real frame, warped) and target (the generated frame).
pub type BlendPair = (Vec<f32>, Vec<f32>);

/// The detail-transfer in-betweens of `span`, blended at `params.lambda`.
///
/// # Errors
/// [`SynthError::NoGenerator`] for a model without γ, decoder failures.
pub fn detail(model: &Model, clip: &Clip, span: &Span, params: &DetailParams, times: &mut StageTimes) -> Result<Vec<Vec<f32>>, SynthError> {
    let generated = generate(model, span.codes, times)?;
    let parts = detail_parts(model, clip, span, &generated, params, times)?;
    Ok(blend_parts(&parts, model.meta.res(), params.lambda, times))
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

/// Detail transfer up to the blend: for each in-between, the chosen real frame warped onto
/// the generated frame (the blend's source) and the generated frame (its target), so that a
/// caller can keep their spectra and re-blend at any λ. `generated` is γ's output for
/// `span.codes`.
///
/// # Errors
/// Decoder failures.
pub fn detail_parts(
    model: &Model,
    clip: &Clip,
    span: &Span,
    generated: &[Vec<f32>],
    params: &DetailParams,
    times: &mut StageTimes,
) -> Result<Vec<BlendPair>, SynthError> {
    let res = model.meta.res();
    let k = model.k();
    let codes = span.codes;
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
    let (fa, fb) = span.planar_keys(res);
    let choice = timed(&mut times.path, || select::select_candidates(generated, &candidates, &fa, &fb, params.alpha, params.beta));
    Ok(choice.iter().enumerate().map(|(i, &j)| (candidates[i][j].clone(), generated[i].clone())).collect())
}
