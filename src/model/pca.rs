//! The PCA encoder of the configuration manifold (paper §3.1): a mean frame μ and an
//! orthonormal basis Z, so that a frame f has the code z = Zᵀ(f − μ).
//!
//! Fitting uses a randomised SVD (Halko, Martinsson & Tropp 2011) with power iterations, so
//! the cost is a few passes of `N × D × (k + p)` products: a 5000-frame 256² clip never has to
//! be held as f32 (frames stay u8 and are converted a block of columns at a time) and no
//! `D × D` or `N × N` eigenproblem is solved. The large products run through candle's CPU
//! matmul (gemm); the small `l × l` eigenproblems through nalgebra in f64.

use candle_core::{Device, Tensor};
use nalgebra::{DMatrix, SymmetricEigen};
use rayon::prelude::*;

use super::ModelError;
use crate::rng::SplitMix64;

/// Columns (of every frame) converted to f32 at a time while fitting: a block is `n × 4096`
/// (80 MiB for 5000 frames), and every large product has the clip's length as its inner
/// dimension or a small `n × l` accumulator, so no `D × l` temporary is made per block.
const BLOCK_COLS: usize = 4096;
/// Extra random directions beyond |Z| (oversampling) and power iterations.
const OVERSAMPLE: usize = 16;
const POWER_ITERS: usize = 2;

/// A fitted PCA: `mean` (D), `basis` (k rows of D, orthonormal), `variances` (k, descending).
#[derive(Debug, Clone)]
pub struct Pca {
    pub dim: usize,
    pub mean: Vec<f32>,
    pub basis: Vec<f32>,
    pub variances: Vec<f32>,
}

impl Pca {
    /// Number of components |Z|.
    pub fn k(&self) -> usize {
        self.variances.len()
    }

    /// Fit to `n` frames of `dim` bytes each, stored back to back in `frames` (u8, scaled to
    /// [0, 1]). `k` is clamped to `n − 1` (the rank of centred data), and at least 1.
    pub fn fit(frames: &[u8], dim: usize, k: usize, seed: u64) -> Result<Self, ModelError> {
        let n = frames.len() / dim.max(1);
        if n < 2 || frames.len() != n * dim {
            return Err(ModelError::Data(format!("PCA needs at least 2 frames of {dim} values, got {} values", frames.len())));
        }
        Self::fit_rows(n, dim, &|i| &frames[i * dim..(i + 1) * dim], k, seed)
    }

    /// [`Pca::fit`] to the `n` frames `row(0..n)` (each `dim` bytes), read where they are: a
    /// clip's frames are never copied to fit (a 5000-frame 256² clip is 938 MiB as u8).
    pub fn fit_rows<'a>(n: usize, dim: usize, row: &Row<'a>, k: usize, seed: u64) -> Result<Self, ModelError> {
        Self::fit_blocked(n, dim, row, k, seed, BLOCK_COLS)
    }

    fn fit_blocked<'a>(n: usize, dim: usize, row: &Row<'a>, k: usize, seed: u64, block_cols: usize) -> Result<Self, ModelError> {
        if n < 2 || (0..n).any(|i| row(i).len() != dim) {
            return Err(ModelError::Data(format!("PCA needs at least 2 frames of {dim} values, got {n}")));
        }
        let frames = Rows { row, dim, cols: block_cols.max(1) };
        let frames = &frames;
        let k = k.clamp(1, n - 1);
        let l = (k + OVERSAMPLE).min(n);
        let mean = mean_frame(frames, dim, n);
        let dev = Device::Cpu;
        // Y = Aᵀ G, with G an n × l Gaussian matrix.
        let mut rng = SplitMix64::new(seed ^ 0x5eed_9ca0);
        let g: Vec<f32> = (0..n * l).map(|_| rng.normal() as f32).collect();
        let g = Tensor::from_vec(g, (n, l), &dev)?;
        let mut y = at_times(frames, &mean, n, &g)?;
        for _ in 0..POWER_ITERS {
            let q = orthonormalize(&y)?;
            let aq = a_times(frames, &mean, n, &|c0, c1| Ok(q.narrow(0, c0, c1 - c0)?))?;
            y = at_times(frames, &mean, n, &aq)?;
        }
        let q = orthonormalize(&y)?; // D × l', orthonormal columns spanning the top row space
        let b = a_times(frames, &mean, n, &|c0, c1| Ok(q.narrow(0, c0, c1 - c0)?))?; // n × l'
        let btb = to_dmatrix(&b.t()?.matmul(&b)?)?;
        let eig = SymmetricEigen::new(btb);
        let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
        let k = k.min(order.len());
        let cols = eig.eigenvectors.ncols();
        let mut w = vec![0f32; cols * k];
        for (c, &src) in order.iter().take(k).enumerate() {
            for r in 0..cols {
                w[r * k + c] = eig.eigenvectors[(r, src)] as f32;
            }
        }
        let w = Tensor::from_vec(w, (cols, k), &dev)?;
        // basis = (Q W)ᵀ (k × D), a block of Q's rows at a time.
        let mut basis = vec![0f32; k * dim];
        for (c0, c1) in frames.blocks() {
            let part: Vec<f32> = q.narrow(0, c0, c1 - c0)?.matmul(&w)?.flatten_all()?.to_vec1()?;
            for (j, p) in part.chunks_exact(k).enumerate() {
                for (r, &v) in p.iter().enumerate() {
                    basis[r * dim + c0 + j] = v;
                }
            }
        }
        let variances = order.iter().take(k).map(|&i| (eig.eigenvalues[i].max(0.0) / n as f64) as f32).collect();
        Ok(Self { dim, mean, basis, variances })
    }

    /// z = Zᵀ(f − μ) for one frame of u8 values.
    pub fn encode_u8(&self, frame: &[u8]) -> Vec<f32> {
        let centred: Vec<f32> = frame.iter().zip(&self.mean).map(|(&v, &m)| f32::from(v) / 255.0 - m).collect();
        self.encode_centred(&centred)
    }

    /// The codes of the `n` frames `row(0..n)` (each `dim` bytes), `n × k` row-major: what
    /// [`Pca::encode_u8`] gives each frame (up to rounding), as one product per block of
    /// columns instead of `n · k` scalar dot products.
    pub fn encode_rows<'a>(&self, n: usize, row: &Row<'a>) -> Result<Vec<f32>, ModelError> {
        if let Some(i) = (0..n).find(|&i| row(i).len() != self.dim) {
            return Err(ModelError::Data(format!("frame {i} has {} values, the PCA {}", row(i).len(), self.dim)));
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let frames = Rows { row, dim: self.dim, cols: BLOCK_COLS };
        let codes = a_times(&frames, &self.mean, n, &|c0, c1| self.basis_columns_t(c0, c1))?;
        Ok(codes.flatten_all()?.to_vec1()?)
    }

    /// Columns `c0..c1` of the basis, transposed: `(c1 − c0) × k`.
    fn basis_columns_t(&self, c0: usize, c1: usize) -> Result<Tensor, ModelError> {
        let k = self.k();
        let mut bt = vec![0f32; (c1 - c0) * k];
        for (r, b) in self.basis.chunks_exact(self.dim).enumerate() {
            for (j, &v) in b[c0..c1].iter().enumerate() {
                bt[j * k + r] = v;
            }
        }
        Ok(Tensor::from_vec(bt, (c1 - c0, k), &Device::Cpu)?)
    }

    /// Codes of `n` frames stored back to back.
    pub fn encode_all(&self, frames: &[u8]) -> Vec<Vec<f32>> {
        frames.chunks_exact(self.dim).map(|f| self.encode_u8(f)).collect()
    }

    fn encode_centred(&self, centred: &[f32]) -> Vec<f32> {
        self.basis.chunks_exact(self.dim).map(|row| dot(row, centred)).collect()
    }

    /// μ + Z z, in [0, 1] units (not clamped).
    pub fn decode(&self, z: &[f32]) -> Vec<f32> {
        let mut out = self.mean.clone();
        for (row, &c) in self.basis.chunks_exact(self.dim).zip(z) {
            for (o, &b) in out.iter_mut().zip(row) {
                *o += c * b;
            }
        }
        out
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// How a PCA reads frame `i` (`dim` bytes): from any thread.
pub type Row<'a> = dyn Fn(usize) -> &'a [u8] + Sync + 'a;

/// The frames a PCA is fitted to, each read through `row`, and converted `cols` columns at a
/// time.
struct Rows<'r, 'a> {
    row: &'r Row<'a>,
    dim: usize,
    cols: usize,
}

impl Rows<'_, '_> {
    /// The column ranges `c0..c1` of the blocks.
    fn blocks(&self) -> impl Iterator<Item = (usize, usize)> + use<> {
        let (dim, cols) = (self.dim, self.cols);
        (0..dim).step_by(cols).map(move |c0| (c0, (c0 + cols).min(dim)))
    }
}

fn mean_frame(frames: &Rows<'_, '_>, dim: usize, n: usize) -> Vec<f32> {
    let mut mean = vec![0f32; dim];
    mean.par_chunks_mut(frames.cols).enumerate().for_each(|(b, out)| {
        let c0 = b * frames.cols;
        let mut acc = vec![0u64; out.len()];
        for f in (0..n).map(|i| &(frames.row)(i)[c0..c0 + out.len()]) {
            for (a, &v) in acc.iter_mut().zip(f) {
                *a += u64::from(v);
            }
        }
        for (m, s) in out.iter_mut().zip(acc) {
            *m = (s as f64 / n as f64 / 255.0) as f32;
        }
    });
    mean
}

/// Columns `c0..c1` of the centred data A (every frame) as an `n × (c1 − c0)` f32 tensor.
fn block(frames: &Rows<'_, '_>, mean: &[f32], n: usize, c0: usize, c1: usize) -> Result<Tensor, ModelError> {
    let w = c1 - c0;
    let mut v = vec![0f32; n * w];
    v.par_chunks_mut(w).enumerate().for_each(|(i, out)| {
        for ((o, &x), &m) in out.iter_mut().zip(&(frames.row)(i)[c0..c1]).zip(&mean[c0..c1]) {
            *o = f32::from(x) / 255.0 - m;
        }
    });
    Ok(Tensor::from_vec(v, (n, w), &Device::Cpu)?)
}

/// A M for a D × l matrix M given by its rows `c0..c1` (`m(c0, c1)`): n × l, summed over
/// column blocks.
fn a_times(
    frames: &Rows<'_, '_>,
    mean: &[f32],
    n: usize,
    m: &dyn Fn(usize, usize) -> Result<Tensor, ModelError>,
) -> Result<Tensor, ModelError> {
    let mut acc: Option<Tensor> = None;
    for (c0, c1) in frames.blocks() {
        let part = block(frames, mean, n, c0, c1)?.matmul(&m(c0, c1)?)?;
        acc = Some(match acc {
            Some(a) => (a + part)?,
            None => part,
        });
    }
    acc.ok_or_else(|| ModelError::Data("PCA of zero-length frames".into()))
}

/// Aᵀ M for M of shape n × l: D × l, a block of rows at a time (each written once).
fn at_times(frames: &Rows<'_, '_>, mean: &[f32], n: usize, m: &Tensor) -> Result<Tensor, ModelError> {
    let l = m.dim(1)?;
    let mut out = Vec::with_capacity(frames.dim * l);
    for (c0, c1) in frames.blocks() {
        let part = block(frames, mean, n, c0, c1)?.t()?.matmul(m)?;
        out.extend(part.flatten_all()?.to_vec1::<f32>()?);
    }
    Ok(Tensor::from_vec(out, (frames.dim, l), &Device::Cpu)?)
}

fn to_dmatrix(t: &Tensor) -> Result<DMatrix<f64>, ModelError> {
    let (r, c) = t.dims2()?;
    let v: Vec<f32> = t.flatten_all()?.to_vec1()?;
    Ok(DMatrix::from_row_iterator(r, c, v.into_iter().map(f64::from)))
}

/// Orthonormal columns spanning the columns of `y` (D × l), by two rounds of
/// eigen-based Cholesky-QR (Q = Y V Λ^{-1/2}); directions with negligible energy are dropped.
fn orthonormalize(y: &Tensor) -> Result<Tensor, ModelError> {
    let mut q = y.clone();
    for _ in 0..2 {
        let gram = to_dmatrix(&q.t()?.matmul(&q)?)?;
        let eig = SymmetricEigen::new(gram);
        let top = eig.eigenvalues.iter().copied().fold(0.0f64, f64::max);
        let keep: Vec<usize> =
            (0..eig.eigenvalues.len()).filter(|&i| eig.eigenvalues[i] > top * 1e-10 && eig.eigenvalues[i] > 0.0).collect();
        let l = eig.eigenvalues.len();
        let mut m = vec![0f32; l * keep.len()];
        for (c, &i) in keep.iter().enumerate() {
            let s = 1.0 / eig.eigenvalues[i].sqrt();
            for r in 0..l {
                m[r * keep.len() + c] = (eig.eigenvectors[(r, i)] * s) as f32;
            }
        }
        q = q.matmul(&Tensor::from_vec(m, (l, keep.len()), &Device::Cpu)?)?;
    }
    Ok(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames that are smooth mixtures of a few patterns plus noise.
    fn frames(n: usize, dim: usize) -> Vec<u8> {
        let mut rng = SplitMix64::new(7);
        let pats: Vec<Vec<f64>> = (0..6).map(|p| (0..dim).map(|d| (d as f64 * (p + 1) as f64 * 0.05).sin()).collect()).collect();
        let mut out = Vec::with_capacity(n * dim);
        for _ in 0..n {
            let coef: Vec<f64> = (0..6).map(|p| rng.normal() / (p + 1) as f64).collect();
            for d in 0..dim {
                let v: f64 = 128.0 + 18.0 * pats.iter().zip(&coef).map(|(pt, c)| pt[d] * c).sum::<f64>() + 3.0 * rng.normal();
                out.push(v.clamp(0.0, 255.0) as u8);
            }
        }
        out
    }

    #[test]
    fn basis_is_orthonormal_and_sorted() -> Result<(), ModelError> {
        let (n, dim) = (40, 300);
        let pca = Pca::fit(&frames(n, dim), dim, 12, 1)?;
        assert_eq!(pca.k(), 12);
        let rows: Vec<&[f32]> = pca.basis.chunks_exact(dim).collect();
        for i in 0..12 {
            for j in 0..12 {
                let d = dot(rows[i], rows[j]);
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-4, "<{i},{j}> = {d}");
            }
        }
        assert!(pca.variances.windows(2).all(|w| w[0] >= w[1]));
        Ok(())
    }

    #[test]
    fn reconstruction_error_falls_as_k_grows_and_full_rank_is_exact() -> Result<(), ModelError> {
        let (n, dim) = (30, 200);
        let data = frames(n, dim);
        let err = |k: usize| -> Result<f64, ModelError> {
            let pca = Pca::fit(&data, dim, k, 3)?;
            let mut e = 0.0;
            for f in data.chunks_exact(dim) {
                let r = pca.decode(&pca.encode_u8(f));
                e += f.iter().zip(&r).map(|(&a, &b)| (f64::from(a) / 255.0 - f64::from(b)).powi(2)).sum::<f64>();
            }
            Ok(e / n as f64)
        };
        let errs: Vec<f64> = [1, 3, 6, 15, 29].iter().map(|&k| err(k)).collect::<Result<_, _>>()?;
        assert!(errs.windows(2).all(|w| w[1] < w[0]), "errors not decreasing: {errs:?}");
        // k = n - 1 spans the centred data: every training frame reconstructs to rounding level.
        assert!(errs[4] < 1e-7, "full-rank reconstruction error {}", errs[4]);
        Ok(())
    }

    #[test]
    fn matches_exact_eigendecomposition_of_covariance() -> Result<(), ModelError> {
        let (n, dim) = (25, 40);
        let data = frames(n, dim);
        let pca = Pca::fit(&data, dim, 5, 9)?;
        // Brute force: eigenvalues of the D × D covariance.
        let mean: Vec<f64> = (0..dim).map(|c| (0..n).map(|r| f64::from(data[r * dim + c]) / 255.0).sum::<f64>() / n as f64).collect();
        let a = DMatrix::from_fn(n, dim, |r, c| f64::from(data[r * dim + c]) / 255.0 - mean[c]);
        let cov = a.transpose() * &a / n as f64;
        let mut ev: Vec<f64> = SymmetricEigen::new(cov).eigenvalues.iter().copied().collect();
        ev.sort_by(|x, y| y.total_cmp(x));
        for (got, want) in pca.variances.iter().zip(&ev) {
            assert!((f64::from(*got) - want).abs() < 1e-4 * want.max(1e-3), "{got} vs {want}");
        }
        Ok(())
    }

    #[test]
    fn k_is_clamped_to_frame_count() -> Result<(), ModelError> {
        let pca = Pca::fit(&frames(5, 50), 50, 200, 0)?;
        assert_eq!(pca.k(), 4);
        Ok(())
    }

    /// Fitting to a subset read in place equals fitting to a copy of it, to the bit; a frame of
    /// the wrong size is refused.
    #[test]
    fn fit_rows_in_place_equals_fit_on_a_copy() -> Result<(), ModelError> {
        let (n, dim) = (30, 40);
        let data = frames(n, dim);
        let kept: Vec<usize> = (0..n).filter(|i| i % 4 != 3).collect();
        let copy: Vec<u8> = kept.iter().flat_map(|&i| data[i * dim..(i + 1) * dim].iter().copied()).collect();
        let a = Pca::fit(&copy, dim, 6, 2)?;
        let b = Pca::fit_rows(kept.len(), dim, &|i| &data[kept[i] * dim..(kept[i] + 1) * dim], 6, 2)?;
        assert_eq!((a.mean, a.basis, a.variances), (b.mean, b.basis, b.variances));
        assert!(Pca::fit_rows(3, dim, &|i| &data[..dim + i], 2, 0).is_err());
        Ok(())
    }

    /// Column blocks that do not divide the frame (7 of 100 values, the last one 2 wide) give
    /// the fit of a single block: same variances and the same subspace.
    #[test]
    fn column_blocks_give_the_single_block_fit() -> Result<(), ModelError> {
        let (n, dim) = (30, 100);
        let data = frames(n, dim);
        let row = |i: usize| &data[i * dim..(i + 1) * dim];
        let one = Pca::fit_blocked(n, dim, &row, 5, 4, dim)?;
        let many = Pca::fit_blocked(n, dim, &row, 5, 4, 7)?;
        for (a, b) in one.mean.iter().zip(&many.mean) {
            assert!((a - b).abs() < 1e-6);
        }
        for (a, b) in one.variances.iter().zip(&many.variances) {
            assert!((a - b).abs() < 1e-4 * a.max(1e-3), "{a} vs {b}");
        }
        // Each basis vector of one fit lies in the span of the other's (|projection| = 1).
        for r in one.basis.chunks_exact(dim) {
            let proj: f32 = many.basis.chunks_exact(dim).map(|s| dot(r, s).powi(2)).sum();
            assert!((proj - 1.0).abs() < 1e-3, "projection {proj}");
        }
        // Codes by column blocks of 7, and through encode_rows (one block here), equal the
        // per-frame dot products.
        let k = many.k();
        let frames = Rows { row: &row, dim, cols: 7 };
        let blocked = a_times(&frames, &many.mean, n, &|c0, c1| many.basis_columns_t(c0, c1))?.flatten_all()?.to_vec1::<f32>()?;
        let whole = many.encode_rows(n, &row)?;
        assert_eq!((blocked.len(), whole.len()), (n * k, n * k));
        for i in 0..n {
            let want = many.encode_u8(row(i));
            for (j, w) in want.iter().enumerate() {
                assert!((blocked[i * k + j] - w).abs() < 1e-4 && (whole[i * k + j] - w).abs() < 1e-4, "frame {i} code {j}: {w}");
            }
        }
        assert!(many.encode_rows(2, &|i| &data[..dim - i]).is_err());
        Ok(())
    }
}
