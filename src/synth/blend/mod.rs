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
//! Transforms are the unnormalised DCT-II (forward) and DCT-III (inverse; `DCT3(DCT2(x)) = N/2 · x`, so the
//! 2-D round trip is scaled by `4 / (h w)`), rustdct's conventions: lines of 16 or more two at a time through one
//! complex FFT of their length (`pair`, tested against rustdct), shorter ones by rustdct itself, applied
//! separably (rows, then columns), the rows and columns of every channel in parallel on all cores. They run in
//! `f32`: every blended coefficient is a convex combination of `ŝ` and `t̂` (weights `μ/(μ+λ)` and `λ/(μ+λ)`), so
//! nothing is amplified and the result is exact to `f32` rounding of the transforms (≈ 1e-6 of the image's range)
//! for every λ — far below the 1/255 of the 8-bit frames it becomes.

use std::fmt;
use std::sync::Arc;

use rayon::prelude::*;
use rustdct::{DctPlanner, TransformType2And3};

mod pair;
use pair::PairedDct;

/// Planned 1-D DCTs for images of one size `h × w` (plan once per size, reuse for every frame and channel).
pub struct BlendPlan {
    h: usize,
    w: usize,
    /// The column (length `h`) and row (length `w`) transforms.
    dct_h: LineDct,
    dct_w: LineDct,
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
        let (dct_h, dct_w) = (LineDct::new(h), LineDct::new(w));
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
        self.pass(&mut buf, self.w, false);
        self.transpose_all(&buf, &mut tmp, self.h, self.w);
        self.pass(&mut tmp, self.h, false);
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
        self.pass(&mut coeffs_t, self.h, true);
        self.transpose_all(&coeffs_t, &mut out, self.w, self.h);
        self.pass(&mut out, self.w, true);
        out
    }

    /// The 1-D DCT-II (or, `inverse`, DCT-III) of every contiguous run of `len` in `data` (rows
    /// of all channels; `len` is `h` or `w`), in parallel bands, each worker with its own
    /// scratch: two lines per complex FFT for lines of 16 or more ([`PairedDct`]).
    fn pass(&self, data: &mut [f32], len: usize, inverse: bool) {
        let dct = if len == self.w { &self.dct_w } else { &self.dct_h };
        // Bands of about 4096 values, an even number of lines.
        let band = (4096 / len.max(1)).max(2).div_ceil(2) * 2;
        let dct = match dct {
            LineDct::Small(dct) => dct,
            LineDct::Paired(pair) => {
                data.par_chunks_mut(len * band).for_each_init(
                    || (pair.scratch(), vec![0.0f32; len]),
                    |(scratch, spare), rows| {
                        let mut lines = rows.chunks_exact_mut(2 * len);
                        for two in &mut lines {
                            let (a, b) = two.split_at_mut(len);
                            pair.pair(a, b, scratch, inverse);
                        }
                        // An odd line out goes with a line of zeros.
                        let last = lines.into_remainder();
                        if !last.is_empty() {
                            spare.fill(0.0);
                            pair.pair(last, spare, scratch, inverse);
                        }
                    },
                );
                return;
            }
        };
        let scratch_len = dct.get_scratch_len();
        data.par_chunks_mut(len * band).for_each_init(
            || vec![0.0f32; scratch_len],
            |scratch, rows| {
                for row in rows.chunks_exact_mut(len) {
                    if inverse {
                        dct.process_dct3_with_scratch(row, scratch);
                    } else {
                        dct.process_dct2_with_scratch(row, scratch);
                    }
                }
            },
        );
    }

    /// Transposes every `rows × cols` channel of `src` into `dst`, channels in parallel.
    fn transpose_all(&self, src: &[f32], dst: &mut [f32], rows: usize, cols: usize) {
        let n = self.h * self.w;
        src.par_chunks_exact(n).zip(dst.par_chunks_exact_mut(n)).for_each(|(s, d)| transpose(s, d, rows, cols));
    }
}

/// The 1-D transforms of one side: lines of 16 or more two at a time through one complex FFT of
/// their length (Makhoul's reordering; rustfft's SIMD kernels beat rustdct's split-radix plan,
/// which its planner picks for powers of two, the frame sizes here, and a pair fills the FFT's
/// imaginary half that one real line leaves empty); shorter lines by rustdct's butterflies.
enum LineDct {
    Small(Arc<dyn TransformType2And3<f32>>),
    Paired(PairedDct),
}

impl LineDct {
    fn new(n: usize) -> Self {
        if n >= 16 {
            Self::Paired(PairedDct::new(n))
        } else {
            Self::Small(DctPlanner::new().plan_dct2(n))
        }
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
        // Chunks never straddle two channels (whole channels, or a divisor of one), so each
        // chunk's eigenvalues are one contiguous run.
        let chunk = if n.is_multiple_of(4096) { 4096 } else { n };
        let blend_chunk = |(i, out): (usize, &mut [f32])| {
            let at = i * chunk;
            let (s, t) = (&self.s_hat[at..at + out.len()], &self.t_hat[at..at + out.len()]);
            let mu = &plan.mu32_t[at % n..at % n + out.len()];
            if lambda.is_infinite() {
                out.iter_mut().zip(t).for_each(|(o, &t)| *o = scale * t);
                return;
            }
            for ((o, &mu), (&s, &t)) in out.iter_mut().zip(mu).zip(s.iter().zip(t)) {
                let denom = mu + lambda;
                *o = scale * if denom == 0.0 { t } else { (mu * s + lambda * t) / denom };
            }
        };
        f_hat.par_chunks_mut(chunk).enumerate().for_each(blend_chunk);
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

/// How much λ's whole travel changes the blend of `source` onto `target` (planar, `c` channels
/// of equal size): the mean absolute difference between the blend at `λ = 0` (the source
/// shifted, per channel, to the target's mean: [`BlendSpectra::blend`]) and at `λ = ∞` (the
/// target), both clamped to `[0, 1]` as frames are shown. 0 for empty images.
///
/// # Panics
/// If `c` is 0, the images differ in length, or it is not a multiple of `c`.
pub fn travel(source: &[f32], target: &[f32], c: usize) -> f32 {
    assert!(c > 0, "travel: no channels");
    assert_eq!(source.len(), target.len(), "travel: source and target differ in size");
    assert!(source.len().is_multiple_of(c), "travel: {} values are not {c} equal channels", source.len());
    if source.is_empty() {
        return 0.0;
    }
    let n = source.len() / c;
    let mut total = 0f64;
    for (s, t) in source.chunks_exact(n).zip(target.chunks_exact(n)) {
        let shift = t.iter().zip(s).map(|(t, s)| f64::from(t - s)).sum::<f64>() / n as f64;
        total += s.iter().zip(t).map(|(&s, &t)| ((f64::from(s) + shift).clamp(0.0, 1.0) - f64::from(t).clamp(0.0, 1.0)).abs()).sum::<f64>();
    }
    (total / source.len() as f64) as f32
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
mod tests;
