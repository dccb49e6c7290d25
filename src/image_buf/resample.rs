//! Bilinear resampling of planar images, half-pixel convention (`align_corners = false`):
//! output sample `o` reads the source at `(o + ½)·n_in/n_out − ½`, clamped to the edge. The
//! taps here are what `model::upsample`'s differentiable op multiplies by.

use rayon::prelude::*;

/// The `n_out × n_in` bilinear interpolation matrix (rows sum to 1).
pub fn bilinear_matrix(n_out: usize, n_in: usize) -> Vec<f32> {
    let mut m = vec![0f32; n_out * n_in];
    for (o, (i0, i1, w)) in taps(n_out, n_in).into_iter().enumerate() {
        m[o * n_in + i0] += 1.0 - w;
        m[o * n_in + i1] += w;
    }
    m
}

/// The two source samples and the second one's weight of every output row and column: what
/// the interpolation matrices hold (two entries a row), for the direct op.
#[derive(Debug)]
pub(crate) struct Taps {
    pub(crate) in_hw: (usize, usize),
    pub(crate) out_hw: (usize, usize),
    pub(crate) rows: Vec<(usize, usize, f32)>,
    pub(crate) cols: Vec<(usize, usize, f32)>,
}

/// Per output sample `o`: the two source samples it reads and the second one's weight.
pub(crate) fn taps(n_out: usize, n_in: usize) -> Vec<(usize, usize, f32)> {
    (0..n_out)
        .map(|o| {
            let src = ((o as f64 + 0.5) * n_in as f64 / n_out as f64 - 0.5).clamp(0.0, (n_in - 1) as f64);
            let i0 = src.floor() as usize;
            (i0, (i0 + 1).min(n_in - 1), (src - i0 as f64) as f32)
        })
        .collect()
}

impl Taps {
    pub(crate) fn forward(&self, x: &[f32]) -> Vec<f32> {
        let ((h, w), (oh, ow)) = (self.in_hw, self.out_hw);
        let planes = x.len() / (h * w);
        let mut out = vec![0f32; planes * oh * ow];
        out.par_chunks_mut(oh * ow).zip(x.par_chunks(h * w)).for_each(|(o, x)| {
            let mut tmp = vec![0f32; h * ow];
            for (t, r) in tmp.chunks_exact_mut(ow).zip(x.chunks_exact(w)) {
                for (v, &(j0, j1, b)) in t.iter_mut().zip(&self.cols) {
                    *v = (1.0 - b) * r[j0] + b * r[j1];
                }
            }
            for (orow, &(i0, i1, a)) in o.chunks_exact_mut(ow).zip(&self.rows) {
                let (r0, r1) = (&tmp[i0 * ow..(i0 + 1) * ow], &tmp[i1 * ow..(i1 + 1) * ow]);
                for ((v, &p), &q) in orow.iter_mut().zip(r0).zip(r1) {
                    *v = (1.0 - a) * p + a * q;
                }
            }
        });
        out
    }

    /// The adjoint of [`Taps::forward`].
    pub(crate) fn backward(&self, g: &[f32]) -> Vec<f32> {
        let ((h, w), (oh, ow)) = (self.in_hw, self.out_hw);
        let planes = g.len() / (oh * ow);
        let mut out = vec![0f32; planes * h * w];
        out.par_chunks_mut(h * w).zip(g.par_chunks(oh * ow)).for_each(|(o, g)| {
            let mut tmp = vec![0f32; h * ow];
            for (grow, &(i0, i1, a)) in g.chunks_exact(ow).zip(&self.rows) {
                for (k, &v) in grow.iter().enumerate() {
                    tmp[i0 * ow + k] += (1.0 - a) * v;
                    tmp[i1 * ow + k] += a * v;
                }
            }
            for (orow, t) in o.chunks_exact_mut(w).zip(tmp.chunks_exact(ow)) {
                for (&v, &(j0, j1, b)) in t.iter().zip(&self.cols) {
                    orow[j0] += (1.0 - b) * v;
                    orow[j1] += b * v;
                }
            }
        });
        out
    }
}

/// Planes of `in_hw` (any number, one after the other) resampled bilinearly to `out_hw`, the
/// half-pixel convention of [`bilinear_matrix`], through the taps as `Upsampler`'s forward
/// runs (two samples a row and a column, planes in parallel).
pub fn resample(x: &[f32], in_hw: (usize, usize), out_hw: (usize, usize)) -> Vec<f32> {
    Taps { in_hw, out_hw, rows: taps(out_hw.0, in_hw.0), cols: taps(out_hw.1, in_hw.1) }.forward(x)
}

/// CPU reference: upsample one `c × h × w` planar image.
pub fn upsample_cpu(x: &[f32], c: usize, in_hw: (usize, usize), out_hw: (usize, usize)) -> Vec<f32> {
    let r = bilinear_matrix(out_hw.0, in_hw.0);
    let q = bilinear_matrix(out_hw.1, in_hw.1);
    let (h, w) = in_hw;
    let (oh, ow) = out_hw;
    let mut out = vec![0f32; c * oh * ow];
    for ch in 0..c {
        let src = &x[ch * h * w..(ch + 1) * h * w];
        // rows first: tmp = R · src  (oh × w)
        let mut tmp = vec![0f32; oh * w];
        for o in 0..oh {
            for i in 0..h {
                let a = r[o * h + i];
                if a != 0.0 {
                    for j in 0..w {
                        tmp[o * w + j] += a * src[i * w + j];
                    }
                }
            }
        }
        for o in 0..oh {
            for p in 0..ow {
                out[ch * oh * ow + o * ow + p] = (0..w).map(|j| tmp[o * w + j] * q[p * w + j]).sum();
            }
        }
    }
    out
}

/// A displacement field (`2 × h × w`, x then y, in pixels) at `to`: each component resampled
/// bilinearly (pixel centres aligned) and scaled by how much larger its axis is. The field
/// itself when the sizes agree.
pub fn upsample_field(f: &[f32], from: (usize, usize), to: (usize, usize)) -> Vec<f32> {
    let mut out = upsample(f, from, to);
    let (sy, sx) = (to.0 as f32 / from.0 as f32, to.1 as f32 / from.1 as f32);
    let n = to.0 * to.1;
    out[..n].iter_mut().for_each(|v| *v *= sx);
    out[n..].iter_mut().for_each(|v| *v *= sy);
    out
}

/// Planes of `from` (h, w) resampled bilinearly to `to` ([`resample()`]); the planes
/// themselves when the sizes agree.
pub fn upsample(x: &[f32], from: (usize, usize), to: (usize, usize)) -> Vec<f32> {
    if from == to {
        return x.to_vec();
    }
    resample(x, from, to)
}
