//! How far the flow between two keys can be trusted: where their pixels bear it out (the flow
//! motion's fallback towards the dissolve, `--fallback`).

use crate::image_buf::warp_cpu;
use crate::image_buf::PlanarRef;
use crate::synth::texture::box_blur;

/// The difference between two frames that no motion explains (sensor noise and compression,
/// summed over the three channels, on the 0–1 scale): [`motion_support`]'s floor.
const NOISE: f32 = 0.01;

/// How much the flow between two keys is borne out by their pixels, per pixel of `target`
/// (`res × res`, in 0..1): 1 where the source warped by `flow` (`target(p) ≈ source(p + flow(p))`)
/// leaves at most half of the difference there is without the warp, 0 where it leaves as much or
/// more, linear between; both differences are colour-summed absolute differences averaged over a
/// window of side 2·(res/32) + 1, and `NOISE` is added to the unwarped one. Where the flow
/// explains nothing (a wrong match, a change of appearance, motion on flat ground that the
/// pixels cannot tell) following it only moves things to the wrong place; where it explains the
/// difference, it is the motion.
///
/// # Panics
/// If `target` and `source` differ in shape.
pub fn motion_support(target: PlanarRef<'_>, source: PlanarRef<'_>, flow: &[f32]) -> Vec<f32> {
    assert!(target.same_size(source) && target.c() == source.c(), "motion_support: target and source differ in shape");
    let (h, w, hw) = (target.h(), target.w(), target.hw());
    let warped = warp_cpu(source, flow);
    let (mut still, mut moved) = (vec![0f32; hw], vec![0f32; hw]);
    for c in 0..3 {
        let (t, s, m) = (target.plane(c), source.plane(c), warped.plane(c));
        for p in 0..hw {
            still[p] += (t[p] - s[p]).abs();
            moved[p] += (t[p] - m[p]).abs();
        }
    }
    let r = (h / 32).max(1);
    let (still, moved) = (box_blur(&still, h, w, r), box_blur(&moved, h, w, r));
    still.iter().zip(&moved).map(|(&e0, &ew)| (2.0 * (1.0 - ew / (e0 + NOISE))).clamp(0.0, 1.0)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let (source, target) = (PlanarRef::new(&source, 3, res, res), PlanarRef::new(&target, 3, res, res));
        let flow_of = |u: f32| -> Vec<f32> { [vec![u; hw], vec![0.0; hw]].concat() };
        let interior = |m: &[f32]| -> Vec<f32> {
            (0..hw).filter(|p| (6..res - 6).contains(&(p % res)) && (6..res - 6).contains(&(p / res))).map(|p| m[p]).collect()
        };
        let right = interior(&motion_support(target, source, &flow_of(-2.0)));
        assert!(right.iter().all(|&m| m > 0.99), "true flow: min {}", right.iter().copied().fold(1.0, f32::min));
        for (name, u) in [("no flow", 0.0), ("opposite flow", 2.0)] {
            let wrong = interior(&motion_support(target, source, &flow_of(u)));
            let mean = wrong.iter().sum::<f32>() / wrong.len() as f32;
            assert!(mean < 0.15, "{name}: mean support {mean}");
        }
        let same = motion_support(source, source, &flow_of(0.0));
        assert!(same.iter().all(|&m| (m - 1.0).abs() < 1e-6));
    }
}
