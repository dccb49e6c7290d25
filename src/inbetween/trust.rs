//! How far the two warped keys can be trusted where they disagree: Super SloMo's visibility
//! weights and the share of a residual flow that passes its forward–backward check (the
//! manifold motion's `--visibility`, `--trusted` and per-pixel trust options).

use crate::model::warp::warp_cpu;
use crate::synth::flow::consistent;
use crate::synth::texture::box_blur;

/// The difference between two frames that no motion explains (sensor noise and compression,
/// summed over the three channels, on the 0–1 scale): [`motion_support`]'s floor.
const NOISE: f32 = 0.01;

/// How much the flow between two keys is borne out by their pixels, per pixel of `target`
/// (`res × res`, in 0..1): 1 where the source warped by `flow` (`target(p) ≈ source(p + flow(p))`)
/// leaves at most half of the difference there is without the warp, 0 where it leaves as much or
/// more, linear between; both differences are colour-summed absolute differences averaged over a
/// window of side 2·(res/32) + 1, and [`NOISE`] is added to the unwarped one. Where the flow
/// explains nothing (a wrong match, a change of appearance, motion on flat ground that the
/// pixels cannot tell) following it only moves things to the wrong place; where it explains the
/// difference, it is the motion.
pub fn motion_support(target: &[f32], source: &[f32], flow: &[f32], res: usize) -> Vec<f32> {
    let hw = res * res;
    let warped = warp_cpu(source, 3, res, res, flow);
    let (mut still, mut moved) = (vec![0f32; hw], vec![0f32; hw]);
    for c in 0..3 {
        let span = c * hw..(c + 1) * hw;
        let (t, s, w) = (&target[span.clone()], &source[span.clone()], &warped[span]);
        for p in 0..hw {
            still[p] += (t[p] - s[p]).abs();
            moved[p] += (t[p] - w[p]).abs();
        }
    }
    let r = (res / 32).max(1);
    let (still, moved) = (box_blur(&still, res, res, r), box_blur(&moved, res, res, r));
    still.iter().zip(&moved).map(|(&e0, &ew)| (2.0 * (1.0 - ew / (e0 + NOISE))).clamp(0.0, 1.0)).collect()
}

/// Super SloMo's visibility weights (V₀, V₁) from the forward–backward consistency of the
/// residual flows between the two warped keys: `ab` from W_A to W_B (W_A(p) ≈ W_B(p + ab(p)))
/// and `ba` back. Where W_A's content has no consistent match in W_B, W_B does not see it and
/// gets weight 0 there (and the other way round); where both or neither check pass, the blend
/// stays (1 − t, t). Returns the per-pixel weight of B, (t·V_B) / ((1 − t)·V_A + t·V_B), the
/// 0/1 visibilities softened by a 3×3 mean so that no seam appears.
pub fn visibility(ab: &[f32], ba: &[f32], res: usize, t: f32) -> Vec<f32> {
    let vb = soft_mask(&consistent(ab, ba, res, res), res, 1);
    let va = soft_mask(&consistent(ba, ab, res, res), res, 1);
    va.iter()
        .zip(&vb)
        .map(|(&va, &vb)| {
            let (wa, wb) = ((1.0 - t) * (0.05 + va), t * (0.05 + vb));
            wb / (wa + wb)
        })
        .collect()
}

/// A pass/fail mask (`res × res`) as 0/1, averaged over a clipped square window of `radius`.
pub(crate) fn soft_mask(mask: &[bool], res: usize, radius: usize) -> Vec<f32> {
    let ones: Vec<f32> = mask.iter().map(|&ok| f32::from(u8::from(ok))).collect();
    box_blur(&ones, res, res, radius)
}

/// The share of the pixels that `r` moves by more than half a pixel whose flow passes the
/// forward–backward check against `back`; 1 when it moves nothing.
pub(crate) fn moving_trust(r: &[f32], back: &[f32], res: usize) -> f32 {
    let hw = res * res;
    let ok = consistent(r, back, res, res);
    let moving: Vec<usize> = (0..hw).filter(|&p| r[p].hypot(r[hw + p]) > 0.5).collect();
    if moving.is_empty() {
        return 1.0;
    }
    moving.iter().filter(|&&p| ok[p]).count() as f32 / moving.len() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visibility_is_t_where_both_keys_see_and_drops_the_key_that_does_not() {
        let res = 16;
        let hw = res * res;
        let still = vec![0.0f32; 2 * hw];
        for w in visibility(&still, &still, res, 0.3) {
            assert!((w - 0.3).abs() < 1e-6, "{w}");
        }
        // An object at x 4..8 in W_A sits at x 8..12 in W_B over a still background: W_A's
        // background at 8..12 is covered in W_B (B does not see it: A's weight), W_B's
        // background at 4..8 was covered in W_A (A does not see it: B's weight).
        let (mut ab, mut ba) = (still.clone(), still);
        for y in 0..res {
            for x in 4..8 {
                ab[y * res + x] = 4.0;
                ba[y * res + x + 4] = -4.0;
            }
        }
        let w = visibility(&ab, &ba, res, 0.5);
        assert!(w[8 * res + 10] < 0.06, "B kept weight where it does not see: {}", w[8 * res + 10]);
        assert!(w[8 * res + 6] > 0.94, "A kept weight where it does not see: {}", w[8 * res + 6]);
        assert!((w[8 * res + 14] - 0.5).abs() < 1e-6, "where both see, (1 − t, t): {}", w[8 * res + 14]);
        assert!((w[8 * res + 1] - 0.5).abs() < 1e-6, "where both see, (1 − t, t): {}", w[8 * res + 1]);
    }

    /// A texture moved 2 px to the right: the true flow explains the difference (support 1 in
    /// the interior), no flow or the opposite flow explains none of it (support near 0), and
    /// identical frames with no flow support it wherever the difference is under the noise.
    #[test]
    fn motion_support_is_one_where_the_flow_explains_the_difference_and_zero_where_not() {
        let res = 32;
        let hw = res * res;
        let tex = |x: f32, y: f32| 0.5 + 0.3 * (0.9 * x).sin() * (0.7 * y + 0.3).cos();
        let frame = |dx: f32| -> Vec<f32> { (0..3 * hw).map(|i| tex((i % res) as f32 - dx, ((i % hw) / res) as f32)).collect() };
        // target(p) = source(p + flow(p)): the target is the source moved 2 px right, flow −2.
        let (source, target) = (frame(0.0), frame(2.0));
        let flow_of = |u: f32| -> Vec<f32> { [vec![u; hw], vec![0.0; hw]].concat() };
        let interior = |m: &[f32]| -> Vec<f32> {
            (0..hw).filter(|p| (6..res - 6).contains(&(p % res)) && (6..res - 6).contains(&(p / res))).map(|p| m[p]).collect()
        };
        let right = interior(&motion_support(&target, &source, &flow_of(-2.0), res));
        assert!(right.iter().all(|&m| m > 0.99), "true flow: min {}", right.iter().copied().fold(1.0, f32::min));
        for (name, u) in [("no flow", 0.0), ("opposite flow", 2.0)] {
            let wrong = interior(&motion_support(&target, &source, &flow_of(u), res));
            let mean = wrong.iter().sum::<f32>() / wrong.len() as f32;
            assert!(mean < 0.15, "{name}: mean support {mean}");
        }
        let same = motion_support(&source, &source, &flow_of(0.0), res);
        assert!(same.iter().all(|&m| (m - 1.0).abs() < 1e-6));
    }
}
