//! Exact k-nearest-neighbour search among the per-frame codes in the configuration space Z (paper §3.3.1: the
//! candidates for detail transfer are the real frames whose codes lie nearest an in-between's code).
//!
//! Brute force is the right tool here: one video gives a few thousand codes, and a linear scan is exact, has no
//! build step and is memory-bound (one query streams all `N × dim` floats).
//! `knn::tests::timing_5000x400` times a query among 5000 codes of 400 floats (k = 8).

use std::cmp::Ordering;

/// The `k` codes nearest `query` (Euclidean), as `(index, distance)` sorted ascending by distance, ties by index.
/// `codes` holds `N = codes.len() / dim` row-major codes of length `dim`; `k` is clamped to `N`. Distances are
/// computed in `f32`; a NaN distance sorts after every number.
///
/// # Panics
/// If `dim == 0`, `codes.len()` is not a multiple of `dim`, or `query.len() != dim`.
pub fn knn(codes: &[f32], dim: usize, query: &[f32], k: usize) -> Vec<(usize, f32)> {
    knn_excluding(codes, dim, query, k, |_| false)
}

/// As [`knn`], leaving out every code `i` with `exclude(i)` (e.g. held-out frames, or the query's own frame);
/// `k` is clamped to the number of codes left.
///
/// # Panics
/// As [`knn`].
pub fn knn_excluding(codes: &[f32], dim: usize, query: &[f32], k: usize, exclude: impl Fn(usize) -> bool) -> Vec<(usize, f32)> {
    assert!(dim > 0, "knn: dim must be positive");
    assert_eq!(codes.len() % dim, 0, "knn: codes length is not a multiple of dim");
    assert_eq!(query.len(), dim, "knn: query length differs from dim");
    let mut all: Vec<(usize, f32)> =
        codes.chunks_exact(dim).enumerate().filter(|&(i, _)| !exclude(i)).map(|(i, c)| (i, squared_distance(c, query).sqrt())).collect();
    let k = k.min(all.len());
    if k == 0 {
        return Vec::new();
    }
    if k < all.len() {
        all.select_nth_unstable_by(k - 1, by_distance_then_index);
        all.truncate(k);
    }
    all.sort_unstable_by(by_distance_then_index);
    all
}

fn by_distance_then_index(a: &(usize, f32), b: &(usize, f32)) -> Ordering {
    a.1.total_cmp(&b.1).then(a.0.cmp(&b.0))
}

/// `Σ (a − b)²` with eight independent accumulators, so the loop vectorises.
fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    const LANES: usize = 8;
    let mut acc = [0.0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| (x - y) * (x - y)).sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            let d = x[l] - y[l];
            acc[l] += d * d;
        }
    }
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// Reference: f64 distances of every code, fully sorted (distance, then index).
    fn full_sort(codes: &[f32], dim: usize, query: &[f32], exclude: impl Fn(usize) -> bool) -> Vec<(usize, f64)> {
        let mut v: Vec<(usize, f64)> = codes
            .chunks_exact(dim)
            .enumerate()
            .filter(|&(i, _)| !exclude(i))
            .map(|(i, c)| (i, c.iter().zip(query).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>().sqrt()))
            .collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        v
    }

    fn check(got: &[(usize, f32)], want: &[(usize, f64)]) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert_eq!(g.0, w.0);
            assert!((f64::from(g.1) - w.1).abs() < 1e-4 * (1.0 + w.1), "{} vs {}", g.1, w.1);
        }
    }

    #[test]
    fn equals_full_sort_on_random_data() {
        let mut rng = SplitMix64::new(21);
        for &(n, dim) in &[(300, 16), (257, 7), (50, 1), (1000, 33), (1, 5)] {
            let codes = rng.uniform_f32s(n * dim, -1.0, 1.0);
            for _ in 0..5 {
                let query = rng.uniform_f32s(dim, -1.0, 1.0);
                let want = full_sort(&codes, dim, &query, |_| false);
                for k in [0, 1, 2, 8, n / 2, n, n + 10] {
                    check(&knn(&codes, dim, &query, k), &want[..k.min(n)]);
                }
            }
        }
    }

    #[test]
    fn exclude_predicate() {
        let mut rng = SplitMix64::new(22);
        let (n, dim) = (200, 12);
        let codes = rng.uniform_f32s(n * dim, -1.0, 1.0);
        let query = codes[37 * dim..38 * dim].to_vec();
        // The query's own frame is its nearest neighbour unless excluded.
        assert_eq!(knn(&codes, dim, &query, 1), vec![(37, 0.0)]);
        let odd_or_self = |i: usize| i % 2 == 1 || i == 37;
        let want = full_sort(&codes, dim, &query, odd_or_self);
        check(&knn_excluding(&codes, dim, &query, 8, odd_or_self), &want[..8]);
        check(&knn_excluding(&codes, dim, &query, 1000, odd_or_self), &want);
        assert!(knn_excluding(&codes, dim, &query, 5, |_| true).is_empty());
    }

    #[test]
    fn ties_broken_by_index() {
        // Codes 0, 2, 3 coincide with the first query; codes 4 and 5 are equidistant from the second (the origin).
        let codes = [1.0, 1.0, 5.0, 5.0, 1.0, 1.0, 1.0, 1.0, 0.0, -1.0, 0.0, 1.0];
        let got = knn(&codes, 2, &[1.0, 1.0], 6);
        let idx: Vec<usize> = got.iter().map(|p| p.0).collect();
        assert_eq!(idx, vec![0, 2, 3, 5, 4, 1]);
        assert_eq!(knn(&codes, 2, &[0.0, 0.0], 2).iter().map(|p| p.0).collect::<Vec<_>>(), vec![4, 5]);
    }

    /// Prints the query time for 5000 codes of 400 floats, k = 8; run with
    /// `cargo test --release --lib synth::knn -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn timing_5000x400() {
        let mut rng = SplitMix64::new(23);
        let (n, dim, k) = (5000, 400, 8);
        let codes = rng.uniform_f32s(n * dim, -1.0, 1.0);
        let queries: Vec<Vec<f32>> = (0..50).map(|_| rng.uniform_f32s(dim, -1.0, 1.0)).collect();
        let t0 = std::time::Instant::now();
        for q in &queries {
            std::hint::black_box(knn(&codes, dim, q, k));
        }
        println!("knn 5000×400, k = 8: {:?} per query", t0.elapsed() / queries.len() as u32);
    }
}
