//! `footage`: far keys drawn from the footage the manifold path passes (paper §3.2–3.3: the
//! path through the training codes runs through real frames of the video between the two
//! poses, and those frames are what an in-between far from both keys should show).
//!
//! The path is the min-cost path through the training codes' kNN graph (consecutive frames of
//! one stretch always linked; hop cost as `manifold` paths), unsmoothed: its nodes are real
//! frames. The in-betweens are placed along it at an even pace (its arc length in Z, with the
//! segment's easing), or at the pace the footage was filmed ([`Pace::Filmed`]). An in-between
//! that falls between nodes j and j + 1 is drawn by the segment's method between those two
//! real frames, which are neighbours in Z and so close in the picture: the warp moves one onto
//! the other rather than dissolving, and where an in-between lands on a node it is that real
//! frame. The two keys are the path's ends, so the keys stay exact and the first and last hops
//! are footage-sized. A short cut the path takes through one stretch of the clip, skipping a
//! few frames of one movement, is replaced by those frames ([`through_footage`]).
//!
//! [`route`] is `auto`'s rule: keys of one stretch of footage within the warp's tangents'
//! reach keep the straight line (today's warp, which follows the footage's own motion there);
//! clip frames farther apart take the footage path. Keys in different stretches (a folder's
//! numbering gap, a stretch deleted, another take) are routed by pose: they keep the straight
//! line when their codes lie as close as frames [`ACROSS`] apart in one stretch do, all but
//! the farthest [`ACROSS_QUANTILE`] of them ([`across_distance`]): within one stretch, every
//! pair of keys that close in frames keeps the line whatever its distance in Z, so keys across
//! a gap keep it as far as such pairs reach. They take the footage path when farther. Where a key is no frame of the
//! clip (an image, a pose) the reach is measured in Z too: the keys take the footage path when
//! their codes lie farther apart than frames [`REACH`] apart in one stretch of the clip
//! typically do. Where the graph links no route between two keys that `auto` sent to the
//! footage, the segment keeps the straight line and says so ([`Reason::Unlinked`]).

use super::graph::sq_dist;
use super::{KnnGraph, PathKind};
use crate::inbetween::tangents;
use crate::keys::Key;

/// Kept frames between two keys of one stretch up to which `auto` keeps the straight line:
/// the reach over which the warp's footage tangents count in full.
pub const REACH: usize = tangents::FULL_UNTIL;

/// Kept frames apart in one stretch whose distance in Z is how close keys in different
/// stretches must be to keep the straight line: as close as the warp's longest held-out gaps.
pub const ACROSS: usize = 32;

/// The quantile of the distances of frames [`ACROSS`] apart in one stretch up to which keys in
/// different stretches keep the straight line. The median misroutes: on the demo's held-out
/// gaps taken out of the clip (`chad bench synth --numbering-gaps`), keys 4 frames apart lay
/// beyond it as often as within, and the footage path drew them worse than the line
/// (`docs/results.md`, keys across a numbering gap).
pub const ACROSS_QUANTILE: f64 = 0.95;

/// How a footage path spends its time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Pace {
    /// An even pace along the path (its arc length in Z), with the segment's easing.
    #[default]
    Even,
    /// The footage's own pace: each hop between consecutive frames of one stretch takes the
    /// time the video took; other hops take their length at the clip's mean frame-to-frame pace.
    Filmed,
}

/// Why a segment is drawn the way it is (what the inspector says).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// The artist chose the path kind.
    Chosen,
    /// `auto`: both keys are frames of one stretch of the clip within [`REACH`].
    Near,
    /// `auto`: both keys are frames of one stretch, farther apart than [`REACH`].
    Far,
    /// `auto`: the keys are frames of different stretches of the clip, farther apart in Z
    /// than frames [`ACROSS`] apart in one stretch.
    Apart,
    /// `auto`: the keys are frames of different stretches of the clip, no farther apart in Z
    /// than frames [`ACROSS`] apart in one stretch.
    ApartNear,
    /// `auto` sent the keys to the footage path, and the graph links no route between them.
    Unlinked,
    /// `auto`: a key is no frame of the clip (an image or a pose), and the keys' codes are
    /// no farther apart than frames [`REACH`] apart in one stretch of the clip.
    NotFrames,
    /// `auto`: a key is no frame of the clip, and the keys' codes are farther apart than
    /// frames [`REACH`] apart in one stretch of the clip.
    NotFramesFar,
    /// The artist gave the segment via frames: its path runs through the footage to pass them.
    Via,
}

impl Reason {
    /// Whether the artist decided the route (a chosen kind, via frames), so that a route the
    /// graph cannot link is an error to report rather than `auto`'s straight line.
    pub fn by_the_artist(self) -> bool {
        matches!(self, Reason::Chosen | Reason::Via)
    }

    /// A sentence for the inspector.
    pub fn describe(self) -> String {
        match self {
            Reason::Chosen => "the path chosen for it (not auto)".into(),
            Reason::Near => format!("the keys are within {REACH} frames of one stretch of the clip: warped along the footage's own motion"),
            Reason::Far => {
                format!("the keys are more than {REACH} frames apart in the clip: drawn from the real frames the manifold path passes")
            }
            Reason::Apart => format!(
                "the keys come from different stretches of the clip, farther apart in pose than frames {ACROSS} apart in one: drawn from the real frames the manifold path passes"
            ),
            Reason::ApartNear => format!(
                "the keys come from different stretches of the clip, as close in pose as frames {ACROSS} apart in one: warped on the straight line"
            ),
            Reason::Unlinked => {
                "no route through the footage links the keys (they share no poses the clip shows): warped on the straight line".into()
            }
            Reason::NotFrames => format!(
                "a key is an image or a pose, as close to the other key as frames {REACH} apart in the clip: warped on the straight line"
            ),
            Reason::NotFramesFar => format!(
                "a key is an image or a pose, farther from the other key than frames {REACH} apart in the clip: drawn from the real frames the manifold path passes"
            ),
            Reason::Via => "it passes the via frames chosen for it, through the real frames between them".into(),
        }
    }
}

/// The path kind a segment from `a` to `b` takes: `auto` resolved by the rule of the module
/// doc, any other kind as it is. Keys that are no clip frames are measured against `graph`'s
/// codes; without it they keep the straight line.
pub fn route(kind: PathKind, a: &Key, b: &Key, graph: Option<&KnnGraph>) -> (PathKind, Reason) {
    if kind != PathKind::Auto {
        return (kind, Reason::Chosen);
    }
    match (&a.footage, &b.footage, graph) {
        (Some(fa), Some(fb), Some(g)) if fa.segment != fb.segment && sq_dist(&a.code, &b.code).sqrt() <= across_distance(g) => {
            (PathKind::Linear, Reason::ApartNear)
        }
        (Some(fa), Some(fb), _) if fa.segment != fb.segment => (PathKind::Footage, Reason::Apart),
        (Some(fa), Some(fb), _) if fa.index.abs_diff(fb.index) > REACH => (PathKind::Footage, Reason::Far),
        (Some(_), Some(_), _) => (PathKind::Linear, Reason::Near),
        (None, _, Some(g)) | (_, None, Some(g)) if sq_dist(&a.code, &b.code).sqrt() > reach_distance(g, REACH) => {
            (PathKind::Footage, Reason::NotFramesFar)
        }
        _ => (PathKind::Linear, Reason::NotFrames),
    }
}

/// Whether `auto` needs the training codes' graph to route a segment from `a` to `b`: when a
/// key is no clip frame, or the keys lie in different stretches.
pub fn routes_by_codes(a: &Key, b: &Key) -> bool {
    match (&a.footage, &b.footage) {
        (Some(fa), Some(fb)) => fa.segment != fb.segment,
        _ => true,
    }
}

/// How close in Z keys of different stretches keep the straight line: the distance of frames
/// [`ACROSS`] apart in one stretch at [`ACROSS_QUANTILE`] ([`distance_at`]), or, where no
/// stretch is that long, of frames as far apart as the longest stretch allows (0 where every
/// stretch is one frame).
pub fn across_distance(g: &KnnGraph) -> f64 {
    let n = g.training();
    let (mut longest, mut run) = (0usize, 0usize);
    for i in 0..n {
        run = if i > 0 && g.segment(i) == g.segment(i - 1) { run + 1 } else { 1 };
        longest = longest.max(run);
    }
    match ACROSS.min(longest.saturating_sub(1)) {
        0 => 0.0,
        frames => distance_at(g, frames, ACROSS_QUANTILE),
    }
}

/// The median distance in Z between training frames `frames` kept frames apart in one stretch
/// of the clip (infinite when no stretch is that long: keys then keep the line).
pub fn reach_distance(g: &KnnGraph, frames: usize) -> f64 {
    distance_at(g, frames, 0.5)
}

/// The distance in Z at quantile `q` (0 the smallest, 1 the largest) of training frames
/// `frames` kept frames apart in one stretch of the clip (infinite when no stretch is that
/// long).
pub fn distance_at(g: &KnnGraph, frames: usize, q: f64) -> f64 {
    let n = g.training();
    let mut d: Vec<f64> = (0..n.saturating_sub(frames))
        .filter(|&i| g.segment(i) == g.segment(i + frames))
        .map(|i| sq_dist(g.code(i), g.code(i + frames)).sqrt())
        .collect();
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.sort_by(f64::total_cmp);
    d[((d.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
}

/// How much longer than a hop in Z the footage between its two frames may be for the hop to
/// be replaced by that footage ([`through_footage`]). Over the three clips' far pairs, the
/// short cuts that skip a few frames of one movement measured 1.5–2.7 times their hop and the
/// detours (the footage leaving and coming back) 3.4 and more (`docs/results.md`, far
/// segments); any bound from 2.5 to 4.5 gives the same lunge figures and lower ghost on all three.
pub const DETOUR: f64 = 3.0;

/// The graph path `path` (its nodes' codes `chain`, the keys' own at the ends) with each short
/// cut through one stretch of the clip replaced by the footage it skips: a hop between frames
/// i and j of one stretch, |i − j| > 1, whose footage in between is at most [`DETOUR`] times
/// the hop's length in Z. The squared hop cost prefers such a chord to the frames between (a
/// movement's codes zigzag a little from frame to frame), so one hop carried several frames'
/// movement, paced by its short length in Z: the largest step of the sequence, a warp where
/// real frames exist. Through the footage each of those frames is shown, and the steps are
/// the footage's own. Hops across stretches, and detours, are kept.
///
/// A segment's `directness` (0..=1) asks for fewer real frames: the bound falls with it,
/// from [`DETOUR`] at 0 to 1 at 1 (no footage is shorter than its chord, so none is taken).
pub fn through_footage(g: &KnnGraph, path: &[usize], chain: &[Vec<f64>], directness: f64) -> (Vec<usize>, Vec<Vec<f64>>) {
    let bound = 1.0 + (DETOUR - 1.0) * (1.0 - directness.clamp(0.0, 1.0));
    let frames = g.training();
    let length = |a: usize, b: usize| sq_dist(g.code(a), g.code(b)).sqrt();
    let mut nodes = Vec::with_capacity(path.len());
    let mut codes = Vec::with_capacity(path.len());
    for (h, (&from, &to)) in path.iter().zip(path.iter().skip(1)).enumerate() {
        nodes.push(from);
        codes.push(chain[h].clone());
        let (lo, hi) = (from.min(to), from.max(to));
        let one_stretch = hi < frames && hi - lo > 1 && (lo..=hi).all(|m| g.segment(m) == g.segment(lo));
        if one_stretch && (lo..hi).map(|m| length(m, m + 1)).sum::<f64>() <= bound * length(lo, hi) {
            let between: Vec<usize> = if from < to { (lo + 1..hi).collect() } else { (lo + 1..hi).rev().collect() };
            for m in between {
                nodes.push(m);
                codes.push(g.code(m).iter().map(|&c| f64::from(c)).collect());
            }
        }
    }
    if let (Some(&last), Some(code)) = (path.last(), chain.last()) {
        nodes.push(last);
        codes.push(code.clone());
    }
    (nodes, codes)
}

/// The in-betweens `start..start + len` of a footage segment lie between the path's nodes
/// `from` and `from + 1` (positions in the plan's `nodes`; 0 is the first key, the last the
/// second key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hop {
    pub from: usize,
    pub start: usize,
    pub len: usize,
}

/// In-betweens placed on a footage path: each one's code and its weight within its hop.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Placed {
    /// Row-major codes, |Z| each: on the straight line between the hop's two nodes.
    pub codes: Vec<f32>,
    /// Each in-between's weight between its hop's two nodes (0: the first node's frame).
    pub weights: Vec<f32>,
    pub hops: Vec<Hop>,
}

/// Places in-betweens at the path fractions `fractions` (each in [0, 1]) on the chain of node
/// codes `chain` whose hops have the durations `durations` (one per hop, ≥ 0; all zero: even
/// by position).
pub fn place(chain: &[Vec<f64>], durations: &[f64], fractions: &[f64]) -> Placed {
    let dim = chain.first().map_or(0, Vec::len);
    let mut out = Placed { codes: Vec::with_capacity(fractions.len() * dim), ..Placed::default() };
    if chain.len() < 2 {
        for _ in fractions {
            out.codes.extend(chain.first().map_or(Vec::new(), |z| z.iter().map(|&v| v as f32).collect()));
            out.weights.push(0.0);
        }
        out.hops.push(Hop { from: 0, start: 0, len: fractions.len() });
        return out;
    }
    let hops = chain.len() - 1;
    let total: f64 = durations.iter().sum();
    let mut cum = Vec::with_capacity(hops + 1);
    cum.push(0.0);
    for h in 0..hops {
        let d = if total > 0.0 { durations.get(h).copied().unwrap_or(0.0).max(0.0) } else { 1.0 };
        cum.push(cum[h] + d);
    }
    let length = cum[hops];
    for (i, &f) in fractions.iter().enumerate() {
        let target = f.clamp(0.0, 1.0) * length;
        // The last hop whose start is at or before the target (a hop of zero duration is skipped).
        let from = cum.partition_point(|&c| c <= target).saturating_sub(1).min(hops - 1);
        let span = cum[from + 1] - cum[from];
        let u = if span > 0.0 { ((target - cum[from]) / span).clamp(0.0, 1.0) } else { 0.0 };
        out.codes.extend(chain[from].iter().zip(&chain[from + 1]).map(|(&p, &q)| ((1.0 - u) * p + u * q) as f32));
        out.weights.push(u as f32);
        match out.hops.last_mut() {
            Some(h) if h.from == from => h.len += 1,
            _ => out.hops.push(Hop { from, start: i, len: 1 }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keys::Footage;

    fn key(index: usize, segment: u32) -> Key {
        let footage = Footage { index, segment, before: None, after: None };
        Key { pixels: Vec::new(), code: Vec::new(), footage: Some(footage) }
    }

    #[test]
    fn auto_keeps_near_keys_of_one_stretch_and_routes_the_rest_through_the_footage() {
        let near = route(PathKind::Auto, &key(10, 0), &key(10 + REACH, 0), None);
        assert_eq!(near, (PathKind::Linear, Reason::Near));
        assert_eq!(route(PathKind::Auto, &key(10 + REACH + 1, 0), &key(10, 0), None), (PathKind::Footage, Reason::Far));
        // In different stretches, without the codes' graph to measure them by: the footage.
        assert_eq!(route(PathKind::Auto, &key(10, 0), &key(11, 1), None), (PathKind::Footage, Reason::Apart));
        let image = Key::new(Vec::new(), Vec::new());
        assert_eq!(route(PathKind::Auto, &image, &key(500, 0), None), (PathKind::Linear, Reason::NotFrames));
        for kind in [PathKind::Linear, PathKind::Spline, PathKind::Manifold, PathKind::Footage] {
            assert_eq!(route(kind, &key(0, 0), &key(900, 3), None), (kind, Reason::Chosen));
        }
    }

    #[test]
    fn a_pose_or_image_key_is_measured_against_the_clips_reach_in_z() {
        // 50 training codes on a line, one apart: frames REACH apart are REACH apart in Z.
        let n = 50;
        let codes: Vec<f32> = (0..n).flat_map(|i| [i as f32, 0.0]).collect();
        let g = KnnGraph::build(&codes, 2, &vec![0; n], 2);
        assert!((reach_distance(&g, REACH) - REACH as f64).abs() < 1e-9);
        let at = |x: f32, footage: bool| {
            let f = footage.then_some(Footage { index: x as usize, segment: 0, before: None, after: None });
            Key { pixels: Vec::new(), code: vec![x, 0.0], footage: f }
        };
        let pose = at(0.5, false);
        assert_eq!(route(PathKind::Auto, &pose, &at(10.0, true), Some(&g)), (PathKind::Linear, Reason::NotFrames));
        assert_eq!(route(PathKind::Auto, &at(45.0, true), &pose, Some(&g)), (PathKind::Footage, Reason::NotFramesFar));
        assert!(routes_by_codes(&pose, &at(3.0, true)) && !routes_by_codes(&at(1.0, true), &at(3.0, true)));
        // A clip with no stretch that long: the keys keep the line.
        let short = KnnGraph::build(&codes[..20], 2, &[0; 10], 2);
        assert!(reach_distance(&short, REACH).is_infinite());
        assert_eq!(route(PathKind::Auto, &pose, &at(45.0, false), Some(&short)).0, PathKind::Linear);
    }

    #[test]
    fn keys_in_different_stretches_are_routed_by_how_close_their_poses_are() {
        // Two stretches of 60 codes on one line, one apart (a numbering gap between frames
        // 59 and 60 that leaves the pose where it was).
        let n = 120;
        let codes: Vec<f32> = (0..n).flat_map(|i| [i as f32, 0.0]).collect();
        let segments: Vec<u32> = (0..n).map(|i| u32::from(i >= 60)).collect();
        let g = KnnGraph::build(&codes, 2, &segments, 2);
        assert!((reach_distance(&g, ACROSS) - ACROSS as f64).abs() < 1e-9);
        assert!((across_distance(&g) - ACROSS as f64).abs() < 1e-9);
        let at = |i: usize| {
            let segment = segments[i];
            Key { pixels: Vec::new(), code: vec![i as f32, 0.0], footage: Some(Footage { index: i, segment, before: None, after: None }) }
        };
        assert!(routes_by_codes(&at(50), &at(70)) && !routes_by_codes(&at(10), &at(50)));
        // Across the gap, as close as frames ACROSS apart in one stretch: the straight line.
        assert_eq!(route(PathKind::Auto, &at(59 - 10), &at(60 + 10), Some(&g)), (PathKind::Linear, Reason::ApartNear));
        assert_eq!(route(PathKind::Auto, &at(60 - 16), &at(60 + 15), Some(&g)).0, PathKind::Linear);
        // Farther: the footage.
        assert_eq!(route(PathKind::Auto, &at(10), &at(100), Some(&g)), (PathKind::Footage, Reason::Apart));
        // Stretches shorter than ACROSS: measured by the longest there is (here 9 frames).
        let short: Vec<u32> = (0..n).map(|i| (i / 10) as u32).collect();
        let g10 = KnnGraph::build(&codes, 2, &short, 2);
        assert!((across_distance(&g10) - 9.0).abs() < 1e-9);
        let at10 = |i: usize| Key { footage: Some(Footage { index: i, segment: short[i], before: None, after: None }), ..at(i) };
        assert_eq!(route(PathKind::Auto, &at10(15), &at10(24), Some(&g10)).0, PathKind::Linear);
        assert_eq!(route(PathKind::Auto, &at10(15), &at10(25), Some(&g10)), (PathKind::Footage, Reason::Apart));
        // Within one stretch nothing changed: frames, not Z.
        assert_eq!(route(PathKind::Auto, &at(0), &at(REACH + 1), Some(&g)), (PathKind::Footage, Reason::Far));
    }

    #[test]
    fn keys_across_a_gap_keep_the_line_as_far_as_frames_across_apart_in_one_stretch_reach() {
        // One stretch of 200 codes that mostly hold still (steps of 0.1) and move fast for 10
        // frames (steps of 5), then a second stretch far away: the median distance of frames
        // ACROSS apart is small (still footage), its 95th percentile spans the fast move.
        let mut x = 0.0f32;
        let mut line = Vec::new();
        for i in 0..200 {
            line.push(x);
            x += if (100..110).contains(&i) { 5.0 } else { 0.1 };
        }
        line.extend((0..40).map(|i| 1000.0 + i as f32));
        let n = line.len();
        let codes: Vec<f32> = line.iter().flat_map(|&v| [v, 0.0]).collect();
        let segments: Vec<u32> = (0..n).map(|i| u32::from(i >= 200)).collect();
        let g = KnnGraph::build(&codes, 2, &segments, 2);
        let d: Vec<f64> = (0..200 - ACROSS).map(|i| f64::from(line[i + ACROSS] - line[i])).collect();
        let mut sorted = d;
        sorted.sort_by(f64::total_cmp);
        let want = sorted[((sorted.len() - 1) as f64 * ACROSS_QUANTILE).round() as usize];
        assert!((across_distance(&g) - want).abs() < 1e-4, "{} against {want}", across_distance(&g));
        assert!(reach_distance(&g, ACROSS) < 4.0 && want > 40.0, "median {} against {want}", reach_distance(&g, ACROSS));
        // Two keys across the gap, 20 apart in Z: beyond the median, within the quantile.
        let key = |code: f32, segment: u32| Key {
            pixels: Vec::new(),
            code: vec![code, 0.0],
            footage: Some(Footage { index: 0, segment, before: None, after: None }),
        };
        assert_eq!(route(PathKind::Auto, &key(990.0, 0), &key(1010.0, 1), Some(&g)), (PathKind::Linear, Reason::ApartNear));
        assert_eq!(route(PathKind::Auto, &key(900.0, 0), &key(1010.0, 1), Some(&g)), (PathKind::Footage, Reason::Apart));
    }

    #[test]
    fn a_short_cut_through_one_stretch_is_replaced_by_its_footage_and_a_detour_is_kept() {
        // Stretch 0: frames 0..10 along x, zigzagging by ±0.4 in y (the footage between two
        // frames is about 1.07 times their chord). Stretch 1: frames 10..20, out to x = 25 and
        // back (the footage between its ends, 45, is nine times their chord, 5).
        let mut points: Vec<[f32; 2]> = (0..10).map(|i| [i as f32, if i % 2 == 0 { 0.0 } else { 0.4 }]).collect();
        points.extend((0..10i32).map(|i| [5.0 * (5 - (i - 5).abs()) as f32, 2.0]));
        let codes: Vec<f32> = points.iter().flatten().copied().collect();
        let segments: Vec<u32> = (0..20).map(|i| u32::from(i >= 10)).collect();
        let g = KnnGraph::build(&codes, 2, &segments, 3);
        let chain = |path: &[usize]| -> Vec<Vec<f64>> { path.iter().map(|&v| g.code(v).iter().map(|&c| f64::from(c)).collect()).collect() };
        let nodes = |path: &[usize], directness: f64| through_footage(&g, path, &chain(path), directness).0;
        assert_eq!(nodes(&[0, 3, 9], 0.0), (0..10).collect::<Vec<_>>());
        // Backwards, in the footage's reverse order.
        assert_eq!(nodes(&[9, 6], 0.0), vec![9, 8, 7, 6]);
        // Across stretches nothing is added, though the footage from 8 to 10 is only 1.24
        // times their chord, and the detour is kept.
        assert_eq!(nodes(&[8, 10], 0.0), vec![8, 10]);
        assert_eq!(nodes(&[10, 19], 0.0), vec![10, 19]);
        // A fully direct segment takes no footage the chord is shorter than.
        assert_eq!(nodes(&[0, 3, 9], 1.0), vec![0, 3, 9]);
        // The ends keep the chain's codes (a key's own code), the footage its frames' codes.
        let mut ends = chain(&[0, 3]);
        ends[0] = vec![-0.5, 0.1];
        ends[1] = vec![3.5, 0.2];
        let (path, codes) = through_footage(&g, &[0, 3], &ends, 0.0);
        assert_eq!(path, vec![0, 1, 2, 3]);
        assert_eq!(codes, vec![vec![-0.5, 0.1], vec![1.0, f64::from(0.4f32)], vec![2.0, 0.0], vec![3.5, 0.2]]);
    }

    #[test]
    fn placing_on_an_even_chain_lands_on_nodes_and_between_them_in_order() {
        // Four nodes one apart on a line; fractions of the length 3.
        let chain: Vec<Vec<f64>> = (0..4).map(|i| vec![f64::from(i), 0.0]).collect();
        let fractions = [0.0, 1.0 / 6.0, 1.0 / 3.0, 0.5, 2.0 / 3.0, 0.9, 1.0];
        let p = place(&chain, &[1.0, 1.0, 1.0], &fractions);
        let xs: Vec<f32> = p.codes.chunks(2).map(|z| z[0]).collect();
        for (x, f) in xs.iter().zip(fractions) {
            assert!((f64::from(*x) - 3.0 * f).abs() < 1e-5, "{x} at {f}");
        }
        let want = [Hop { from: 0, start: 0, len: 2 }, Hop { from: 1, start: 2, len: 2 }, Hop { from: 2, start: 4, len: 3 }];
        assert_eq!(p.hops, want);
        // On a node the weight is 0 (that node's frame); the end is hop 2 at weight 1.
        assert_eq!((p.weights[2], p.weights[4]), (0.0, 0.0));
        assert!((p.weights[1] - 0.5).abs() < 1e-6 && (p.weights[6] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn durations_set_the_pace_and_a_zero_hop_is_never_landed_in() {
        let chain: Vec<Vec<f64>> = (0..4).map(|i| vec![f64::from(i)]).collect();
        // Hop 1 takes no time: half the time in hop 0, half in hop 2.
        let p = place(&chain, &[1.0, 0.0, 1.0], &[0.25, 0.5, 0.75]);
        assert_eq!(p.hops.iter().map(|h| (h.from, h.len)).collect::<Vec<_>>(), vec![(0, 1), (2, 2)]);
        assert_eq!(p.weights, vec![0.5, 0.0, 0.5]);
        // All zero: even by position.
        assert_eq!(place(&chain, &[0.0; 3], &[0.5]).codes, vec![1.5]);
    }
}
