//! Candidate selection for detail transfer (paper §3.3.1): an exact min-cost path through a layered graph.
//!
//! Between keyframes A and B every in-between frame `i = 1..T` has `k` candidates (warped real frames `f̃ₛⁱ`); we
//! pick one per frame. The graph runs from A (layer 0, one node) through the `T` candidate layers to B (layer
//! `T + 1`, one node); a path costs `Σ_i α·data(i, choiceᵢ) + Σ_i β·smooth(i, choiceᵢ₋₁, choiceᵢ)` with the edges
//! from A and to B included, `data = L1(f_tⁱ, f̃ₛⁱ)` (generated frame vs candidate) and `smooth = L1` between
//! consecutive chosen candidates (A and B are the keyframe images). Because the cost is a sum over consecutive
//! pairs, dynamic programming (Viterbi) finds the global optimum in `O(T k²)`.

/// Exact minimum-cost path through a layered graph (Viterbi).
///
/// `data[i][j]`: cost of candidate `j` in layer `i` (`i = 0..T`); `trans[i][a][b]`: cost from choice `a` in layer
/// `i − 1` to choice `b` in layer `i`, where for `i == 0` the previous layer is the start node, so `trans[0]` has a
/// single row; `end[j]`: cost from layer `T − 1`'s candidate `j` to the end node. Layers may have different sizes.
/// Returns `(total cost, chosen index per layer)`; among equal-cost paths the lexicographically smallest
/// (by the choices at the last layer, then backwards) is returned. Sums are accumulated in `f64`.
/// With `T == 0` there is nothing to choose: returns `(0.0, vec![])` (the direct A→B edge is not modelled).
///
/// # Panics
/// If the table shapes are inconsistent or a layer is empty.
pub fn min_cost_path(data: &[Vec<f32>], trans: &[Vec<Vec<f32>>], end: &[f32]) -> (f32, Vec<usize>) {
    let t = data.len();
    assert_eq!(trans.len(), t, "min_cost_path: need one transition table per layer");
    if t == 0 {
        assert!(end.is_empty(), "min_cost_path: no layers but a non-empty end table");
        return (0.0, Vec::new());
    }
    assert!(data.iter().all(|d| !d.is_empty()), "min_cost_path: empty layer");
    assert_eq!(end.len(), data[t - 1].len(), "min_cost_path: end table size differs from the last layer");
    // cost[j]: cheapest cost of a path from the start node to candidate j of the current layer (inclusive).
    // back[i][j]: predecessor of candidate j of layer i on that path (unused for i == 0).
    let mut back: Vec<Vec<usize>> = Vec::with_capacity(t);
    assert_eq!(trans[0].len(), 1, "min_cost_path: trans[0] must have a single row (the start node)");
    assert_eq!(trans[0][0].len(), data[0].len(), "min_cost_path: trans[0] row size differs from layer 0");
    let mut cost: Vec<f64> = data[0].iter().zip(&trans[0][0]).map(|(&d, &e)| f64::from(d) + f64::from(e)).collect();
    back.push(vec![0; data[0].len()]);
    for i in 1..t {
        let (prev, cur) = (data[i - 1].len(), data[i].len());
        assert_eq!(trans[i].len(), prev, "min_cost_path: trans[{i}] row count differs from layer {}", i - 1);
        assert!(trans[i].iter().all(|r| r.len() == cur), "min_cost_path: trans[{i}] row size differs from layer {i}");
        let mut next = Vec::with_capacity(cur);
        let mut from = Vec::with_capacity(cur);
        for b in 0..cur {
            let (mut best, mut arg) = (f64::INFINITY, 0);
            for (a, &ca) in cost.iter().enumerate() {
                let c = ca + f64::from(trans[i][a][b]);
                if c < best {
                    (best, arg) = (c, a);
                }
            }
            next.push(best + f64::from(data[i][b]));
            from.push(arg);
        }
        cost = next;
        back.push(from);
    }
    let (mut best, mut arg) = (f64::INFINITY, 0);
    for (j, (&c, &e)) in cost.iter().zip(end).enumerate() {
        let c = c + f64::from(e);
        if c < best {
            (best, arg) = (c, j);
        }
    }
    let mut path = vec![0; t];
    path[t - 1] = arg;
    for i in (1..t).rev() {
        path[i - 1] = back[i][path[i]];
    }
    (best as f32, path)
}

/// Mean absolute difference of two equally long images.
///
/// # Panics
/// If the lengths differ.
pub fn l1(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "l1: image sizes differ");
    if a.is_empty() {
        return 0.0;
    }
    let s: f64 = a.iter().zip(b).map(|(&x, &y)| f64::from((x - y).abs())).sum();
    (s / a.len() as f64) as f32
}

/// Builds the cost tables from images and solves with [`min_cost_path`].
///
/// `generated[i]`: the generated in-between `f_tⁱ` of layer `i`; `candidates[i][j]`: candidate `j` (warped real frame)
/// for layer `i`; `key_a`, `key_b`: the keyframe images. Data costs are `α · L1(generated, candidate)`, transition
/// costs (including from A and to B) `β · L1` between consecutive candidates, L1 being the mean absolute difference.
/// Returns the chosen candidate index per layer.
///
/// # Panics
/// If `generated` and `candidates` have different lengths, a layer has no candidates, or image sizes differ.
pub fn select_candidates(
    generated: &[Vec<f32>],
    candidates: &[Vec<Vec<f32>>],
    key_a: &[f32],
    key_b: &[f32],
    alpha: f32,
    beta: f32,
) -> Vec<usize> {
    assert_eq!(generated.len(), candidates.len(), "select_candidates: one candidate list per generated frame");
    let t = generated.len();
    if t == 0 {
        return Vec::new();
    }
    let data: Vec<Vec<f32>> = generated.iter().zip(candidates).map(|(g, cs)| cs.iter().map(|c| alpha * l1(g, c)).collect()).collect();
    let mut trans: Vec<Vec<Vec<f32>>> = Vec::with_capacity(t);
    trans.push(vec![candidates[0].iter().map(|c| beta * l1(key_a, c)).collect()]);
    for i in 1..t {
        trans.push(candidates[i - 1].iter().map(|a| candidates[i].iter().map(|b| beta * l1(a, b)).collect()).collect());
    }
    let end: Vec<f32> = candidates[t - 1].iter().map(|c| beta * l1(c, key_b)).collect();
    min_cost_path(&data, &trans, &end).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn path_cost(data: &[Vec<f32>], trans: &[Vec<Vec<f32>>], end: &[f32], path: &[usize]) -> f64 {
        let mut c = 0.0;
        let mut prev = 0;
        for (i, &j) in path.iter().enumerate() {
            c += f64::from(data[i][j]) + f64::from(trans[i][prev][j]);
            prev = j;
        }
        c + f64::from(end[prev])
    }

    /// Enumerates every path (mixed-radix counter over the layer sizes); returns the minimum cost.
    fn brute_force(data: &[Vec<f32>], trans: &[Vec<Vec<f32>>], end: &[f32]) -> f64 {
        let mut path = vec![0; data.len()];
        let mut best = f64::INFINITY;
        loop {
            best = best.min(path_cost(data, trans, end, &path));
            let mut i = 0;
            loop {
                if i == path.len() {
                    return best;
                }
                path[i] += 1;
                if path[i] < data[i].len() {
                    break;
                }
                path[i] = 0;
                i += 1;
            }
        }
    }

    /// `(data, trans, end)` tables as taken by [`min_cost_path`].
    type Graph = (Vec<Vec<f32>>, Vec<Vec<Vec<f32>>>, Vec<f32>);

    fn random_graph(rng: &mut SplitMix64, sizes: &[usize]) -> Graph {
        let data = sizes.iter().map(|&k| (0..k).map(|_| rng.uniform_f32()).collect()).collect();
        let trans = (0..sizes.len())
            .map(|i| {
                let rows = if i == 0 { 1 } else { sizes[i - 1] };
                (0..rows).map(|_| (0..sizes[i]).map(|_| 2.0 * rng.uniform_f32()).collect()).collect()
            })
            .collect();
        let end = (0..sizes[sizes.len() - 1]).map(|_| rng.uniform_f32()).collect();
        (data, trans, end)
    }

    #[test]
    fn dp_equals_brute_force_on_random_graphs() {
        let mut rng = SplitMix64::new(11);
        for case in 0..400 {
            let t = 1 + rng.below(6);
            let sizes: Vec<usize> = if case % 3 == 0 {
                (0..t).map(|_| 1 + rng.below(4)).collect() // ragged layers
            } else {
                vec![1 + rng.below(4); t] // uniform k, including k = 1
            };
            let (data, trans, end) = random_graph(&mut rng, &sizes);
            let (total, path) = min_cost_path(&data, &trans, &end);
            let brute = brute_force(&data, &trans, &end);
            assert_eq!(path.len(), t);
            assert!(path.iter().zip(&sizes).all(|(&j, &k)| j < k));
            let recomputed = path_cost(&data, &trans, &end, &path);
            assert!((recomputed - brute).abs() < 1e-9, "case {case}: path cost {recomputed} vs brute {brute}");
            assert!((f64::from(total) - brute).abs() < 1e-5, "case {case}: reported {total} vs brute {brute}");
        }
    }

    #[test]
    fn k_one_and_t_one() {
        let (total, path) = min_cost_path(&[vec![2.0]], &[vec![vec![1.0]]], &[0.5]);
        assert_eq!((total, path), (3.5, vec![0]));
        let (total, path) = min_cost_path(&[vec![3.0, 1.0, 2.0]], &[vec![vec![0.0, 5.0, 0.0]]], &[0.0, 0.0, 0.5]);
        assert_eq!((total, path), (2.5, vec![2]));
        assert_eq!(min_cost_path(&[], &[], &[]), (0.0, vec![]));
    }

    #[test]
    fn smoothness_overrides_data() {
        // Keyframes and candidates are flat images. Per frame, candidate 0 matches the generated frame best
        // (value 0.45 vs generated 0.5), but candidate 1 equals both keyframes (value 0.0): with β ≫ α the path
        // must take candidate 1 everywhere, with β = 0 candidate 0.
        let n = 16;
        let img = |v: f32| vec![v; n];
        let generated = vec![img(0.5), img(0.5), img(0.5)];
        let candidates: Vec<Vec<Vec<f32>>> = (0..3).map(|_| vec![img(0.45), img(0.0)]).collect();
        let (a, b) = (img(0.0), img(0.0));
        assert_eq!(select_candidates(&generated, &candidates, &a, &b, 1.0, 0.0), vec![0, 0, 0]);
        assert_eq!(select_candidates(&generated, &candidates, &a, &b, 1.0, 10.0), vec![1, 1, 1]);
        // Middle frame: candidate 0 (0.9) fits its data perfectly but is 0.8 away from its neighbours, candidate 1
        // (0.2) costs 0.7 in data and 0.1 per edge. β = 0.1: 0.16 vs 0.72, data wins; β = 2: 3.2 vs 1.1, smoothness wins.
        let generated = vec![img(0.1), img(0.9), img(0.1)];
        let candidates = vec![vec![img(0.1)], vec![img(0.9), img(0.2)], vec![img(0.1)]];
        let (a, b) = (img(0.1), img(0.1));
        assert_eq!(select_candidates(&generated, &candidates, &a, &b, 1.0, 0.1), vec![0, 0, 0]);
        assert_eq!(select_candidates(&generated, &candidates, &a, &b, 1.0, 2.0), vec![0, 1, 0]);
    }

    #[test]
    fn l1_is_mean_absolute_difference() {
        assert_eq!(l1(&[0.0, 1.0, 0.5, 0.25], &[1.0, 1.0, 0.0, 0.75]), 0.5);
        assert_eq!(l1(&[], &[]), 0.0);
    }
}
