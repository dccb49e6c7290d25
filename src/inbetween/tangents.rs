//! `tangents`: the flow motion between two keys of one clip leaves and reaches each key the way
//! the footage moves there, instead of on the straight line between them.
//!
//! Every pixel p of key A travels to where F₀₁ takes it in B, on the cubic Hermite curve
//! P(s) = h₀₁(s)·F₀₁ + h₁₀(s)·m_A + h₁₁(s)·m_B (s ∈ [0, 1], h the Hermite basis), whose end
//! tangents are the clip's own motion at the keys: m_A from the flow between A and the kept frame
//! a few frames beyond it on the far side from B (the footage that leads into the segment,
//! never a frame inside it), scaled from px per frame to px per segment; m_B likewise from B and
//! the frame past it, read where p arrives. B's pixels travel back to A alike. With both tangents
//! equal to the chord F₀₁ the curve is the straight line s·F₀₁, so a key without footage (an
//! image, a pose, a clip's first or last frame) keeps the straight line at its end (this is
//! Quadratic Video Interpolation's idea, Xu et al. 2019, with a cubic in place of its
//! constant acceleration so that both ends are met).
//!
//! How far the footage's motion at a key predicts the motion inside a segment falls with the
//! segment's length: the tangents count in full up to [`FULL_UNTIL`] kept frames between the
//! keys and fade to the chord at [`NONE_FROM`] (on a prototype, whole tangents helped up to
//! [`FULL_UNTIL`] kept frames and hurt on longer gaps). The measured gains of the default and the
//! figures behind each constant are in `docs/methods.md`.

use crate::image_buf::warp_cpu;
use crate::image_buf::PlanarRef;
use crate::keys::Key;
use crate::synth::flow::{dis_flow, FlowParams};

/// How much of the footage's tangent a short segment takes; the rest is the chord's. A
/// one-sided difference measures the motion a frame or two beside the key, and where the motion
/// turns at a key it points the wrong way: halfway keeps most of the gain, and with it no gap
/// size of three recordings' held-out gaps fell below the flow baseline; the whole tangent gained
/// more on some gaps but lost where the person turns at a key (`docs/methods.md`).
pub const SHRINK: f32 = 0.5;
/// Up to this many kept frames between the keys the tangents are the footage's in full
/// ([`SHRINK`] of it).
pub const FULL_UNTIL: usize = 32;
/// From this many kept frames between the keys on, the straight line (the chord).
pub const NONE_FROM: usize = 64;

/// The end tangents of both keys' paths (px per segment, `2 × res × res` each), for the
/// in-between offsets of [`Tangents::offsets`].
#[derive(Debug, Clone)]
pub struct Tangents {
    /// A's pixels: their tangent leaving A, and at their arrival in B.
    a_start: Vec<f32>,
    a_end: Vec<f32>,
    /// B's pixels (travelling back, s from 1 to 0): their tangent leaving B, and arriving at A.
    b_start: Vec<f32>,
    b_end: Vec<f32>,
}

/// How much of the footage's tangent a segment of `length` kept frames takes: 1 up to
/// [`FULL_UNTIL`], falling linearly to 0 at [`NONE_FROM`].
pub fn weight(length: usize) -> f32 {
    if length <= FULL_UNTIL {
        1.0
    } else if length >= NONE_FROM {
        0.0
    } else {
        (NONE_FROM - length) as f32 / (NONE_FROM - FULL_UNTIL) as f32
    }
}

impl Tangents {
    /// The tangents of the segment from `a` to `b` (planar f32 keys `fa`, `fb`; their flows
    /// both ways `f01`, `f10`), or `None` where neither key has footage outside the segment
    /// (the keys not frames of one segment of the clip, or the segment too long: the straight
    /// line as before). The flows to the footage use `params` (the key flow's).
    pub fn of(
        a: &Key,
        b: &Key,
        (fa, fb): (PlanarRef<'_>, PlanarRef<'_>),
        (f01, f10): (&[f32], &[f32]),
        params: &FlowParams,
    ) -> Option<Self> {
        let res = fa.h();
        let (ga, gb) = (a.footage.as_ref()?, b.footage.as_ref()?);
        let length = ga.index.abs_diff(gb.index);
        let k = SHRINK * weight(length);
        let (na, nb) = (ga.outside(gb), gb.outside(ga));
        if k == 0.0 || (na.is_none() && nb.is_none()) {
            return None;
        }
        // The flow from a key to its neighbour: where each of the key's pixels was (A) or
        // will be (B) that many frames away, so −flow/distance (A) and flow/distance (B) are
        // the motion per frame towards the segment's other end.
        let to_neighbour = |key: PlanarRef<'_>, n: &crate::keys::Neighbour, sign: f32| {
            let other = crate::pixels::planar_image(&n.pixels, res);
            let scale = sign * length as f32 / n.distance as f32;
            dis_flow(key, other.view(), params).into_iter().map(|v| scale * v).collect::<Vec<f32>>()
        };
        let (ma, mb) = rayon::join(|| na.map(|n| to_neighbour(fa, n, -1.0)), || nb.map(|n| to_neighbour(fb, n, 1.0)));
        // Partly the chord (A's pixels' chord is F₀₁, B's F₁₀ travelling back).
        let mix = |chord: &[f32], m: Option<Vec<f32>>| -> Vec<f32> {
            m.map_or_else(|| chord.to_vec(), |m| chord.iter().zip(&m).map(|(c, m)| c + k * (m - c)).collect())
        };
        let a_start = mix(f01, ma);
        // B's tangent travelling forward is m_B; travelling back it is −m_B.
        let b_start = mix(f10, mb.map(|m| m.into_iter().map(|v| -v).collect()));
        // Each key's tangent read where the other key's pixels arrive.
        let a_end = arrive(&b_start, f01, fa);
        let b_end = arrive(&a_start, f10, fa);
        Some(Self { a_start, a_end, b_start, b_end })
    }

    /// Where the pixels of each key are at `t`, as offsets from their place in that key:
    /// (A's pixels, P(t); B's pixels, on their way back at 1 − t). `f01`, `f10`: the flows
    /// [`Tangents::of`] was given.
    pub fn offsets(&self, t: f32, f01: &[f32], f10: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let along = |s: f32, chord: &[f32], m0: &[f32], m1: &[f32]| -> Vec<f32> {
            let [h01, h10, h11] = hermite(s);
            chord.iter().zip(m0).zip(m1).map(|((c, a), b)| h01 * c + h10 * a + h11 * b).collect()
        };
        rayon::join(|| along(t, f01, &self.a_start, &self.a_end), || along(1.0 - t, f10, &self.b_start, &self.b_end))
    }
}

/// The tangent field `m` of the other key's pixels, travelling the other way, read where `flow`
/// carries each pixel: −m(p + flow(p)), on the frame of `key`.
fn arrive(m: &[f32], flow: &[f32], key: PlanarRef<'_>) -> Vec<f32> {
    warp_cpu(PlanarRef::new(m, 2, key.h(), key.w()), flow).into_vec().into_iter().map(|v| -v).collect()
}

/// The cubic Hermite basis at s for the end point and the two end tangents (the start point is
/// the origin): [h₀₁, h₁₀, h₁₁] = [3s² − 2s³, s³ − 2s² + s, s³ − s²].
pub fn hermite(s: f32) -> [f32; 3] {
    let (s2, s3) = (s * s, s * s * s);
    [3.0 * s2 - 2.0 * s3, s3 - 2.0 * s2 + s, s3 - s2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hermite_meets_its_ends_and_is_the_line_for_chord_tangents() {
        assert_eq!(hermite(0.0), [0.0, 0.0, 0.0]);
        assert_eq!(hermite(1.0), [1.0, 0.0, 0.0]);
        for s in [0.1f32, 0.37, 0.5, 0.9] {
            let [a, b, c] = hermite(s);
            assert!((a + b + c - s).abs() < 1e-6, "{s}");
            // Derivatives at the ends by finite differences: 1 for h₁₀ at 0, 1 for h₁₁ at 1.
        }
        let e = 1e-3f32;
        assert!((hermite(e)[1] / e - 1.0).abs() < 1e-2);
        assert!(((hermite(1.0)[2] - hermite(1.0 - e)[2]) / e - 1.0).abs() < 1e-2);
        assert!((hermite(e)[0] / e).abs() < 1e-2 && (hermite(e)[2] / e).abs() < 1e-2);
    }

    #[test]
    fn weight_is_full_then_fades_to_none() {
        assert_eq!(weight(8), 1.0);
        assert_eq!(weight(FULL_UNTIL), 1.0);
        assert!((weight((FULL_UNTIL + NONE_FROM) / 2) - 0.5).abs() < 1e-6);
        assert_eq!(weight(NONE_FROM), 0.0);
        assert_eq!(weight(500), 0.0);
    }
}
