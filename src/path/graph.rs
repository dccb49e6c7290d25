//! The data graph behind `manifold` paths (paper §3.2 interpolates along a path in Z; a
//! straight line between distant codes leaves the region the video covers): a k-nearest-
//! neighbour graph over the training codes, edges weighted by Euclidean distance in Z, with
//! consecutive training frames of one segment always linked (the video itself is a path), and
//! Dijkstra's shortest path between two nodes. Keys that are not training frames are added as
//! extra nodes linked to their k nearest training codes.
//!
//! kNN is brute force, O(N²·|Z|): for the demo clip (832 codes, |Z| = 200) building the graph
//! takes a fraction of a second (`chad bench paths` prints the time); quadratic, so fine for N
//! up to a few thousand, and built only when a segment is `manifold`.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Adjacency lists: `adj[i]` = (neighbour, edge length).
pub type Adjacency = Vec<Vec<(usize, f64)>>;

/// A kNN graph over codes.
#[derive(Debug, Clone)]
pub struct KnnGraph {
    dim: usize,
    /// Node codes, row-major: the training codes first, then any added nodes.
    codes: Vec<f32>,
    /// Number of training nodes (added nodes only link to these).
    training: usize,
    k: usize,
    adj: Adjacency,
    /// The training nodes' clip segments.
    segments: Vec<u32>,
    /// Mean distance between consecutive training codes of one segment (0 without any).
    mean_step: f64,
}

impl KnnGraph {
    /// The graph over `codes` (N × `dim`, row-major) linking each code to its `k` nearest
    /// others (undirected) and each frame to the next one of the same `segments` entry.
    pub fn build(codes: &[f32], dim: usize, segments: &[u32], k: usize) -> Self {
        let n = codes.len().checked_div(dim).unwrap_or(0);
        let mut adj: Adjacency = vec![Vec::new(); n];
        let mut row: Vec<(f64, usize)> = Vec::with_capacity(n);
        for i in 0..n {
            row.clear();
            row.extend((0..n).filter(|&j| j != i).map(|j| (sq_dist(&codes[i * dim..(i + 1) * dim], &codes[j * dim..(j + 1) * dim]), j)));
            for (d2, j) in nearest(&mut row, k) {
                adj[i].push((j, d2.sqrt()));
                adj[j].push((i, d2.sqrt()));
            }
        }
        let (mut steps, mut count) = (0.0, 0usize);
        for i in 1..n.min(segments.len()) {
            if segments[i] == segments[i - 1] {
                let d = sq_dist(&codes[(i - 1) * dim..i * dim], &codes[i * dim..(i + 1) * dim]).sqrt();
                adj[i - 1].push((i, d));
                adj[i].push((i - 1, d));
                steps += d;
                count += 1;
            }
        }
        let mean_step = if count > 0 { steps / count as f64 } else { 0.0 };
        for list in &mut adj {
            list.sort_by_key(|e| e.0);
            list.dedup_by_key(|e| e.0);
        }
        Self { dim, codes: codes[..n * dim].to_vec(), training: n, k, adj, segments: segments.to_vec(), mean_step }
    }

    /// How many nodes are training frames (the first ones; nodes past them are added keys).
    pub fn training(&self) -> usize {
        self.training.min(self.segments.len())
    }

    /// The clip segment of training node `i` (`None` for an added node).
    pub fn segment(&self, i: usize) -> Option<u32> {
        if i < self.training {
            self.segments.get(i).copied()
        } else {
            None
        }
    }

    /// Mean distance in Z between consecutive training frames of one segment: the clip's pace.
    pub fn mean_step(&self) -> f64 {
        self.mean_step
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.adj.len()
    }

    /// Whether the graph has no node.
    pub fn is_empty(&self) -> bool {
        self.adj.is_empty()
    }

    /// Code of node `i`.
    pub fn code(&self, i: usize) -> &[f32] {
        &self.codes[i * self.dim..(i + 1) * self.dim]
    }

    /// Neighbours of node `i` with edge lengths, by node number.
    pub fn neighbours(&self, i: usize) -> &[(usize, f64)] {
        &self.adj[i]
    }

    /// Adds a node for `code` linked to its k nearest training codes; returns its number.
    pub fn add_node(&mut self, code: &[f32]) -> usize {
        let id = self.adj.len();
        let mut row: Vec<(f64, usize)> = (0..self.training).map(|j| (sq_dist(code, self.code(j)), j)).collect();
        let mut list = Vec::new();
        for (d2, j) in nearest(&mut row, self.k.max(1)) {
            list.push((j, d2.sqrt()));
            self.adj[j].push((id, d2.sqrt()));
        }
        self.adj.push(list);
        self.codes.extend_from_slice(code);
        id
    }

    /// Shortest path from `from` to `to`: its length and nodes (both ends included), or
    /// `None` if they are not connected.
    pub fn shortest_path(&self, from: usize, to: usize) -> Option<(f64, Vec<usize>)> {
        dijkstra(&self.adj, from, to)
    }

    /// As [`Self::shortest_path`], minimising the sum of `cost(edge length)`; the length
    /// returned is that sum.
    pub fn shortest_path_by(&self, from: usize, to: usize, cost: impl Fn(f64) -> f64) -> Option<(f64, Vec<usize>)> {
        dijkstra_by(&self.adj, from, to, cost)
    }
}

/// The `k` smallest entries of `row` (unordered).
fn nearest(row: &mut [(f64, usize)], k: usize) -> Vec<(f64, usize)> {
    let k = k.min(row.len());
    if k == 0 {
        return Vec::new();
    }
    if k < row.len() {
        row.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
    }
    row[..k].to_vec()
}

/// Squared Euclidean distance, accumulated in f64.
pub fn sq_dist(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| f64::from(x - y) * f64::from(x - y)).sum()
}

#[derive(PartialEq)]
struct Entry(f64, usize);

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        // Reversed: BinaryHeap is a max-heap and we want the nearest first.
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Dijkstra's shortest path on non-negative edge lengths: (length, nodes from `from` to `to`),
/// or `None` if `to` cannot be reached (or either node does not exist).
pub fn dijkstra(adj: &[Vec<(usize, f64)>], from: usize, to: usize) -> Option<(f64, Vec<usize>)> {
    dijkstra_by(adj, from, to, |w| w)
}

/// [`dijkstra`] with each edge costing `cost(length)` (non-negative).
pub fn dijkstra_by(adj: &[Vec<(usize, f64)>], from: usize, to: usize, cost: impl Fn(f64) -> f64) -> Option<(f64, Vec<usize>)> {
    let n = adj.len();
    if from >= n || to >= n {
        return None;
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![usize::MAX; n];
    let mut heap = BinaryHeap::new();
    dist[from] = 0.0;
    heap.push(Entry(0.0, from));
    while let Some(Entry(d, u)) = heap.pop() {
        if u == to {
            break;
        }
        if d > dist[u] {
            continue;
        }
        for &(v, w) in &adj[u] {
            let nd = d + cost(w);
            if nd < dist[v] {
                dist[v] = nd;
                prev[v] = u;
                heap.push(Entry(nd, v));
            }
        }
    }
    if !dist[to].is_finite() {
        return None;
    }
    let mut nodes = vec![to];
    while let Some(&last) = nodes.last() {
        if last == from {
            break;
        }
        nodes.push(prev[last]);
    }
    nodes.reverse();
    Some((dist[to], nodes))
}
