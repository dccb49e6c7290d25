//! Tests of the screened-Poisson blend against independent references (edge-form Laplacian, conjugate
//! gradient, closed-form limits).

use super::*;
use crate::rng::SplitMix64;

/// Independent `L` in f64, accumulated per edge (each grid edge adds its difference to both ends).
fn laplacian_edges(img: &[f64], c: usize, h: usize, w: usize) -> Vec<f64> {
    let mut out = vec![0.0; img.len()];
    for ch in 0..c {
        let o = ch * h * w;
        let mut edge = |a: usize, b: usize| {
            let d = img[o + a] - img[o + b];
            out[o + a] += d;
            out[o + b] -= d;
        };
        for y in 0..h {
            for x in 0..w {
                if x + 1 < w {
                    edge(y * w + x, y * w + x + 1);
                }
                if y + 1 < h {
                    edge(y * w + x, (y + 1) * w + x);
                }
            }
        }
    }
    out
}

fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

/// ‖(L + λI) f − (L s + λ t)‖∞, evaluated in f64.
fn residual(f: &[f32], s: &[f32], t: &[f32], c: usize, h: usize, w: usize, lambda: f64) -> f64 {
    let (f, s, t) = (to64(f), to64(s), to64(t));
    let (lf, ls) = (laplacian_edges(&f, c, h, w), laplacian_edges(&s, c, h, w));
    (0..f.len()).map(|i| (lf[i] + lambda * f[i] - ls[i] - lambda * t[i]).abs()).fold(0.0, f64::max)
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

const SIZES: [(usize, usize); 8] = [(9, 13), (13, 9), (5, 3), (1, 6), (7, 1), (1, 1), (16, 16), (17, 32)];

#[test]
fn laplacian_matches_edge_form() {
    let mut rng = SplitMix64::new(1);
    for &(h, w) in &SIZES {
        let img = rng.uniform_f32s(2 * h * w, 0.0, 1.0);
        let a = laplacian(&img, 2, h, w);
        let b = laplacian_edges(&to64(&img), 2, h, w);
        assert!(a.iter().zip(&b).all(|(x, y)| (f64::from(*x) - y).abs() < 1e-5), "{h}×{w}");
    }
}

#[test]
fn forward_inverse_round_trip() {
    let mut rng = SplitMix64::new(2);
    for &(h, w) in &SIZES {
        let plan = BlendPlan::new(h, w);
        let img = rng.uniform_f32s(3 * h * w, 0.0, 1.0);
        let back = plan.inverse(&plan.forward(&img, 3), 3);
        assert!(max_diff(&img, &back) < 1e-6, "{h}×{w}");
    }
}

#[test]
fn dct_basis_are_eigenvectors_of_l() {
    let (h, w) = (6, 11);
    let plan = BlendPlan::new(h, w);
    for (k, l) in [(0, 0), (1, 0), (0, 1), (3, 7), (5, 10)] {
        let phi: Vec<f64> = (0..h * w)
            .map(|p| {
                let (y, x) = ((p / w) as f64, (p % w) as f64);
                let pi = std::f64::consts::PI;
                (pi * k as f64 * (y + 0.5) / h as f64).cos() * (pi * l as f64 * (x + 0.5) / w as f64).cos()
            })
            .collect();
        let lphi = laplacian_edges(&phi, 1, h, w);
        let mu = plan.eigenvalues()[k * w + l];
        assert!(phi.iter().zip(&lphi).all(|(p, lp)| (lp - mu * p).abs() < 1e-12), "({k}, {l})");
    }
}

#[test]
fn residual_at_rounding_level_over_lambda_decades() {
    let mut rng = SplitMix64::new(3);
    for &(h, w) in &SIZES {
        let c = 3;
        let (s, t) = (rng.uniform_f32s(c * h * w, 0.0, 1.0), rng.uniform_f32s(c * h * w, 0.0, 1.0));
        for e in -3..=3 {
            let lambda = 10f32.powi(e);
            let f = screened_poisson(&s, &t, c, h, w, lambda);
            // Backward error: the residual relative to ‖L + λI‖∞ = 8 + λ, at f32 rounding level.
            let r = residual(&f, &s, &t, c, h, w, f64::from(lambda)) / (8.0 + f64::from(lambda));
            assert!(r < 1e-6, "{h}×{w}, λ = {lambda}: relative residual {r:e}");
        }
    }
}

/// Conjugate gradient on `(L + λI) f = L s + λ t` in f64, to convergence; shares no code with the DCT solver.
fn cg_solve(s: &[f32], t: &[f32], c: usize, h: usize, w: usize, lambda: f64) -> Vec<f64> {
    let (s, t) = (to64(s), to64(t));
    let apply = |v: &[f64]| -> Vec<f64> {
        let lv = laplacian_edges(v, c, h, w);
        lv.iter().zip(v).map(|(a, b)| a + lambda * b).collect()
    };
    let ls = laplacian_edges(&s, c, h, w);
    let b: Vec<f64> = ls.iter().zip(&t).map(|(l, t)| l + lambda * t).collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut x = vec![0.0; b.len()];
    let mut r = b.clone();
    let mut p = r.clone();
    let mut rr = dot(&r, &r);
    for _ in 0..10 * b.len() {
        if rr.sqrt() < 1e-13 {
            break;
        }
        let ap = apply(&p);
        let alpha = rr / dot(&p, &ap);
        x.iter_mut().zip(&p).for_each(|(x, p)| *x += alpha * p);
        r.iter_mut().zip(&ap).for_each(|(r, ap)| *r -= alpha * ap);
        let rr_new = dot(&r, &r);
        p = r.iter().zip(&p).map(|(r, p)| r + rr_new / rr * p).collect();
        rr = rr_new;
    }
    assert!(rr.sqrt() < 1e-10, "CG did not converge: {}", rr.sqrt());
    x
}

#[test]
fn agrees_with_conjugate_gradient() {
    let mut rng = SplitMix64::new(4);
    let (c, h, w) = (2, 9, 13);
    let (s, t) = (rng.uniform_f32s(c * h * w, 0.0, 1.0), rng.uniform_f32s(c * h * w, 0.0, 1.0));
    for lambda in [1e-2f32, 0.3, 1.0, 7.0, 100.0] {
        let f = screened_poisson(&s, &t, c, h, w, lambda);
        let g = cg_solve(&s, &t, c, h, w, f64::from(lambda));
        let d = f.iter().zip(&g).map(|(a, b)| (f64::from(*a) - b).abs()).fold(0.0, f64::max);
        assert!(d < 1e-6, "λ = {lambda}: max |f_dct − f_cg| = {d:e}");
    }
}

#[test]
fn lambda_zero_returns_source_up_to_constant() {
    let mut rng = SplitMix64::new(5);
    let (c, h, w) = (3, 9, 13);
    let (s, t) = (rng.uniform_f32s(c * h * w, 0.0, 1.0), rng.uniform_f32s(c * h * w, 0.0, 1.0));
    // λ = 0 and λ → 0⁺: the source shifted, per channel, to the target's mean (continuous at 0).
    for f in [screened_poisson(&s, &t, c, h, w, 0.0), screened_poisson(&s, &t, c, h, w, 1e-9)] {
        for ch in 0..c {
            let r = ch * h * w..(ch + 1) * h * w;
            let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / (h * w) as f64;
            let shift = (mean(&t[r.clone()]) - mean(&s[r.clone()])) as f32;
            assert!(f[r.clone()].iter().zip(&s[r]).all(|(f, s)| (f - s - shift).abs() < 1e-5));
        }
    }
}

#[test]
fn huge_lambda_returns_target() {
    let mut rng = SplitMix64::new(6);
    for &(h, w) in &SIZES {
        let (s, t) = (rng.uniform_f32s(3 * h * w, 0.0, 1.0), rng.uniform_f32s(3 * h * w, 0.0, 1.0));
        assert!(max_diff(&screened_poisson(&s, &t, 3, h, w, 1e8), &t) < 1e-6, "{h}×{w}");
        assert!(max_diff(&screened_poisson(&s, &t, 3, h, w, f32::INFINITY), &t) < 1e-6, "{h}×{w}");
    }
}

#[test]
fn spectra_blend_equals_screened_poisson() {
    let mut rng = SplitMix64::new(7);
    let (c, h, w) = (3, 11, 7);
    let (s, t) = (rng.uniform_f32s(c * h * w, 0.0, 1.0), rng.uniform_f32s(c * h * w, 0.0, 1.0));
    let plan = BlendPlan::new(h, w);
    let spectra = BlendSpectra::new(&plan, &s, &t, c);
    for lambda in [0.0f32, 1e-3, 0.5, 2.0, 1e3] {
        assert_eq!(spectra.blend(&plan, lambda), screened_poisson(&s, &t, c, h, w, lambda), "λ = {lambda}");
    }
}

/// Prints timings for one 256×256×3 frame; run with
/// `cargo test --release --lib synth::blend -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_256x256x3() {
    let mut rng = SplitMix64::new(8);
    let (c, h, w) = (3, 256, 256);
    let (s, t) = (rng.uniform_f32s(c * h * w, 0.0, 1.0), rng.uniform_f32s(c * h * w, 0.0, 1.0));
    // Median and minimum of 100 calls: a mean of a few calls moves a lot from run to run here.
    let time = |f: &dyn Fn(f32) -> Vec<f32>| {
        let mut ms: Vec<f64> = (0..100)
            .map(|i| {
                let t0 = std::time::Instant::now();
                drop(std::hint::black_box(f(0.1 * (i % 20) as f32)));
                t0.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        format!("median {:.3} ms (min {:.3})", ms[50], ms[0])
    };
    let plan = BlendPlan::new(h, w);
    let spectra = BlendSpectra::new(&plan, &s, &t, c);
    let full = time(&|l| screened_poisson(&s, &t, c, h, w, l));
    let planned = time(&|l| BlendSpectra::new(&plan, &s, &t, c).blend(&plan, l));
    let reblend = time(&|l| spectra.blend(&plan, l));
    println!("256×256×3: screened_poisson {full}, with reused plan {planned}, λ re-blend {reblend}");
}

/// λ's whole travel is what the solver's two ends differ by, as frames are shown (clamped).
#[test]
fn travel_is_the_difference_between_the_blends_ends() {
    let mut rng = SplitMix64::new(8);
    let (c, h, w) = (3, 10, 12);
    // Values past [0, 1] on both sides, so the clamp counts.
    let (s, t) = (rng.uniform_f32s(c * h * w, -0.2, 1.1), rng.uniform_f32s(c * h * w, -0.1, 1.2));
    let shown = |v: Vec<f32>| v.into_iter().map(|x| x.clamp(0.0, 1.0)).collect::<Vec<f32>>();
    let (low, high) = (shown(screened_poisson(&s, &t, c, h, w, 0.0)), shown(screened_poisson(&s, &t, c, h, w, f32::INFINITY)));
    let want = low.iter().zip(&high).map(|(a, b)| f64::from((a - b).abs())).sum::<f64>() / low.len() as f64;
    let got = f64::from(travel(&s, &t, c));
    assert!((got - want).abs() < 1e-5, "travel {got} against the solver's ends {want}");
    assert!(want > 0.1, "the test images are too alike to test anything ({want})");
    // A source that is the target shifted leaves λ nothing to trade.
    let t01: Vec<f32> = t.iter().map(|v| v.clamp(0.0, 1.0)).collect();
    let shifted01: Vec<f32> = t01.iter().map(|v| v + 0.25).collect();
    assert!(travel(&shifted01, &t01, c) < 1e-6);
}
