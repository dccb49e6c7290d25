//! The planner: every segment's path codes from its keys and its [`Segment`] choice, the
//! straight line, the spline, or a min-cost path through the training frames' kNN graph (a
//! manifold path smoothed, a footage path hop by hop between real frames, through its via
//! frames).

use std::borrow::Cow;

use super::curve::{self, CatmullRom};
use super::footage::{self, Pace};
use super::resample::{self, Polyline};
use super::*;

/// Plans every segment's path codes. `segments` has one entry per pair of consecutive keys;
/// `graph` is needed when [`needs_graph`] says so (`opts.neighbours` is the graph's business
/// and unused here).
pub fn plan(
    keys: &[TimedKey],
    segments: &[Segment],
    graph: Option<&KnnGraph>,
    opts: &ManifoldOptions,
) -> Result<Vec<SegmentPlan>, PathError> {
    check_times(&keys.iter().map(|k| k.time).collect::<Vec<_>>())?;
    if segments.len() != keys.len() - 1 {
        return Err(PathError::SegmentCount { keys: keys.len(), segments: segments.len() });
    }
    let dim = keys[0].key.code.len();
    if keys.iter().any(|k| k.key.code.len() != dim) {
        return Err(PathError::CodeLengths);
    }
    let points: Vec<Vec<f64>> = keys.iter().map(|k| k.key.code.iter().map(|&v| f64::from(v)).collect()).collect();
    let spline = segments.iter().any(|s| s.path == PathKind::Spline).then(|| CatmullRom::new(&points, curve::CENTRIPETAL));
    let kinds = routes(keys, segments, graph);
    // Without codes (no model yet) only the straight line can be drawn.
    if let Some((i, &(kind, reason))) = kinds.iter().enumerate().find(|(_, (k, _))| dim == 0 && *k != PathKind::Linear) {
        return Err(PathError::Untrained { segment: i + 1, kind, reason });
    }
    let nodes = match kinds.iter().any(|(k, _)| k.needs_graph()) {
        true => Some(key_nodes(keys, graph.ok_or(PathError::NoGraph)?)),
        false => None,
    };
    let graph_nodes = || nodes.as_ref().ok_or(PathError::Internal("graph not built"));
    let mut plans = Vec::with_capacity(segments.len());
    for (i, (seg, &(kind, reason))) in segments.iter().zip(&kinds).enumerate() {
        let n = (keys[i + 1].time - keys[i].time - 1) as usize;
        let mut nodes = Vec::new();
        let fractions = (1..=n).map(|j| seg.ease.apply(j as f64 / (n + 1) as f64));
        let (mut kind, mut reason) = (kind, reason);
        if kind == PathKind::Footage {
            let (g, ids) = graph_nodes()?;
            match graph_chain(g, ids, &points, i, seg, opts) {
                Ok((path, chain)) => {
                    let (path, chain) = footage::through_footage(g, &path, &chain, seg.directness);
                    let durations = hop_durations(g, &path, &chain, opts.pace);
                    let placed = footage::place(&chain, &durations, &fractions.collect::<Vec<_>>());
                    plans.push(SegmentPlan { kind, reason, codes: placed.codes, weights: placed.weights, nodes: path, hops: placed.hops });
                    continue;
                }
                // `auto` never fails for want of a route: the straight line, said.
                Err(PathError::Disconnected { .. }) if !reason.by_the_artist() => (kind, reason) = (PathKind::Linear, Reason::Unlinked),
                Err(e) => return Err(e),
            }
        }
        let line = match kind {
            // `Auto` is resolved by `routes` and `Footage` planned above.
            PathKind::Linear | PathKind::Auto | PathKind::Footage => Polyline::new(vec![points[i].clone(), points[i + 1].clone()]),
            PathKind::Spline => {
                let s = spline.as_ref().ok_or(PathError::Internal("spline not built"))?;
                Polyline::new(s.sample_span(i, (4 * n).max(64)))
            }
            PathKind::Manifold => {
                let (g, ids) = graph_nodes()?;
                let (path, chain) = graph_chain(g, ids, &points, i, seg, opts)?;
                nodes = path;
                let smoothed = resample::smooth(&chain, opts.smooth);
                Polyline::new(CatmullRom::new(&smoothed, curve::CENTRIPETAL).sample_all(16))
            }
        };
        let mut plan =
            SegmentPlan { kind, reason, codes: Vec::with_capacity(n * dim), weights: Vec::with_capacity(n), nodes, hops: Vec::new() };
        for t in fractions {
            plan.codes.extend(line.at(t).iter().map(|&v| v as f32));
            plan.weights.push(t as f32);
        }
        plans.push(plan);
    }
    Ok(plans)
}

/// The nodes a graph path visits (ends included) and their codes.
type Chain = (Vec<usize>, Vec<Vec<f64>>);

/// Segment `i`'s min-cost path through `g` from key node `ids[i]` through the segment's via
/// frames to `ids[i + 1]`: the nodes visited and their codes, whose ends are the keys' own codes
/// (identical for frame keys).
fn graph_chain(
    g: &KnnGraph,
    ids: &[usize],
    points: &[Vec<f64>],
    i: usize,
    seg: &Segment,
    opts: &ManifoldOptions,
) -> Result<Chain, PathError> {
    let through: Vec<usize> = seg.via.as_slice().iter().map(|&v| v as usize).collect();
    let cost = |w| opts.cost.cost(w, seg.directness);
    let path = via::chain_through(g, ids[i], &through, ids[i + 1], cost).map_err(|e| match e {
        _ if through.is_empty() => PathError::Disconnected { from: i + 1, to: i + 2 },
        via::Unreached::NotANode(position) => PathError::Via { segment: i + 1, position, not_a_node: true },
        via::Unreached::Unlinked(position) => PathError::Via { segment: i + 1, position, not_a_node: false },
    })?;
    let mut chain: Vec<Vec<f64>> = path.iter().map(|&v| g.code(v).iter().map(|&c| f64::from(c)).collect()).collect();
    let last = chain.len() - 1;
    chain[0] = points[i].clone();
    chain[last] = points[i + 1].clone();
    Ok((path, chain))
}

/// How long each hop of a footage path takes ([`Pace`]): its length in Z for an even pace;
/// as filmed, the kept frames between two nodes of one stretch, and for any other hop its
/// length at the clip's mean frame-to-frame pace.
fn hop_durations(g: &KnnGraph, path: &[usize], chain: &[Vec<f64>], pace: Pace) -> Vec<f64> {
    chain
        .windows(2)
        .zip(path.windows(2))
        .map(|(c, p)| {
            let length = curve::distance(&c[0], &c[1]);
            match (pace, g.segment(p[0]), g.segment(p[1])) {
                (Pace::Filmed, Some(s0), Some(s1)) if s0 == s1 => p[0].abs_diff(p[1]) as f64,
                (Pace::Filmed, ..) if g.mean_step() > 0.0 => length / g.mean_step(),
                _ => length,
            }
        })
        .collect()
}

/// The graph with every key that is not a training frame added, and each key's node.
fn key_nodes<'g>(keys: &[TimedKey], graph: &'g KnnGraph) -> (Cow<'g, KnnGraph>, Vec<usize>) {
    let mut g = Cow::Borrowed(graph);
    let ids = keys
        .iter()
        .map(|k| match k.training_index {
            Some(i) if i < graph.len() => i,
            _ => g.to_mut().add_node(&k.key.code),
        })
        .collect();
    (g, ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_direct_segment_takes_fewer_longer_hops() {
        // Squared hops weigh length^(2 − directness): closed form, and today's rule exactly at 0.
        assert_eq!((HopCost::Squared.cost(3.0, 0.0), HopCost::Squared.cost(3.0, 1.0)), (9.0, 3.0));
        assert!((HopCost::Squared.cost(3.0, 0.5) - 3f64.powf(1.5)).abs() < 1e-12);
        assert_eq!(HopCost::Distance.cost(3.0, 0.0), 3.0);
        // Codes zigzag along x: through every one costs less in squared hops, the direct hop
        // from the first to the last is shorter in total.
        let codes: Vec<f32> = [(0.0, 0.0), (1.0, 0.4), (2.0, 0.0), (3.0, 0.4)].iter().flat_map(|&(x, y)| [x, y]).collect();
        let graph = KnnGraph::build(&codes, 2, &[0, 1, 2, 3], 3);
        let key = |i: usize, time| TimedKey { key: Key::new(Vec::new(), codes[2 * i..2 * i + 2].to_vec()), time, training_index: Some(i) };
        let keys = [key(0, 0), key(3, 9)];
        let nodes = |d: f64| {
            let seg = Segment::new(PathKind::Footage, Ease::Linear).direct(d);
            plan(&keys, &[seg], Some(&graph), &ManifoldOptions::default()).expect("plan")[0].nodes.clone()
        };
        assert_eq!(nodes(0.0), vec![0, 1, 2, 3]);
        assert_eq!(nodes(1.0), vec![0, 3]);
    }
}
