//! `flow`: classical optical-flow interpolation between the two keys, the baseline a learned
//! method has to beat. DIS flows both ways between the keys, F₀₁ and F₁₀ (backward-warp
//! convention: f_A(p) ≈ f_B(p + F₀₁(p))), the intermediate flows of Super SloMo (Jiang et al.
//! 2018, eq. 4) F_t→0 = −(1 − t)t·F₀₁ + t²·F₁₀ and F_t→1 = (1 − t)²·F₀₁ − t(1 − t)·F₁₀, both
//! keys backward-warped to t and blended (1 − t, t). The path's codes are not used: the motion
//! is the flow's straight line in time.

use super::Span;
use crate::gpu::{Backend, GpuError};
use crate::image_buf::PlanarRef;
use crate::simd::floor_index;
use crate::synth::flow::{dis_flow_pair, FlowParams};

/// The flow in-betweens of `span` at its weights, the warps on `backend`. A weight of exactly 0
/// or 1 gives that key's own pixels.
///
/// # Errors
/// GPU failures.
pub fn flow(res: usize, span: &Span, params: &FlowParams, backend: &Backend) -> Result<Vec<Vec<f32>>, GpuError> {
    let (fa, fb) = span.planar_keys(res);
    // The two directions side by side (most of DIS runs on one thread).
    let (f01, f10) = dis_flow_pair(fa.view(), fb.view(), params);
    span.ts
        .iter()
        .map(|&t| {
            if t == 0.0 || t == 1.0 {
                return Ok(if t == 0.0 { fa.to_vec() } else { fb.to_vec() });
            }
            let (ft0, ft1) = intermediate_flows(&f01, &f10, t);
            let wa = backend.warp(fa.view(), &ft0, (res, res))?;
            let wb = backend.warp(fb.view(), &ft1, (res, res))?;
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

/// How sharply a pixel's splat weight falls with its match error: exp(−20·e), e the mean
/// absolute colour difference (in [0, 1]) between the pixel and where its flow lands in the other
/// key (softmax splatting's photometric metric, Niklaus & Liu 2020).
const MATCH_SHARPNESS: f32 = 20.0;
/// Weight of the Super SloMo flows under the splats: where no pixel lands (a hole) they decide,
/// elsewhere they hardly count.
const PRIOR: f32 = 0.01;

/// How well each pixel of `fa` (planar, 3 channels) matches `fb` where `f01` carries it:
/// exp(−`MATCH_SHARPNESS`·mean_c |fa(p) − fb(p + f01(p))|), once per pair of keys.
pub fn match_weights(fa: PlanarRef<'_>, fb: PlanarRef<'_>, f01: &[f32]) -> Vec<f32> {
    let landed = crate::image_buf::warp_cpu(fb, f01);
    let hw = fa.hw();
    (0..hw)
        .map(|p| {
            let e = (0..3).map(|c| (fa[c * hw + p] - landed[c * hw + p]).abs()).sum::<f32>() / 3.0;
            (-MATCH_SHARPNESS * e).exp()
        })
        .collect()
}

/// The in-between's flows to each key (F_t→0, F_t→1) by forward splatting instead of Super
/// SloMo's blend of the keys' flows at the in-between's own pixel: every pixel p of key A moves
/// to q = p + t·F₀₁(p), where it says F_t→0(q) = −t·F₀₁(p) and F_t→1(q) = (1 − t)·F₀₁(p); every
/// pixel of key B moves to p + (1 − t)·F₁₀(p) likewise. Each lands bilinearly on its four
/// neighbours, weighted by how well it matches the other key (`w01`, `w10` from
/// [`match_weights`]), so a pixel that the other key occludes gives way to one both keys show;
/// the flows at q are the weighted means, over [`intermediate_flows`]' values at weight
/// `PRIOR` (which fill the holes no pixel lands in). Super SloMo reads F₀₁ at q, not where
/// q's pixel came from, which is wrong by the motion itself wherever the flow varies: at the
/// edges of whatever moves most.
pub fn splatted_flows(f01: &[f32], f10: &[f32], w01: &[f32], w10: &[f32], res: usize, t: f32) -> (Vec<f32>, Vec<f32>) {
    let hw = res * res;
    let (prior0, prior1) = intermediate_flows(f01, f10, t);
    // Key A's pixels with the share t of their flow to B, key B's with 1 − t, side by side.
    let (from_a, from_b) = rayon::join(|| splat(f01, w01, res, t), || splat(f10, w10, res, 1.0 - t));
    // A pixel of A that moved by t·F₀₁ says F_t→0 = −t·F₀₁ and F_t→1 = (1 − t)·F₀₁; one of B
    // that moved by (1 − t)·F₁₀ says F_t→0 = t·F₁₀ and F_t→1 = −(1 − t)·F₁₀.
    let (a_to0, a_to1, b_to0, b_to1) = (-t, 1.0 - t, t, -(1.0 - t));
    // Each output plane the weighted mean over the splats: u (carried value 1) or v (2), scaled
    // by what each key's pixels say of F_t→0 or F_t→1.
    four_planes(hw, |i, out| {
        let (prior, k) = (if i < 2 { &prior0 } else { &prior1 }, 1 + i % 2);
        let (to_a, to_b) = if i < 2 { (a_to0, b_to0) } else { (a_to1, b_to1) };
        let prior = &prior[(i % 2) * hw..(i % 2 + 1) * hw];
        for ((o, &p), (a, b)) in out.iter_mut().zip(prior).zip(from_a.chunks_exact(3).zip(from_b.chunks_exact(3))) {
            *o = (PRIOR * p + to_a * a[k] + to_b * b[k]) / (PRIOR + a[0] + b[0]);
        }
    })
}

/// The in-between's flows (F_t→0, F_t→1), two planes each, filled plane by plane on the thread
/// pool: `plane(i, out)` fills plane `i` (0, 1: F_t→0's u and v; 2, 3: F_t→1's).
fn four_planes(hw: usize, plane: impl Fn(usize, &mut [f32]) + Sync) -> (Vec<f32>, Vec<f32>) {
    let (mut ft0, mut ft1) = (vec![0f32; 2 * hw], vec![0f32; 2 * hw]);
    let ((u0, v0), (u1, v1)) = (ft0.split_at_mut(hw), ft1.split_at_mut(hw));
    rayon::join(|| rayon::join(|| plane(0, u0), || plane(1, v0)), || rayon::join(|| plane(2, u1), || plane(3, v1)));
    (ft0, ft1)
}

/// [`intermediate_flows`] for pixels on curved paths ([`super::tangents`]): A's pixels at `da`
/// from their place in A, B's at `db` from theirs in B, at the in-between's own pixel:
/// F_t→0 = (1 − t)·(−d_A) + t·(F₁₀ − d_B), F_t→1 = (1 − t)·(F₀₁ − d_A) + t·(−d_B) (Super SloMo's
/// for d_A = t·F₀₁, d_B = (1 − t)·F₁₀).
pub fn curved_intermediate_flows((f01, f10): (&[f32], &[f32]), (da, db): (&[f32], &[f32]), t: f32) -> (Vec<f32>, Vec<f32>) {
    let s = 1.0 - t;
    let ft0 = da.iter().zip(f10).zip(db).map(|((a, f), b)| -s * a + t * (f - b)).collect();
    let ft1 = f01.iter().zip(da).zip(db).map(|((f, a), b)| s * (f - a) - t * b).collect();
    (ft0, ft1)
}

/// [`splatted_flows`] for pixels on curved paths (`da`, `db` as in
/// [`curved_intermediate_flows`]): pixel p of A lands at p + d_A(p) and says F_t→0 = −d_A(p),
/// F_t→1 = F₀₁(p) − d_A(p); pixel p of B lands at p + d_B(p) and says F_t→0 = F₁₀(p) − d_B(p),
/// F_t→1 = −d_B(p). The same weights and prior as the straight paths'. Each argument pair is
/// (key A's, key B's).
pub fn curved_splatted_flows(
    (f01, f10): (&[f32], &[f32]),
    (da, db): (&[f32], &[f32]),
    (w01, w10): (&[f32], &[f32]),
    res: usize,
    t: f32,
) -> (Vec<f32>, Vec<f32>) {
    let hw = res * res;
    let (prior0, prior1) = curved_intermediate_flows((f01, f10), (da, db), t);
    let (from_a, from_b) = rayon::join(
        || splat_by::<4>(w01, res, |p| (da[p], da[hw + p]), |p| [-da[p], -da[hw + p], f01[p] - da[p], f01[hw + p] - da[hw + p]]),
        || splat_by::<4>(w10, res, |p| (db[p], db[hw + p]), |p| [f10[p] - db[p], f10[hw + p] - db[hw + p], -db[p], -db[hw + p]]),
    );
    // Each output plane the weighted mean over the splats (carried value 1 + i for plane i).
    four_planes(hw, |i, out| {
        let prior = if i < 2 { &prior0 } else { &prior1 };
        let prior = &prior[(i % 2) * hw..(i % 2 + 1) * hw];
        for ((o, &p), (a, b)) in out.iter_mut().zip(prior).zip(from_a.chunks_exact(5).zip(from_b.chunks_exact(5))) {
            *o = (PRIOR * p + a[1 + i] + b[1 + i]) / (PRIOR + a[0] + b[0]);
        }
    })
}

/// One key's pixels splatted: per target pixel `[Σ weight, Σ weight·u, Σ weight·v]` of the
/// pixels p moved to p + share·flow(p), each landing bilinearly on its four neighbours.
fn splat(flow: &[f32], w: &[f32], res: usize, share: f32) -> Vec<f32> {
    let hw = res * res;
    splat_by::<2>(w, res, |p| (share * flow[p], share * flow[hw + p]), |p| [flow[p], flow[hw + p]])
}

/// Pixels splatted: pixel p moves by `moved(p)` and lands bilinearly on its four neighbours;
/// per target pixel, `[Σ weight, Σ weight·carried(p)…]` (`C + 1` values), weight = share of
/// the landing × `w[p]`.
pub(super) fn splat_by<const C: usize>(
    w: &[f32],
    res: usize,
    moved: impl Fn(usize) -> (f32, f32),
    carried: impl Fn(usize) -> [f32; C],
) -> Vec<f32> {
    let hw = res * res;
    let k = C + 1;
    let mut acc = vec![0f32; k * hw];
    let last = (res - 1) as f32;
    // By rows and columns (no division per pixel).
    for (p, (y, x)) in (0..res).flat_map(|y| (0..res).map(move |x| (y, x))).enumerate() {
        let (du, dv) = moved(p);
        let (qx, qy) = (x as f32 + du, y as f32 + dv);
        if !(0.0..=last).contains(&qx) || !(0.0..=last).contains(&qy) {
            continue;
        }
        let values = carried(p);
        let (x0, y0) = (floor_index(qx).min(res - 1), floor_index(qy).min(res - 1));
        let (fx, fy) = (qx - x0 as f32, qy - y0 as f32);
        let corners = [(0, 0, (1.0 - fx) * (1.0 - fy)), (1, 0, fx * (1.0 - fy)), (0, 1, (1.0 - fx) * fy), (1, 1, fx * fy)];
        // One neighbour's share of the pixel: `[weight, weight·carried…]`.
        let add = |cell: &mut [f32], share: f32| {
            let kw = share * w[p];
            cell[0] += kw;
            for (c, v) in cell[1..].iter_mut().zip(values) {
                *c += kw * v;
            }
        };
        if x0 + 1 < res && y0 + 1 < res {
            // All four neighbours inside: no checks (a zero share adds exact zeros).
            let at = (y0 * res + x0) * k;
            let (top, bottom) = acc[at..at + k * res + 2 * k].split_at_mut(k * res);
            let ((tl, tr), (bl, br)) = (top[..2 * k].split_at_mut(k), bottom[..2 * k].split_at_mut(k));
            add(tl, corners[0].2);
            add(tr, corners[1].2);
            add(bl, corners[2].2);
            add(br, corners[3].2);
            continue;
        }
        for (dx, dy, share) in corners {
            let (x, y) = (x0 + dx, y0 + dy);
            if x >= res || y >= res || share == 0.0 {
                continue;
            }
            add(&mut acc[(y * res + x) * k..(y * res + x) * k + k], share);
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square moving 6 px right over a still background: Super SloMo's flows at the middle
    /// in-between read the keys' flows at the in-between's own pixels, which on the strip the
    /// square has left (or not yet reached) are the background's zero; the splatted flows
    /// carry the square's motion to where the square is at t. Checked against the known motion
    /// on the square's position at t = 0.5 (x 13…20).
    #[test]
    fn splatted_flows_follow_a_moving_square_where_super_slomo_does_not() {
        let res = 32;
        let hw = res * res;
        // F₀₁: the square (x 10…17, y 12…19 in A) moves +6 in x; F₁₀: at its B position
        // (x 16…23) it moves −6; zero elsewhere.
        let mut f01 = vec![0f32; 2 * hw];
        let mut f10 = vec![0f32; 2 * hw];
        for y in 12..20 {
            for x in 10..18 {
                f01[y * res + x] = 6.0;
                f10[y * res + x + 6] = -6.0;
            }
        }
        // The frames: a bright square on a dark ground. The ground that the square covers in
        // the other key matches badly there, so it gives way where the square lands.
        let frame = |x0: usize| -> Vec<f32> {
            let mut f = vec![0.1f32; 3 * hw];
            for c in 0..3 {
                for y in 12..20 {
                    f[c * hw + y * res + x0..c * hw + y * res + x0 + 8].fill(0.9);
                }
            }
            f
        };
        let (fa, fb) = (frame(10), frame(16));
        let (fa, fb) = (PlanarRef::new(&fa, 3, res, res), PlanarRef::new(&fb, 3, res, res));
        let (w01, w10) = (match_weights(fa, fb, &f01), match_weights(fb, fa, &f10));
        assert!(w01[15 * res + 19] < 1e-6 && w01[15 * res + 12] > 0.99, "match weights {} {}", w01[15 * res + 19], w01[15 * res + 12]);
        let (s0, s1) = splatted_flows(&f01, &f10, &w01, &w10, res, 0.5);
        let (p0, _) = intermediate_flows(&f01, &f10, 0.5);
        // At t = 0.5 the square covers x 13…20; its flow to A there is −3, to B +3.
        let err = |f: &[f32], want: f32| {
            (12..20).flat_map(|y| (13..21).map(move |x| (y, x))).map(|(y, x)| (f[y * res + x] - want).abs()).sum::<f32>() / 64.0
        };
        assert!(err(&s0, -3.0) < 0.3 && err(&s1, 3.0) < 0.3, "splatted: {} / {}", err(&s0, -3.0), err(&s1, 3.0));
        assert!(err(&p0, -3.0) > 1.0, "Super SloMo happens to be right here: {}", err(&p0, -3.0));
        // Far from the square both agree on zero motion.
        assert!(s0[2 * res + 2].abs() < 1e-6 && s1[hw + 30 * res + 30].abs() < 1e-6);
    }

    /// Constant motion is reproduced exactly (every pixel lands on the same offsets), and a
    /// badly matching pixel gives way to a well matching one that lands in the same place.
    #[test]
    fn splatting_is_exact_for_constant_motion_and_prefers_good_matches() {
        let res = 16;
        let hw = res * res;
        let (mut f01, mut f10) = (vec![0f32; 2 * hw], vec![0f32; 2 * hw]);
        f01[..hw].fill(2.0);
        f01[hw..].fill(-1.0);
        f10[..hw].fill(-2.0);
        f10[hw..].fill(1.0);
        let ones = vec![1f32; hw];
        let (s0, s1) = splatted_flows(&f01, &f10, &ones, &ones, res, 0.25);
        // Inside (away from the borders the splats leave), F_t→0 = −t·d, F_t→1 = (1 − t)·d.
        for y in 4..12 {
            for x in 4..12 {
                let p = y * res + x;
                assert!((s0[p] + 0.5).abs() < 1e-5 && (s0[hw + p] - 0.25).abs() < 1e-5, "{} {}", s0[p], s0[hw + p]);
                assert!((s1[p] - 1.5).abs() < 1e-5 && (s1[hw + p] + 0.75).abs() < 1e-5);
            }
        }
        // Two sources for one place: A's pixel 3 says +4 px of motion (matching badly), B's
        // pixels say the place is still (matching well).
        let (mut g01, g10) = (vec![0f32; 2 * hw], vec![0f32; 2 * hw]);
        g01[5 * res + 3] = 4.0; // lands at x = 5 at t = 0.5
        let mut w01 = vec![1f32; hw];
        w01[5 * res + 3] = 1e-3;
        let (s0, _) = splatted_flows(&g01, &g10, &w01, &ones, res, 0.5);
        assert!(s0[5 * res + 5].abs() < 0.01, "the bad match won: {}", s0[5 * res + 5]);
        w01[5 * res + 3] = 1.0;
        let (s0, _) = splatted_flows(&g01, &g10, &w01, &ones, res, 0.5);
        assert!(s0[5 * res + 5] < -0.3, "a good match was ignored: {}", s0[5 * res + 5]);
    }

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
        let a = Key::new(square(10), vec![]);
        let b = Key::new(square(14), vec![]);
        let truth = crate::pixels::planar(&square(12), res);
        let span = Span { a: &a, b: &b, codes: &[], ts: &[0.5] };
        let out = flow(res, &span, &FlowParams::default(), &Backend::Cpu).unwrap();
        let fade = super::super::crossfade::crossfade(res, &span);
        let err = |f: &[f32]| f.iter().zip(&truth).map(|(p, q)| (p - q).abs()).sum::<f32>() / truth.len() as f32;
        assert!(err(&out[0]) < 0.5 * err(&fade[0]), "flow {} vs cross-fade {}", err(&out[0]), err(&fade[0]));
    }
}
