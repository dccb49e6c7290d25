//! DCT-II and DCT-III of real lines two at a time through one complex FFT of the same length
//! (Makhoul 1980's reordering, as the GPU re-blend does): a real line's transform fills only
//! half of a complex FFT's work, so two lines share one, as its real and imaginary parts.
//! Unnormalised as rustdct's (`X[k] = Σ x[n] cos(πk(2n + 1)/2N)`; the inverse
//! `x[n] = X[0]/2 + Σ_{k≥1} X[k] cos(πk(2n + 1)/2N)`), so the plan can use either.

use std::sync::Arc;

use rustdct::num_complex::Complex;
use rustdct::rustfft::{Fft, FftPlanner};

/// Planned FFTs and twiddles for lines of length `n`.
pub struct PairedDct {
    n: usize,
    forward: Arc<dyn Fft<f32>>,
    inverse: Arc<dyn Fft<f32>>,
    /// e^{−iπk/2N}.
    twiddles: Vec<Complex<f32>>,
}

/// Per-worker buffers of [`PairedDct`]: the packed line and the FFT's scratch.
pub struct PairScratch {
    line: Vec<Complex<f32>>,
    fft: Vec<Complex<f32>>,
}

impl PairedDct {
    /// # Panics
    /// If `n` is zero.
    pub fn new(n: usize) -> Self {
        assert!(n > 0, "PairedDct: empty lines");
        let mut planner = FftPlanner::new();
        let twiddles = (0..n)
            .map(|k| {
                let a = -std::f64::consts::PI * k as f64 / (2 * n) as f64;
                Complex::new(a.cos() as f32, a.sin() as f32)
            })
            .collect();
        Self { n, forward: planner.plan_fft_forward(n), inverse: planner.plan_fft_inverse(n), twiddles }
    }

    /// Buffers for one worker.
    pub fn scratch(&self) -> PairScratch {
        let len = self.forward.get_inplace_scratch_len().max(self.inverse.get_inplace_scratch_len());
        PairScratch { line: vec![Complex::new(0.0, 0.0); self.n], fft: vec![Complex::new(0.0, 0.0); len] }
    }

    /// The DCT-III (`inverse`) or DCT-II of `a` and of `b`, in place.
    pub fn pair(&self, a: &mut [f32], b: &mut [f32], s: &mut PairScratch, inverse: bool) {
        if inverse {
            self.dct3_pair(a, b, s);
        } else {
            self.dct2_pair(a, b, s);
        }
    }

    /// The DCT-II of `a` and of `b` (each `n` long), in place.
    pub fn dct2_pair(&self, a: &mut [f32], b: &mut [f32], s: &mut PairScratch) {
        let n = self.n;
        let z = &mut s.line;
        // v[m] = x[2m], v[n − 1 − m] = x[2m + 1]; line a real, line b imaginary.
        for m in 0..n.div_ceil(2) {
            z[m] = Complex::new(a[2 * m], b[2 * m]);
        }
        for m in 0..n / 2 {
            z[n - 1 - m] = Complex::new(a[2 * m + 1], b[2 * m + 1]);
        }
        self.forward.process_with_scratch(z, &mut s.fft);
        // V_a[k] = (Z[k] + conj Z[−k]) / 2, V_b[k] = (Z[k] − conj Z[−k]) / 2i; X[k] = Re(w_k V[k]).
        // k = 0 pairs with itself (w₀ = 1): the real and imaginary parts.
        a[0] = z[0].re;
        b[0] = z[0].im;
        for k in 1..n {
            let (zk, zm) = (z[k], z[n - k]);
            // Re(w·(Z[k] + conj Z[n − k])/2) and Re(w·(Z[k] − conj Z[n − k])/2i), written out.
            let (sr, si) = (0.5 * (zk.re + zm.re), 0.5 * (zk.im - zm.im));
            let (dr, di) = (0.5 * (zk.im + zm.im), -0.5 * (zk.re - zm.re));
            let w = self.twiddles[k];
            a[k] = w.re * sr - w.im * si;
            b[k] = w.re * dr - w.im * di;
        }
    }

    /// The DCT-III of `a` and of `b` (each `n` long), in place.
    pub fn dct3_pair(&self, a: &mut [f32], b: &mut [f32], s: &mut PairScratch) {
        let n = self.n;
        let z = &mut s.line;
        // V[k] = ½ e^{iπk/2N} (X[k] − i X[N − k]), X[N] = 0; Z = V_a + i V_b.
        // k = 0: w₀ = 1 and X[N] = 0.
        z[0] = Complex::new(0.5 * a[0], 0.5 * b[0]);
        for k in 1..n {
            // w = ½·conj(twiddle); Z = w·(a[k] − i·a[n − k]) + i·w·(b[k] − i·b[n − k]).
            let (wr, wi) = (0.5 * self.twiddles[k].re, -0.5 * self.twiddles[k].im);
            let (ar, ai) = (a[k], -a[n - k]);
            let (br, bi) = (b[k], -b[n - k]);
            let (pr, pi) = (wr * ar - wi * ai, wr * ai + wi * ar);
            let (qr, qi) = (wr * br - wi * bi, wr * bi + wi * br);
            z[k] = Complex::new(pr - qi, pi + qr);
        }
        self.inverse.process_with_scratch(z, &mut s.fft);
        // x[2m] = v[m], x[2m + 1] = v[n − 1 − m]; v_a = Re z, v_b = Im z.
        for m in 0..n.div_ceil(2) {
            a[2 * m] = z[m].re;
            b[2 * m] = z[m].im;
        }
        for m in 0..n / 2 {
            a[2 * m + 1] = z[n - 1 - m].re;
            b[2 * m + 1] = z[n - 1 - m].im;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use rustdct::DctPlanner;

    /// Both transforms of two random lines equal rustdct's line by line, for even, odd, prime
    /// and power-of-two lengths.
    #[test]
    fn pairs_match_rustdct_line_by_line() {
        let mut rng = SplitMix64::new(3);
        let mut planner = DctPlanner::new();
        for n in [1usize, 2, 3, 16, 37, 64, 97, 256] {
            let dct = planner.plan_dct2(n);
            let pair = PairedDct::new(n);
            let mut scratch = pair.scratch();
            let (a0, b0) = (rng.uniform_f32s(n, -1.0, 1.0), rng.uniform_f32s(n, -1.0, 1.0));
            let tol = 2e-5 * n as f32;
            for inverse in [false, true] {
                let (mut a, mut b) = (a0.clone(), b0.clone());
                let (mut ra, mut rb) = (a0.clone(), b0.clone());
                let mut s = vec![0f32; dct.get_scratch_len()];
                if inverse {
                    pair.dct3_pair(&mut a, &mut b, &mut scratch);
                    dct.process_dct3_with_scratch(&mut ra, &mut s);
                    dct.process_dct3_with_scratch(&mut rb, &mut s);
                } else {
                    pair.dct2_pair(&mut a, &mut b, &mut scratch);
                    dct.process_dct2_with_scratch(&mut ra, &mut s);
                    dct.process_dct2_with_scratch(&mut rb, &mut s);
                }
                for (got, want) in a.iter().zip(&ra).chain(b.iter().zip(&rb)) {
                    assert!((got - want).abs() <= tol, "n = {n}, inverse {inverse}: {got} vs {want}");
                }
            }
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;

    /// `cargo test --release --lib blend::pair::timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn pairs_vs_rustdct_768_lines_of_256() {
        let n = 256;
        let lines = 768;
        let mut data: Vec<f32> = (0..n * lines).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect();
        let fft = rustdct::rustfft::FftPlanner::new().plan_fft_forward(n);
        let dct = std::sync::Arc::new(rustdct::algorithm::Type2And3ConvertToFft::new(fft));
        let mut s = vec![0f32; rustdct::RequiredScratch::get_scratch_len(&*dct)];
        let pair = PairedDct::new(n);
        let mut ps = pair.scratch();
        for _ in 0..3 {
            let t0 = std::time::Instant::now();
            for row in data.chunks_exact_mut(n) {
                rustdct::Dct3::process_dct3_with_scratch(&*dct, row, &mut s);
            }
            let one = t0.elapsed().as_secs_f64() * 1e3;
            let t0 = std::time::Instant::now();
            for two in data.chunks_exact_mut(2 * n) {
                let (a, b) = two.split_at_mut(n);
                pair.dct3_pair(a, b, &mut ps);
            }
            let paired = t0.elapsed().as_secs_f64() * 1e3;
            println!("768 DCT-III of 256, one thread: rustdct {one:.3} ms, paired {paired:.3} ms");
        }
    }
}
