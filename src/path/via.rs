//! Via frames: real frames a segment's path must pass, in order ("go through the smile"). A
//! segment with via frames runs through the training codes' graph (a footage path, or a
//! manifold path where that is the segment's kind): the min-cost path from its first key to the
//! first via frame, from there to the next, and so on to its second key.
//!
//! [`Via`] is a short list kept by value, so that a segment's settings stay `Copy` and
//! hashable (the worker's cache key): the frames as the caller numbers them (source frame
//! numbers in a project, training frames in [`super::Segment`]).

use super::KnnGraph;

/// The most via frames one segment may have.
pub const MAX_VIA: usize = 8;

/// Up to [`MAX_VIA`] frames, in the order the path passes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Via {
    frames: [u32; MAX_VIA],
    len: u8,
}

/// More via frames than [`MAX_VIA`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("a segment passes at most {MAX_VIA} via frames, got {0}")]
pub struct TooManyVia(pub usize);

impl Via {
    /// No via frame.
    pub const NONE: Via = Via { frames: [0; MAX_VIA], len: 0 };

    /// The frames `frames`, in this order.
    ///
    /// # Errors
    /// More than [`MAX_VIA`] frames.
    pub fn new(frames: &[u32]) -> Result<Self, TooManyVia> {
        if frames.len() > MAX_VIA {
            return Err(TooManyVia(frames.len()));
        }
        let mut v = Self::NONE;
        v.frames[..frames.len()].copy_from_slice(frames);
        v.len = frames.len() as u8;
        Ok(v)
    }

    pub fn as_slice(&self) -> &[u32] {
        &self.frames[..usize::from(self.len)]
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// Each frame renumbered by `f` (e.g. a source frame number to its training frame).
    ///
    /// # Errors
    /// The first frame `f` has no number for.
    pub fn map(&self, f: impl Fn(u32) -> Option<u32>) -> Result<Self, u32> {
        let mut v = *self;
        for slot in &mut v.frames[..usize::from(self.len)] {
            *slot = f(*slot).ok_or(*slot)?;
        }
        Ok(v)
    }
}

/// Why no path passes the via frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unreached {
    /// Via frame `0` (its position in the list) is no node of the graph.
    NotANode(usize),
    /// No route leads to via frame `0` (its position in the list; the list's length: the
    /// second key).
    Unlinked(usize),
}

/// The min-cost path through `g` from node `from`, through each node of `via` in order, to
/// node `to`: the nodes visited, ends included, each via node once where two legs meet. `cost`
/// weighs each edge's length, as a manifold path's hop cost.
///
/// # Errors
/// A via frame that is no node of `g`, or a leg that no route links.
pub fn chain_through(g: &KnnGraph, from: usize, via: &[usize], to: usize, cost: impl Fn(f64) -> f64) -> Result<Vec<usize>, Unreached> {
    if let Some(i) = via.iter().position(|&v| v >= g.len()) {
        return Err(Unreached::NotANode(i));
    }
    let mut nodes = vec![from];
    for (leg, &next) in via.iter().chain([&to]).enumerate() {
        let here = *nodes.last().unwrap_or(&from);
        let (_, path) = g.shortest_path_by(here, next, &cost).ok_or(Unreached::Unlinked(leg))?;
        nodes.extend(path.into_iter().skip(1));
    }
    Ok(nodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_via_list_keeps_its_order_and_refuses_more_than_it_holds() {
        let v = Via::new(&[30, 10, 20]).unwrap();
        assert_eq!(v.as_slice(), &[30, 10, 20]);
        assert_eq!(v.map(|n| Some(n + 1)).unwrap().as_slice(), &[31, 11, 21]);
        assert_eq!(v.map(|n| (n != 10).then_some(n)), Err(10));
        assert_eq!(Via::new(&[1; MAX_VIA + 1]), Err(TooManyVia(MAX_VIA + 1)));
        assert!(Via::NONE.is_empty() && Via::new(&[]).unwrap() == Via::NONE);
    }

    /// Codes on a line 0, 1, …, 9 in one stretch: the graph's paths run along it.
    fn line() -> KnnGraph {
        let codes: Vec<f32> = (0..10).map(|i| i as f32).collect();
        KnnGraph::build(&codes, 1, &[0; 10], 2)
    }

    #[test]
    fn the_chain_passes_every_via_node_in_order() {
        let g = line();
        let direct = chain_through(&g, 2, &[], 5, |w| w).unwrap();
        assert_eq!(direct, vec![2, 3, 4, 5]);
        // Through 8 and back: every node on the way, 8 once.
        let back = chain_through(&g, 2, &[8], 5, |w| w).unwrap();
        assert_eq!(back, vec![2, 3, 4, 5, 6, 7, 8, 7, 6, 5]);
        // A via node on a key is passed without a hop of zero length.
        assert_eq!(chain_through(&g, 2, &[2], 4, |w| w).unwrap(), vec![2, 3, 4]);
        assert_eq!(chain_through(&g, 2, &[3, 42], 4, |w| w), Err(Unreached::NotANode(1)));
    }

    #[test]
    fn a_leg_without_a_route_is_named() {
        // Two stretches far apart, each its own component (k = 1 links each node to its
        // nearest only, within its stretch).
        let codes = [0.0, 1.0, 100.0, 101.0];
        let g = KnnGraph::build(&codes, 1, &[0, 0, 1, 1], 1);
        assert_eq!(chain_through(&g, 0, &[1, 3], 1, |w| w), Err(Unreached::Unlinked(1)));
    }
}
