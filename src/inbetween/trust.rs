//! How far the two warped keys can be trusted where they disagree: Super SloMo's visibility
//! weights and the share of a residual flow that passes its forward–backward check (the
//! manifold motion's `--visibility`, `--trusted` and per-pixel trust options).

use crate::model::train::distill::consistent;
use crate::synth::texture::box_blur;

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
}
