//! Screened-Poisson blending of a detail-bearing source onto a generated target (paper §3.3.1, "detail transfer").
//!
//! Per channel we solve, exactly, `(L + λI) f = L s + λ t` on the pixel grid with Neumann boundaries, where
//! `(L f)(p) = Σ_{q ∈ N(p)} (f(p) − f(q))` is the (positive semi-definite) negative graph Laplacian of the
//! 4-neighbour grid (neighbours outside the image are omitted), `s` is the warped real frame that carries the
//! detail (its gradients are kept), `t` the generated frame (its colours are kept) and `λ ≥ 0` the artist's slider.
//!
//! The Neumann grid Laplacian is diagonalised by the 2-D DCT-II (Bhat, Curless, Cohen, Zitnick, "Fourier analysis
//! of the 2D screened Poisson equation for gradient domain problems", ECCV 2008): with
//! `μ_kl = 4 sin²(πk / 2h) + 4 sin²(πl / 2w)` (= `(2 − 2cos(πk/h)) + (2 − 2cos(πl/w))`, written without the
//! cancellation), the solution is `f̂_kl = (μ_kl ŝ_kl + λ t̂_kl) / (μ_kl + λ)`. So one solve is a forward DCT of
//! `s` and `t`, a per-frequency blend and an inverse DCT; keeping `ŝ, t̂` ([`BlendSpectra`]) makes a λ change one
//! blend plus one inverse transform.
//!
//! Transforms are rustdct's unnormalised DCT-II (forward) and DCT-III (inverse; `DCT3(DCT2(x)) = N/2 · x`, so the
//! 2-D round trip is scaled by `4 / (h w)`; rustdct computes them through FFTs of the right size), applied
//! separably (rows, then columns), the rows and columns of every channel in parallel on all cores. They run in
//! `f32`: every blended coefficient is a convex combination of `ŝ` and `t̂` (weights `μ/(μ+λ)` and `λ/(μ+λ)`), so
//! nothing is amplified and the result is exact to `f32` rounding of the transforms (≈ 1e-6 of the image's range)
//! for every λ — far below the 1/255 of the 8-bit frames it becomes.

use std::fmt;
use std::sync::Arc;

use rayon::prelude::*;
use rustdct::{DctPlanner, TransformType2And3};

/// Planned 1-D DCTs for images of one size `h × w` (plan once per size, reuse for every frame and channel).
pub struct BlendPlan {
    h: usize,
    w: usize,
    dct_h: Arc<dyn TransformType2And3<f32>>,
    dct_w: Arc<dyn TransformType2And3<f32>>,
    /// Eigenvalues of `L` in the DCT basis, `mu[k * w + l]`; `mu[0] == 0` exactly.
    mu: Vec<f64>,
    /// The same in `f32`, transposed (`mu32_t[l * h + k]`), for the blend on transposed spectra.
    mu32_t: Vec<f32>,
}

impl fmt::Debug for BlendPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BlendPlan").field("h", &self.h).field("w", &self.w).finish_non_exhaustive()
    }
}

impl BlendPlan {
    /// Plans the row (length `w`) and column (length `h`) transforms and tabulates the eigenvalues `μ`.
    ///
    /// # Panics
    /// If `h` or `w` is zero.
    pub fn new(h: usize, w: usize) -> Self {
        assert!(h > 0 && w > 0, "BlendPlan: empty image size {h}×{w}");
        let (dct_h, dct_w) = (plan_dct(h), plan_dct(w));
        let eig = |k: usize, n: usize| {
            let s = (std::f64::consts::PI * k as f64 / (2.0 * n as f64)).sin();
            4.0 * s * s
        };
        let col: Vec<f64> = (0..w).map(|l| eig(l, w)).collect();
        let mu: Vec<f64> = (0..h).flat_map(|k| col.iter().map(move |&m| eig(k, h) + m)).collect();
        let mu32_t = (0..w * h).map(|p| mu[(p % h) * w + p / h] as f32).collect();
        Self { h, w, dct_h, dct_w, mu, mu32_t }
    }

    /// The image size `(h, w)` this plan was made for.
    pub fn size(&self) -> (usize, usize) {
        (self.h, self.w)
    }

    /// Eigenvalues of `L` in the DCT basis, laid out like one channel (`mu[k * w + l]`).
    pub fn eigenvalues(&self) -> &[f64] {
        &self.mu
    }

    /// Unnormalised 2-D DCT-II of a planar `c × h × w` image; coefficient `(k, l)` of channel `ch` is at
    /// `ch * h * w + k * w + l`.
    ///
    /// # Panics
    /// If `img.len() != c * h * w`.
    pub fn forward(&self, img: &[f32], c: usize) -> Vec<f32> {
        assert_eq!(img.len(), c * self.h * self.w, "BlendPlan::forward: image length does not match c × h × w");
        let spectra_t = self.forward_transposed(img);
        let mut out = vec![0.0f32; img.len()];
        self.transpose_all(&spectra_t, &mut out, self.w, self.h);
        out
    }

    /// [`BlendPlan::forward`] left transposed per channel (coefficient `(k, l)` at `ch * h * w + l * h + k`):
    /// the layout the inverse starts from, so neither needs its last transpose.
    fn forward_transposed(&self, img: &[f32]) -> Vec<f32> {
        let mut buf = img.to_vec();
        let mut tmp = vec![0.0f32; img.len()];
        self.pass(&mut buf, self.w, &*self.dct_w, |dct, v, scratch| dct.process_dct2_with_scratch(v, scratch));
        self.transpose_all(&buf, &mut tmp, self.h, self.w);
        self.pass(&mut tmp, self.h, &*self.dct_h, |dct, v, scratch| dct.process_dct2_with_scratch(v, scratch));
        tmp
    }

    /// Inverse of [`BlendPlan::forward`] (DCT-III on rows and columns, scaled by `4 / (h w)`).
    ///
    /// # Panics
    /// If `coeffs.len() != c * h * w`.
    pub fn inverse(&self, coeffs: &[f32], c: usize) -> Vec<f32> {
        assert_eq!(coeffs.len(), c * self.h * self.w, "BlendPlan::inverse: coefficient length does not match c × h × w");
        let scale = 4.0 / (self.h * self.w) as f32;
        let mut t = vec![0.0f32; coeffs.len()];
        self.transpose_all(coeffs, &mut t, self.h, self.w);
        t.par_chunks_mut(4096).for_each(|chunk| chunk.iter_mut().for_each(|v| *v *= scale));
        self.inverse_transposed(t)
    }

    /// The image from transposed coefficients already scaled by `4 / (h w)`.
    fn inverse_transposed(&self, mut coeffs_t: Vec<f32>) -> Vec<f32> {
        let mut out = vec![0.0f32; coeffs_t.len()];
        self.pass(&mut coeffs_t, self.h, &*self.dct_h, |dct, v, scratch| dct.process_dct3_with_scratch(v, scratch));
        self.transpose_all(&coeffs_t, &mut out, self.w, self.h);
        self.pass(&mut out, self.w, &*self.dct_w, |dct, v, scratch| dct.process_dct3_with_scratch(v, scratch));
        out
    }

    /// The 1-D transform `op` on every contiguous run of `len` in `data` (rows of all channels), in parallel
    /// bands, each worker with its own scratch.
    fn pass(
        &self,
        data: &mut [f32],
        len: usize,
        dct: &dyn TransformType2And3<f32>,
        op: impl Fn(&dyn TransformType2And3<f32>, &mut [f32], &mut [f32]) + Sync,
    ) {
        let scratch_len = self.dct_h.get_scratch_len().max(self.dct_w.get_scratch_len());
        let band = (4096 / len.max(1)).max(1);
        data.par_chunks_mut(len * band)
            .for_each_init(|| vec![0.0f32; scratch_len], |scratch, rows| rows.chunks_exact_mut(len).for_each(|row| op(dct, row, scratch)));
    }

    /// Transposes every `rows × cols` channel of `src` into `dst`, channels in parallel.
    fn transpose_all(&self, src: &[f32], dst: &mut [f32], rows: usize, cols: usize) {
        let n = self.h * self.w;
        src.par_chunks_exact(n).zip(dst.par_chunks_exact_mut(n)).for_each(|(s, d)| transpose(s, d, rows, cols));
    }
}

/// A DCT-II/III of length `n` through one complex FFT of length `n` (Makhoul's reordering): rustfft's SIMD
/// kernels make it faster than rustdct's own split-radix plan, which its planner picks for powers of two (the
/// frame sizes here); small sizes keep rustdct's butterflies.
fn plan_dct(n: usize) -> Arc<dyn TransformType2And3<f32>> {
    if n >= 16 {
        let fft = rustdct::rustfft::FftPlanner::new().plan_fft_forward(n);
        Arc::new(rustdct::algorithm::Type2And3ConvertToFft::new(fft))
    } else {
        DctPlanner::new().plan_dct2(n)
    }
}

/// `dst[x * rows + y] = src[y * cols + x]` for a `rows × cols` row-major `src`.
fn transpose(src: &[f32], dst: &mut [f32], rows: usize, cols: usize) {
    const B: usize = 32;
    for y0 in (0..rows).step_by(B) {
        for x0 in (0..cols).step_by(B) {
            for y in y0..(y0 + B).min(rows) {
                for x in x0..(x0 + B).min(cols) {
                    dst[x * rows + y] = src[y * cols + x];
                }
            }
        }
    }
}

/// The DCT spectra of one frame's source and target, kept so that a λ change (the editor's live λ slider) costs
/// one per-frequency blend and one inverse transform.
#[derive(Debug, Clone)]
pub struct BlendSpectra {
    /// The spectra, transposed per channel (see [`BlendPlan::forward_transposed`]).
    s_hat: Vec<f32>,
    t_hat: Vec<f32>,
    h: usize,
    w: usize,
    c: usize,
}

impl BlendSpectra {
    /// Transforms `source` (detail-bearing warped real frame) and `target` (generated frame), both `c × h × w`.
    ///
    /// # Panics
    /// If either image's length is not `c * h * w` for the plan's size.
    pub fn new(plan: &BlendPlan, source: &[f32], target: &[f32], c: usize) -> Self {
        assert!(
            source.len() == c * plan.h * plan.w && target.len() == source.len(),
            "BlendSpectra::new: image length does not match c × h × w"
        );
        Self { s_hat: plan.forward_transposed(source), t_hat: plan.forward_transposed(target), h: plan.h, w: plan.w, c }
    }

    /// Solves `(L + λI) f = L s + λ t` for this frame: `f̂ = (μ ŝ + λ t̂) / (μ + λ)` per frequency, then inverse DCT.
    ///
    /// `λ = 0` returns the source shifted to the target's mean: the system then fixes `f` only up to a
    /// constant, and for every `λ > 0` the DC term is `λ t̂₀₀ / λ = t̂₀₀`, so taking `t̂₀₀` at `λ = 0` too keeps
    /// the artist's slider continuous all the way down.
    /// `λ = +∞` returns the target. The result is not clamped to `[0, 1]` (gradient-domain blends may overshoot).
    ///
    /// # Panics
    /// If `lambda` is negative or NaN, or `plan` is for another size.
    pub fn blend(&self, plan: &BlendPlan, lambda: f32) -> Vec<f32> {
        assert!(lambda >= 0.0, "BlendSpectra::blend: λ must be ≥ 0, got {lambda}");
        assert!(plan.h == self.h && plan.w == self.w, "BlendSpectra::blend: plan size does not match the spectra");
        let n = self.h * self.w;
        let scale = 4.0 / n as f32;
        let mut f_hat = vec![0f32; self.c * n];
        // The inverse transform's scale is folded into the blend weights.
        let blend_chunk = |(i, out): (usize, &mut [f32])| {
            let at = i * 4096;
            let (s, t) = (&self.s_hat[at..at + out.len()], &self.t_hat[at..at + out.len()]);
            for (j, (o, (&s, &t))) in out.iter_mut().zip(s.iter().zip(t)).enumerate() {
                let mu = plan.mu32_t[(at + j) % n];
                let denom = mu + lambda;
                *o = scale * if lambda.is_infinite() || denom == 0.0 { t } else { (mu * s + lambda * t) / denom };
            }
        };
        f_hat.par_chunks_mut(4096).enumerate().for_each(blend_chunk);
        plan.inverse_transposed(f_hat)
    }
}

/// One-shot screened-Poisson blend of planar `c × h × w` images (plans, transforms, blends; see
/// [`BlendSpectra::blend`] for the treatment of `λ = 0` and `λ = ∞`).
///
/// # Panics
/// If `h` or `w` is zero, an image's length is not `c * h * w`, or `lambda` is negative or NaN.
pub fn screened_poisson(source: &[f32], target: &[f32], c: usize, h: usize, w: usize, lambda: f32) -> Vec<f32> {
    let plan = BlendPlan::new(h, w);
    BlendSpectra::new(&plan, source, target, c).blend(&plan, lambda)
}

/// `L` applied to a planar `c × h × w` image: `(L f)(p) = Σ_{q ∈ N(p)} (f(p) − f(q))` over the in-image
/// 4-neighbours (Neumann). For residual checks, and a CPU reference for a future GPU port.
///
/// # Panics
/// If `img.len() != c * h * w`.
pub fn laplacian(img: &[f32], c: usize, h: usize, w: usize) -> Vec<f32> {
    assert_eq!(img.len(), c * h * w, "laplacian: image length does not match c × h × w");
    let mut out = vec![0.0f32; img.len()];
    if h == 0 || w == 0 {
        return out;
    }
    for (src, dst) in img.chunks_exact(h * w).zip(out.chunks_exact_mut(h * w)) {
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let v = src[p];
                let mut acc = 0.0f32;
                if x > 0 {
                    acc += v - src[p - 1];
                }
                if x + 1 < w {
                    acc += v - src[p + 1];
                }
                if y > 0 {
                    acc += v - src[p - w];
                }
                if y + 1 < h {
                    acc += v - src[p + w];
                }
                dst[p] = acc;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::rng::SplitMix64;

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
        let time = |f: &dyn Fn(f32) -> Vec<f32>| {
            let t0 = std::time::Instant::now();
            (0..20).for_each(|i| drop(std::hint::black_box(f(0.1 * i as f32))));
            t0.elapsed() / 20
        };
        let plan = BlendPlan::new(h, w);
        let spectra = BlendSpectra::new(&plan, &s, &t, c);
        let full = time(&|l| screened_poisson(&s, &t, c, h, w, l));
        let planned = time(&|l| BlendSpectra::new(&plan, &s, &t, c).blend(&plan, l));
        let reblend = time(&|l| spectra.blend(&plan, l));
        println!("256×256×3: screened_poisson {full:?}, with reused plan {planned:?}, λ re-blend {reblend:?}");
    }
}
