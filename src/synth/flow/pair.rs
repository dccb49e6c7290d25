//! Flows both ways between two images, and the forward–backward check on such a pair
//! (Sundaram, Brox & Keutzer, "Dense point trajectories by GPU-accelerated large displacement
//! optical flow", ECCV 2010): a pixel's flow is trusted when following it and then the flow
//! back lands where it started, |F_f + F_b(p + F_f)|² < 0.01·(|F_f|² + |F_b(p + F_f)|²) + 0.5.

use super::{dis_flow, FlowParams, Plane};
use crate::image_buf::PlanarRef;

/// The flows of `a` and `b` into each other, computed in parallel:
/// `(dis_flow(a, b), dis_flow(b, a))` — the first warps `b` onto `a`, the second `a` onto `b`.
pub fn dis_flow_pair(a: PlanarRef<'_>, b: PlanarRef<'_>, params: &FlowParams) -> (Vec<f32>, Vec<f32>) {
    rayon::join(|| dis_flow(a, b, params), || dis_flow(b, a, params))
}

/// Which pixels of `ff` (`2 × h × w`) pass the forward–backward check against `fb`, the flow
/// the other way: `fb` is sampled at `p + ff(p)` bilinearly, clamped to the image, exactly as
/// `warp_cpu` samples it (`fb` as a two-plane image). Images smaller than 2 × 2 compare each pixel with
/// itself.
pub fn consistent(ff: &[f32], fb: &[f32], h: usize, w: usize) -> Vec<bool> {
    let hw = h * w;
    assert_eq!(ff.len(), 2 * hw, "consistent: forward flow size");
    assert_eq!(fb.len(), 2 * hw, "consistent: backward flow size");
    let sampled = h >= 2 && w >= 2;
    let (bu, bv) = (Plane { w, h, data: fb[..hw].to_vec() }, Plane { w, h, data: fb[hw..].to_vec() });
    (0..hw)
        .map(|p| {
            let (fx, fy) = (ff[p], ff[hw + p]);
            let (bx, by) = if sampled {
                let (x, y) = ((p % w) as f32 + fx, (p / w) as f32 + fy);
                (bu.sample(x, y), bv.sample(x, y))
            } else {
                (fb[p], fb[hw + p])
            };
            let sum = (fx + bx).powi(2) + (fy + by).powi(2);
            sum < 0.01 * (fx * fx + fy * fy + bx * bx + by * by) + 0.5
        })
        .collect()
}
