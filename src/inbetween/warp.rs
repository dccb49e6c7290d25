//! `warp`: interpolation between keyframes by the manifold (paper §3.2): keyframes are
//! embedded in Z, a path z(t) gives the fields x(t), and each in-between is the t-weighted
//! blend of both keyframes warped onto it:
//! f(t) = (1 − t)·D(f_A, x(t) − x_A) + t·D(f_B, x(t) − x_B).
//!
//! In-between k of N stands at t = k/(N + 1). [`interpolate`] is the straight line; [`along`]
//! takes any path (the points z and weights t come from `crate::path`). Everything here is
//! inference: plain loops around the decoder's forward pass, the warps on a [`Backend`].

use super::Span;
use crate::gpu::Backend;
use crate::keys::Key;
use crate::model::train::distill::consistent;
use crate::model::warp::warp_bicubic_cpu;
use crate::model::{Model, ModelError};
use crate::pixels::planar;
use crate::synth::flow::{dis_flow, FlowParams};

/// Frames between keys `a` and `b` at times `ts` on the straight line (planar f32, model
/// resolution), warped on the CPU.
///
/// # Errors
/// Decoder failures, or codes of the wrong length.
pub fn interpolate(model: &Model, a: &Key, b: &Key, ts: &[f32]) -> Result<Vec<Vec<f32>>, ModelError> {
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(&za, &zb)| (1.0 - t) * za + t * zb).collect()).collect();
    along(model, &Span { a, b, codes: &codes, ts }, &Backend::Cpu)
}

/// Codes decoded per forward pass, so a long segment does not hold every field at once.
const DECODE_BATCH: usize = 32;

/// The in-betweens of `span` at arbitrary path points, the warps on `backend`:
/// frame i = (1 − tᵢ)·D(f_A, x(zᵢ) − x_A) + tᵢ·D(f_B, x(zᵢ) − x_B). A weight of exactly 0 or 1 gives that
/// key's own pixels.
///
/// # Errors
/// Decoder or GPU failures, or codes of the wrong length.
pub fn along(model: &Model, span: &Span, backend: &Backend) -> Result<Vec<Vec<f32>>, ModelError> {
    along_with(model, span, backend, &WarpOptions::default(), &FlowParams::default())
}

/// How the warp method resamples and refines. The default refines by flow and samples
/// bicubically: on the held-out gaps of the demo and of a second clip it is the setting that is
/// never far below DIS flow and keeps the most sharpness (README, method table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct WarpOptions {
    /// Refine the manifold's alignment of the two keys by optical flow (see [`along_with`]).
    pub refine: bool,
    /// With `refine`: follow the residual flow only as far as it passes the forward–backward
    /// check where it moves pixels (the trusted share of those pixels).
    pub trusted: bool,
    /// Bicubic (Catmull–Rom) sampling of the keys instead of bilinear; on the CPU.
    pub bicubic: bool,
}

impl Default for WarpOptions {
    fn default() -> Self {
        Self { refine: true, trusted: false, bicubic: true }
    }
}

impl WarpOptions {
    /// The paper's warp: no refinement, bilinear.
    pub const PLAIN: Self = Self { refine: false, trusted: false, bicubic: false };
}

/// [`along`] with options. With `refine`, the two keys warped onto the in-between by the
/// manifold, W_A and W_B, still disagree where the field is wrong; the DIS flow r from W_A to
/// W_B (W_A(p) ≈ W_B(p + r(p))) measures that residual motion, and the two meet part way:
/// (1 − t)·W_A(p − t·r(p)) + t·W_B(p + (1 − t)·r(p)). The manifold carries the large, nonlinear
/// motion of long gaps, the flow the residual a short gap leaves. Each key is still resampled
/// once: the residual shift s is composed with the key's field, u′(p) = s(p) + u(p + s(p)).
///
/// # Errors
/// As [`along`].
pub fn along_with(
    model: &Model,
    span: &Span,
    backend: &Backend,
    opts: &WarpOptions,
    flow: &FlowParams,
) -> Result<Vec<Vec<f32>>, ModelError> {
    let Span { a, b, codes, ts } = *span;
    let res = model.meta.res();
    let k = model.k();
    if codes.len() != ts.len() || a.code.len() != k || b.code.len() != k || codes.iter().any(|z| z.len() != k) {
        return Err(ModelError::Data(format!("interpolation: {} codes of |Z| = {k} for {} weights", codes.len(), ts.len())));
    }
    let fsize = 2 * res * res;
    let keys: Vec<f32> = a.code.iter().chain(&b.code).copied().collect();
    let key_fields: Vec<f32> = model.fields(&keys)?.flatten_all()?.to_vec1()?;
    let (xa, xb) = (&key_fields[..fsize], &key_fields[fsize..2 * fsize]);
    let (fa, fb) = (planar(&a.pixels, res), planar(&b.pixels, res));
    let gpu_err = |e: crate::gpu::GpuError| ModelError::Data(format!("GPU warp: {e}"));
    let sample = |img: &[f32], u: &[f32]| -> Result<Vec<f32>, ModelError> {
        if opts.bicubic {
            Ok(warp_bicubic_cpu(img, 3, res, res, u).into_iter().map(|v| v.clamp(0.0, 1.0)).collect())
        } else {
            backend.warp(img, 3, (res, res), u, (res, res)).map_err(gpu_err)
        }
    };
    let mut out = Vec::with_capacity(ts.len());
    for (chunk, tchunk) in codes.chunks(DECODE_BATCH).zip(ts.chunks(DECODE_BATCH)) {
        let fields: Vec<f32> = model.fields(&chunk.concat())?.flatten_all()?.to_vec1()?;
        for (i, &t) in tchunk.iter().enumerate() {
            if t == 0.0 || t == 1.0 {
                out.push(if t == 0.0 { fa.clone() } else { fb.clone() });
                continue;
            }
            let xt = &fields[i * fsize..(i + 1) * fsize];
            let mut ua: Vec<f32> = xt.iter().zip(xa).map(|(p, q)| p - q).collect();
            let mut ub: Vec<f32> = xt.iter().zip(xb).map(|(p, q)| p - q).collect();
            if opts.refine {
                let wa = backend.warp(&fa, 3, (res, res), &ua, (res, res)).map_err(gpu_err)?;
                let wb = backend.warp(&fb, 3, (res, res), &ub, (res, res)).map_err(gpu_err)?;
                let mut r = dis_flow(&wa, &wb, 3, res, res, flow);
                if opts.trusted {
                    // Scale the whole residual by how self-consistent it is where it moves
                    // anything: a flow that fails its forward–backward check (a long gap, a
                    // change of appearance) is not followed. One factor per frame, no seams.
                    let back = dis_flow(&wb, &wa, 3, res, res, flow);
                    let trust = moving_trust(&r, &back, res);
                    r.iter_mut().for_each(|v| *v *= trust);
                }
                let compose = |u: &[f32], k: f32| -> Result<Vec<f32>, ModelError> {
                    let shift: Vec<f32> = r.iter().map(|v| k * v).collect();
                    let moved = backend.warp(u, 2, (res, res), &shift, (res, res)).map_err(gpu_err)?;
                    Ok(shift.iter().zip(&moved).map(|(s, m)| s + m).collect())
                };
                ua = compose(&ua, -t)?;
                ub = compose(&ub, 1.0 - t)?;
            }
            let (wa, wb) = (sample(&fa, &ua)?, sample(&fb, &ub)?);
            out.push(wa.iter().zip(&wb).map(|(p, q)| (1.0 - t) * p + t * q).collect());
        }
    }
    Ok(out)
}

/// The share of the pixels that `r` moves by more than half a pixel whose flow passes the
/// forward–backward check against `back`; 1 when it moves nothing.
fn moving_trust(r: &[f32], back: &[f32], res: usize) -> f32 {
    let hw = res * res;
    let ok = consistent(r, back, res, res);
    let moving: Vec<usize> = (0..hw).filter(|&p| r[p].hypot(r[hw + p]) > 0.5).collect();
    if moving.is_empty() {
        return 1.0;
    }
    moving.iter().filter(|&&p| ok[p]).count() as f32 / moving.len() as f32
}
