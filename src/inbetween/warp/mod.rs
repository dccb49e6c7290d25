//! `warp`: interpolation between keyframes by the manifold (paper §3.2): keyframes are
//! embedded in Z, a path z(t) gives the fields x(t), and each in-between is the t-weighted
//! blend of both keyframes warped onto it:
//! f(t) = (1 − t)·D(f_A, x(t) − x_A) + t·D(f_B, x(t) − x_B) (the paper's, [`Motion::Manifold`]).
//! By default ([`Motion::Flow`]) the motion between the keys is optical flow's, and the
//! manifold bends it where the path through Z leaves the straight line between the keys.
//!
//! In-between k of N stands at t = k/(N + 1). [`interpolate`] is the straight line; [`along_with`]
//! takes any path (the points z and weights t come from `crate::path`). Everything here is
//! inference: plain loops around the decoder's forward pass, the warps on a [`Backend`].

use super::Span;
use crate::gpu::Backend;
use crate::image_buf::{Planar, PlanarRef};
use crate::keys::Key;
use crate::model::{Model, ModelError};
use crate::synth::flow::FlowParams;
use crate::synth::texture::preserving_blend_to;

mod flow_motion;
mod keys;
mod manifold_motion;
mod options;
use flow_motion::{flow_frame, full_keys, sized_frame, FlowSetup};
use keys::Keys;
use manifold_motion::{manifold_frame, ManifoldSetup};
pub use options::{FlowMotion, KeyFlow, ManifoldMotion, Motion, MotionKind, Sampling, WarpOptions};

/// Frames between keys `a` and `b` at times `ts` on the straight line (planar f32, model
/// resolution), warped on the CPU.
///
/// # Errors
/// Decoder failures, or codes of the wrong length.
pub fn interpolate(model: &Model, a: &Key, b: &Key, ts: &[f32]) -> Result<Vec<Vec<f32>>, ModelError> {
    let codes = line_codes(&a.code, &b.code, ts);
    let opts = WarpOptions::default();
    along_with(model, &Span { a, b, codes: &codes, ts }, &Backend::Cpu, &opts, &opts.flow_params())
}

/// The codes of the straight line from `za` to `zb` at the weights `ts`.
pub fn line_codes(za: &[f32], zb: &[f32], ts: &[f32]) -> Vec<Vec<f32>> {
    ts.iter().map(|&t| za.iter().zip(zb).map(|(&p, &q)| (1.0 - t) * p + t * q).collect()).collect()
}

/// Codes decoded per forward pass, so a long segment does not hold every field at once.
const DECODE_BATCH: usize = 32;

/// The in-betweens of `span` at arbitrary path points, the warps on `backend`, with options;
/// `flow` the DIS parameters of its flows (callers pass [`WarpOptions::flow_params`], what
/// `opts.key_flow` says): frame i = (1 − tᵢ)·D(f_A, x(zᵢ) − x_A) + tᵢ·D(f_B, x(zᵢ) − x_B) with
/// the paper's motion; a weight of exactly 0 or 1 gives that key's own pixels.
///
/// With [`Motion::Flow`] (the default) the motion is the flow method's: DIS flows both ways
/// between the keys, F₀₁ and F₁₀, give the flows from the in-between to each key, F_t→A and
/// F_t→B, by forward splatting (`splat`, the default) or Super SloMo's approximation; where
/// the path through Z leaves the straight line between the keys' codes (a manifold or spline
/// path, a posed key's neighbourhood), the manifold adds the bend that
/// detour makes, d = x(z(t)) − x((1 − t)·z_A + t·z_B), composed in front: each key is sampled
/// at p + d(p) + F_t→key(p + d(p)). On the straight line the motion is the flow's alone: the
/// decoder's own departure from it there changed more from one training run to the next than it
/// helped, so a straight path does not depend on how a training went. On held-out gaps of three
/// recordings this stays near flow where the manifold has not learned the motion, where the
/// manifold's own field falls below it (`docs/methods.md`).
///
/// With [`Motion::Manifold`] and `refine`, the two keys warped onto the in-between by the
/// manifold, W_A and W_B, still disagree where the field is wrong; the DIS flow r from W_A to
/// W_B (W_A(p) ≈ W_B(p + r(p))) measures that residual motion, and the two meet part way:
/// (1 − t)·W_A(p − t·r(p)) + t·W_B(p + (1 − t)·r(p)). The manifold carries the large, nonlinear
/// motion of long gaps, the flow the residual a short gap leaves. Each key is still resampled
/// once: the residual shift s is composed with the key's field, u′(p) = s(p) + u(p + s(p)).
///
/// # Errors
/// As [`along_with`].
pub fn along_with(
    model: &Model,
    span: &Span,
    backend: &Backend,
    opts: &WarpOptions,
    flow: &FlowParams,
) -> Result<Vec<Vec<f32>>, ModelError> {
    let mut out = Vec::with_capacity(span.ts.len());
    each(Some(model), model.meta.res(), span, backend, opts, flow, &mut |f| {
        out.push(f);
        true
    })?;
    Ok(out)
}

/// How a span is drawn at another size than the model's ([`at_size`]).
#[derive(Clone, Copy)]
pub struct AtSize<'a> {
    /// The model's side: the span's keys are at `res²`, where the motion is computed.
    pub res: usize,
    /// The span's two keys at the output size (taken from the source there, not scaled up).
    pub full: (&'a Key, &'a Key),
    /// `(height, width)` of the output.
    pub size: (usize, usize),
    pub backend: &'a Backend,
    pub opts: &'a WarpOptions,
    /// The key flows' DIS parameters.
    pub flow: &'a FlowParams,
}

/// The in-betweens of `span` on the straight line drawn at another size, handed to `each` one
/// by one as they are drawn (a full-size segment is never held whole): `how.full` is the same
/// two keys at `how.size` (any shape, each axis of the motion scaled by its own factor),
/// `span`'s keys are at `how.res`. The flow motion is computed at `res`, where the flows and the
/// footage's tangents are tuned and cheap, and its fields are scaled up; every pixel, keep
/// texture's energies and the fallback's dissolve come from the full-size keys. The codes are
/// not read (no model is needed). At `(res, res)` the frames are [`each`]'s on the straight
/// line. `Ok(false)` once `each` said stop (it returns whether to go on).
///
/// # Errors
/// [`Motion::Manifold`] (its fields are the model's, at the model's size), GPU failures.
pub fn at_size(span: &Span, how: &AtSize, each: &mut dyn FnMut(Vec<f32>) -> bool) -> Result<bool, ModelError> {
    parts_at_size(span, how, &mut |part| each(part.blend()))
}

/// [`at_size`]'s [`WarpPart`]s (both keys warped onto each in-between at the output size, as
/// detail transfer's candidates), handed to `each` one by one.
///
/// # Errors
/// As [`at_size`].
pub fn parts_at_size(span: &Span, how: &AtSize, each: &mut dyn FnMut(WarpPart) -> bool) -> Result<bool, ModelError> {
    let AtSize { res, full, size, backend, opts, flow } = *how;
    let Motion::Flow(motion) = &opts.motion else {
        return Err(ModelError::Data("drawing at the output size needs the flow motion (--motion flow)".into()));
    };
    let setup = FlowSetup::new(Keys::new(span, res, backend, opts), span, motion, flow);
    let full_span = Span { a: full.0, b: full.1, codes: &[], ts: &[] };
    let keys = full_keys(&setup, Keys::sized(&full_span, size, backend, opts));
    for &t in span.ts {
        if !each(sized_frame(&setup, &keys, t)?) {
            return Ok(false);
        }
    }
    Ok(true)
}

/// The in-betweens of `span`, with or without a model, handed to `each` in order as they are
/// drawn; `Ok(false)` once `each` said stop (it returns whether to go on). Without a model
/// (keys of `res × res` pixels, empty codes), from the keys' pixels alone: the flow motion on
/// the straight line needs no decoder, so a new video's in-betweens can be drawn while its
/// model trains. Blended by the refiner ρ where the options ask for it and the model has one.
/// The segment's flows (between the keys, to their footage) are computed once for all its
/// in-betweens.
///
/// # Errors
/// As [`along_with`]; without a model, [`ModelError::Untrained`] for what needs the decoder:
/// [`Motion::Manifold`], or a path that leaves the straight line.
pub fn each(
    model: Option<&Model>,
    res: usize,
    span: &Span,
    backend: &Backend,
    opts: &WarpOptions,
    flow: &FlowParams,
    each: &mut dyn FnMut(Vec<f32>) -> bool,
) -> Result<bool, ModelError> {
    let stopped = std::cell::Cell::new(false);
    let mut failed = None;
    // `refined` is the plain blend for a model without ρ.
    let done = for_each_part(&How { model, res, backend, opts, flow }, span, &|| stopped.get(), |part| {
        if stopped.get() {
            return;
        }
        let refined = match model {
            Some(model) if opts.refiner => super::refine::refined(model, &part),
            _ => Ok(part.blend()),
        };
        match refined {
            Ok(f) => stopped.set(!each(f)),
            Err(e) => {
                failed = Some(e);
                stopped.set(true);
            }
        }
    })?;
    failed.map_or(Ok(done && !stopped.get()), Err)
}

/// Both keys warped onto one in-between, and its weight t: the in-between is
/// [`WarpPart::blend`], and each warped key is a real frame aligned with it (detail transfer's
/// candidates on the warp's structure).
#[derive(Debug, Clone)]
pub struct WarpPart {
    pub a: Planar,
    pub b: Planar,
    pub t: f32,
    /// Blend by [`preserving_blend`](crate::synth::texture::preserving_blend) (the warp option `keep_texture`).
    pub keep_texture: bool,
    /// The keys' own fine-band energies carried onto the in-between (`fine_energy` warped
    /// by each key's motion): keep texture's target, so that what resampling lost comes back
    /// too. `None`: the warped keys' energies.
    pub energy: Option<(Vec<f32>, Vec<f32>)>,
    /// The warp option `fallback`: per pixel (`res × res`), how much of the warped blend to keep,
    /// and the plain dissolve of the unwarped keys that makes up the rest.
    pub fallback: Option<(Vec<f32>, Vec<f32>)>,
    /// The blend already drawn where the part was made (on the GPU, with the keys resident there):
    /// what [`WarpPart::blend`] returns; `energy` and `fallback` are then not carried.
    pub blended: Option<Vec<f32>>,
}

impl WarpPart {
    /// (1 − t)·a + t·b (or keep texture's blend), then the fallback's mix with the dissolve; a
    /// key's own pixels at t = 0 or 1. The blend drawn on the GPU where there is one (`blended`).
    pub fn blend(&self) -> Vec<f32> {
        if let Some(blended) = &self.blended {
            return blended.clone();
        }
        let mut out = self.warped_blend();
        if let Some((keep, dissolve)) = &self.fallback {
            use rayon::prelude::*;
            // Plane by plane, on the thread pool.
            let hw = keep.len().max(1);
            out.par_chunks_mut(hw).zip(dissolve.par_chunks(hw)).for_each(|(plane, dissolve)| {
                for ((o, d), k) in plane.iter_mut().zip(dissolve).zip(keep) {
                    *o = k * *o + (1.0 - k) * d;
                }
            });
        }
        out
    }

    /// The blend of the two warped keys, before any fallback.
    fn warped_blend(&self) -> Vec<f32> {
        let t = self.t;
        if self.keep_texture && t > 0.0 && t < 1.0 {
            let targets = self.energy.as_ref().map(|(ea, eb)| (&ea[..], &eb[..]));
            return preserving_blend_to(self.a.view(), self.b.view(), &|_| t, targets).into_vec();
        }
        self.a.iter().zip(self.b.iter()).map(|(p, q)| (1.0 - t) * p + t * q).collect()
    }
}

/// The [`WarpPart`]s of `span`, in order (see [`along_with`]).
///
/// # Errors
/// As [`along_with`].
pub fn parts(model: &Model, span: &Span, backend: &Backend, opts: &WarpOptions, flow: &FlowParams) -> Result<Vec<WarpPart>, ModelError> {
    let mut out = Vec::with_capacity(span.ts.len());
    let how = How { model: Some(model), res: model.meta.res(), backend, opts, flow };
    for_each_part(&how, span, &|| false, |part| out.push(part))?;
    Ok(out)
}

/// What draws a segment's warp: the model (or none), the frames' side, where the warps run,
/// the options and the key flows' DIS parameters.
#[derive(Clone, Copy)]
struct How<'a> {
    model: Option<&'a Model>,
    res: usize,
    backend: &'a Backend,
    opts: &'a WarpOptions,
    flow: &'a FlowParams,
}

/// Calls `each` with the [`WarpPart`] of every in-between of `span`, in order; `Ok(false)` when
/// `cancelled` said stop before one. The motion's setup is built once for the segment
/// ([`FlowSetup`], [`ManifoldSetup`]), then each in-between is that motion's frame
/// ([`flow_frame`], [`manifold_frame`]) from the fields decoded for it. Without a `model`
/// (frames of `res × res`, empty codes) only what needs no decoder is drawn.
fn for_each_part(how: &How, span: &Span, cancelled: &dyn Fn() -> bool, mut each: impl FnMut(WarpPart)) -> Result<bool, ModelError> {
    let How { model, res, backend, opts, flow } = *how;
    let Span { a, b, codes, ts } = *span;
    let k = model.map_or(0, Model::k);
    if codes.len() != ts.len() || a.code.len() != k || b.code.len() != k || codes.iter().any(|z| z.len() != k) {
        return Err(ModelError::Data(format!("interpolation: {} codes of |Z| = {k} for {} weights", codes.len(), ts.len())));
    }
    let decode = |what: &'static str, codes: &[Vec<f32>]| -> Result<Vec<f32>, ModelError> {
        let model = model.ok_or(ModelError::Untrained(what))?;
        Ok(model.fields(&codes.concat())?.flatten_all()?.to_vec1()?)
    };
    let keys = Keys::new(span, res, backend, opts);
    // In-betweens made side by side: one per thread of the pool on the CPU; on the GPU one at a
    // time (its queue serialises them anyway).
    let lanes = if matches!(backend, Backend::Cpu) { rayon::current_num_threads().max(1) } else { 1 };
    match &opts.motion {
        Motion::Flow(motion) => {
            let setup = FlowSetup::new(keys, span, motion, flow);
            // The bends x(z(t)) − x(line(t)), only where the path leaves the straight line (the
            // bend is what the detour changes); on the line the flow motion decodes nothing.
            let bends = |chunk: &[Vec<f32>], tchunk: &[f32]| -> Result<Option<Vec<f32>>, ModelError> {
                let line = line_codes(&a.code, &b.code, tchunk);
                let detour = chunk.iter().zip(&line).any(|(z, l)| z.iter().zip(l).any(|(p, q)| (p - q).abs() > 1e-5 * (1.0 + q.abs())));
                if !detour {
                    return Ok(None);
                }
                const BEND: &str = "a path that leaves the straight line between the keys";
                let (fields, straight) = (decode(BEND, chunk)?, decode(BEND, &line)?);
                Ok(Some(fields.iter().zip(&straight).map(|(p, q)| p - q).collect()))
            };
            in_order(codes, ts, lanes, cancelled, &mut each, bends, |bend, t| flow_frame(&setup, t, bend))
        }
        Motion::Manifold(motion) => {
            const MANIFOLD: &str = "the manifold's own motion";
            let setup = ManifoldSetup::new(keys, decode(MANIFOLD, &[a.code.clone(), b.code.clone()])?, motion.refine.map(|_| flow.clone()));
            // Every in-between's own field x(z(t)).
            let fields = |chunk: &[Vec<f32>], _: &[f32]| decode(MANIFOLD, chunk).map(Some);
            let frame = |field: Option<&[f32]>, t| manifold_frame(&setup, t, field.unwrap_or_default());
            in_order(codes, ts, lanes, cancelled, &mut each, fields, frame)
        }
    }
}

/// The parts of the in-betweens at `codes` and weights `ts`, handed to `each` in order: per
/// batch of [`DECODE_BATCH`] codes, `batch` decodes what its frames need (one field of
/// `2 × res × res` per in-between, or none), then `frame` makes in-between j's part from its
/// slice. On the CPU as many in-betweens side by side as the pool has threads (`lanes`; each
/// still forks its own work): the frames are independent, and a frame's many short parallel
/// sections leave a core idle between them. `cancelled` is asked once before each in-between,
/// in order; the ones before a "stop" are made, `Ok(false)` after.
fn in_order(
    codes: &[Vec<f32>],
    ts: &[f32],
    lanes: usize,
    cancelled: &dyn Fn() -> bool,
    each: &mut dyn FnMut(WarpPart),
    mut batch: impl FnMut(&[Vec<f32>], &[f32]) -> Result<Option<Vec<f32>>, ModelError>,
    frame: impl Fn(Option<&[f32]>, f32) -> Result<WarpPart, ModelError> + Sync,
) -> Result<bool, ModelError> {
    use rayon::prelude::*;
    for (chunk, tchunk) in codes.chunks(DECODE_BATCH).zip(ts.chunks(DECODE_BATCH)) {
        let fields = batch(chunk, tchunk)?;
        let fsize = fields.as_ref().map_or(0, |f| f.len() / chunk.len().max(1));
        let part = |j: usize| frame(fields.as_ref().map(|f| &f[j * fsize..(j + 1) * fsize]), tchunk[j]);
        let mut i = 0;
        while i < tchunk.len() {
            let want = lanes.min(tchunk.len() - i);
            let go = (0..want).take_while(|_| !cancelled()).count();
            let made: Vec<Result<WarpPart, ModelError>> =
                if go > 1 { (i..i + go).into_par_iter().map(part).collect() } else { (i..i + go).map(part).collect() };
            for part in made {
                each(part?);
            }
            if go < want {
                return Ok(false);
            }
            i += go;
        }
    }
    Ok(true)
}

/// A GPU warp's failure as the model layer's error, with the hint to use the CPU.
fn gpu_err(e: crate::gpu::GpuError) -> ModelError {
    ModelError::Gpu(e)
}

/// The displacement field `u` (`2 × res × res`) after a shift `s` in front of it:
/// u′(p) = s(p) + u(p + s(p)), so that one resampling by u′ does both.
fn compose(backend: &Backend, u: &[f32], shift: &[f32], res: usize) -> Result<Vec<f32>, ModelError> {
    let moved = backend.warp(PlanarRef::new(u, 2, res, res), shift, (res, res)).map_err(gpu_err)?;
    Ok(shift.iter().zip(&moved).map(|(s, m)| s + m).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fallback mixes, pixel by pixel, the warped blend (weight `keep`) with the dissolve:
    /// keep 1 is the warped blend, keep 0 the dissolve, ½ their mean, in every channel.
    #[test]
    fn fallback_mixes_the_warped_blend_with_the_dissolve() {
        let res = 4;
        let hw = res * res;
        let a: Vec<f32> = (0..3 * hw).map(|i| (i % 7) as f32 / 7.0).collect();
        let b: Vec<f32> = (0..3 * hw).map(|i| (i % 5) as f32 / 5.0).collect();
        let dissolve: Vec<f32> = (0..3 * hw).map(|i| (i % 3) as f32 / 3.0).collect();
        let (a, b) = (Planar::new(a, 3, res, res), Planar::new(b, 3, res, res));
        let part = WarpPart { a, b, t: 0.25, keep_texture: false, energy: None, fallback: None, blended: None };
        let warped = part.blend();
        let keep: Vec<f32> = (0..hw).map(|p| [1.0, 0.0, 0.5][p % 3]).collect();
        let mixed = WarpPart { fallback: Some((keep.clone(), dissolve.clone())), ..part }.blend();
        for i in 0..3 * hw {
            let k = keep[i % hw];
            assert!((mixed[i] - (k * warped[i] + (1.0 - k) * dissolve[i])).abs() < 1e-6, "{i}");
        }
    }
}
