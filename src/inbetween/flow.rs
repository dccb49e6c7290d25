//! `flow`: classical optical-flow interpolation between the two keys, the baseline a learned
//! method has to beat. DIS flows both ways between the keys, F₀₁ and F₁₀ (backward-warp
//! convention: f_A(p) ≈ f_B(p + F₀₁(p))), the intermediate flows of Super SloMo (Jiang et al.
//! 2018, eq. 4) F_t→0 = −(1 − t)t·F₀₁ + t²·F₁₀ and F_t→1 = (1 − t)²·F₀₁ − t(1 − t)·F₁₀, both
//! keys backward-warped to t and blended (1 − t, t). The path's codes are not used: the motion
//! is the flow's straight line in time.

use super::Span;
use crate::gpu::{Backend, GpuError};
use crate::synth::flow::{dis_flow, FlowParams};

/// The flow in-betweens of `span` at its weights, the warps on `backend`. A weight of exactly 0
/// or 1 gives that key's own pixels.
///
/// # Errors
/// GPU failures.
pub fn flow(res: usize, span: &Span, params: &FlowParams, backend: &Backend) -> Result<Vec<Vec<f32>>, GpuError> {
    let (fa, fb) = span.planar_keys(res);
    // The two directions side by side (most of DIS runs on one thread).
    let (f01, f10) = rayon::join(|| dis_flow(&fa, &fb, 3, res, res, params), || dis_flow(&fb, &fa, 3, res, res, params));
    span.ts
        .iter()
        .map(|&t| {
            if t == 0.0 || t == 1.0 {
                return Ok(if t == 0.0 { fa.clone() } else { fb.clone() });
            }
            let (ft0, ft1) = intermediate_flows(&f01, &f10, t);
            let wa = backend.warp(&fa, 3, (res, res), &ft0, (res, res))?;
            let wb = backend.warp(&fb, 3, (res, res), &ft1, (res, res))?;
            Ok(wa.iter().zip(&wb).map(|(p, q)| (1.0 - t) * p + t * q).collect())
        })
        .collect()
}

/// Super SloMo's intermediate flows (F_t→0, F_t→1) from F₀₁ and F₁₀.
pub fn intermediate_flows(f01: &[f32], f10: &[f32], t: f32) -> (Vec<f32>, Vec<f32>) {
    let s = 1.0 - t;
    let ft0 = f01.iter().zip(f10).map(|(a, b)| -s * t * a + t * t * b).collect();
    let ft1 = f01.iter().zip(f10).map(|(a, b)| s * s * a - t * s * b).collect();
    (ft0, ft1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intermediate_flows_are_linear_motion_for_opposite_flows() {
        // A constant motion d from A to B: F₀₁ = d, F₁₀ = −d. At t the frame is A moved by t·d,
        // so F_t→0 = −t·d and F_t→1 = (1 − t)·d.
        let (f01, f10) = (vec![2.0f32, -4.0], vec![-2.0f32, 4.0]);
        let (ft0, ft1) = intermediate_flows(&f01, &f10, 0.25);
        assert!((ft0[0] + 0.5).abs() < 1e-6 && (ft0[1] - 1.0).abs() < 1e-6, "{ft0:?}");
        assert!((ft1[0] - 1.5).abs() < 1e-6 && (ft1[1] + 3.0).abs() < 1e-6, "{ft1:?}");
    }

    #[test]
    fn a_shifted_square_is_interpolated_halfway() {
        use crate::keys::Key;
        // A bright 8×8 square moving 4 px right over a 32² frame: the middle in-between has it
        // 2 px right, which the flow method gets far closer than a cross-fade does.
        let res = 32;
        let square = |x0: usize| -> Vec<u8> {
            let mut px = vec![20u8; res * res * 3];
            for y in 12..20 {
                for x in x0..x0 + 8 {
                    px[(y * res + x) * 3..(y * res + x) * 3 + 3].fill(230);
                }
            }
            px
        };
        let a = Key { pixels: square(10), code: vec![] };
        let b = Key { pixels: square(14), code: vec![] };
        let truth = crate::pixels::planar(&square(12), res);
        let span = Span { a: &a, b: &b, codes: &[], ts: &[0.5] };
        let out = flow(res, &span, &FlowParams::default(), &Backend::Cpu).unwrap();
        let fade = super::super::crossfade::crossfade(res, &span);
        let err = |f: &[f32]| f.iter().zip(&truth).map(|(p, q)| (p - q).abs()).sum::<f32>() / truth.len() as f32;
        assert!(err(&out[0]) < 0.5 * err(&fade[0]), "flow {} vs cross-fade {}", err(&out[0]), err(&fade[0]));
    }
}
