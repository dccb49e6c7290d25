//! Motion paths through many keyframes (paper §3.2, generalised from one pair to a sequence):
//! an ordered list of keys with output times; between consecutive keys a path in Z of one of
//! three kinds and an easing curve for its timing. The in-betweens of a segment A → B are
//! f = (1 − t)·D(f_A, x(z) − x_A) + t·D(f_B, x(z) − x_B) with z the path point and t the eased
//! parameter ([`crate::inbetween::warp::along_with`]); the frame at a key's time is the key.
//!
//! - [`PathKind::Linear`]: the straight line in Z.
//! - [`PathKind::Spline`]: a centripetal Catmull–Rom spline through all key codes
//!   ([`curve`]): the tangent is continuous through interior keys.
//! - [`PathKind::Manifold`]: the shortest path through the training codes' kNN graph
//!   ([`graph`]), smoothed ([`resample::smooth`], `smooth`) and resampled by arc length, so it
//!   stays where the video has data instead of cutting across Z.
//! - [`PathKind::Footage`]: the same graph path unsmoothed, drawn from the real frames it
//!   passes ([`footage`]): for keys far apart in the clip.
//! - [`PathKind::Auto`] (the default): per segment, the straight line for keys of one stretch
//!   of footage near each other, the footage path for keys far apart ([`footage::route`]).
//!
//! Every kind is resampled by arc length within a segment, so the (eased) parameter is the
//! fraction of the segment's length travelled: even speed with `linear`, never zero at an
//! interior key. Path planning works on codes only; `render` runs the decoder.

pub mod curve;
pub mod draw;
pub mod ease;
pub mod footage;
pub mod graph;
mod planner;
pub mod render;
pub mod resample;
pub mod sized;
pub mod spec;
pub mod via;

use std::fmt;

pub use draw::{segment, At, Drawer};
pub use ease::Ease;
pub use footage::{Hop, Pace, Reason};
pub use graph::KnnGraph;
pub use planner::plan;
pub use render::{render, spans};
pub use spec::{add_via, check_times, parse_keys_file, KeyAt, SpecError, ViaAt};
pub use via::{Via, MAX_VIA};

pub use crate::inbetween::Render;
use crate::inbetween::SynthError;
use crate::keys::{Key, Keyframe};
use crate::model::{Model, ModelError};

/// Default neighbours per training code in the manifold graph.
pub const DEFAULT_NEIGHBOURS: usize = 8;
/// Default smoothing of manifold paths (see [`resample::smooth`]).
pub const DEFAULT_SMOOTH: f64 = 1.0;

/// Errors planning a motion path.
#[derive(Debug, thiserror::Error)]
pub enum PathError {
    #[error("{keys} keys need {} segments, got {segments}", keys - 1)]
    SegmentCount { keys: usize, segments: usize },
    #[error("the keyframes' codes differ in length: they come from different models; make the keys again from this model")]
    CodeLengths,
    #[error("manifold and footage paths need the training frames' codes (a trained model)")]
    NoGraph,
    #[error("a footage path needs the model's training frames: open the training clip")]
    NoFootage,
    /// What cannot be drawn at the output size, and what can.
    #[error("at the output size: {0}")]
    Unsized(#[from] sized::Unsized),
    #[error("source frame {} was not read at the output size", crate::video::number_label(*.0))]
    NotReadAtSize(u32),
    #[error(transparent)]
    Video(#[from] crate::video::VideoError),
    /// A broken invariant of the planner: a bug, never the artist's input.
    #[error("internal: {0}")]
    Internal(&'static str),
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error(
        "no path through the training frames from key {from} to key {to}: the kNN graph is not connected there; try more --neighbours"
    )]
    Disconnected { from: usize, to: usize },
    /// The segment's path runs through Z, and the keys have no codes: no model is trained yet.
    #[error("segment {segment}: the {kind} path needs a trained model ({})", reason.describe())]
    Untrained { segment: usize, kind: PathKind, reason: Reason },
    /// A via frame the segment's path cannot pass.
    #[error("segment {segment}: {}", via_problem(*position, *not_a_node))]
    Via { segment: usize, position: usize, not_a_node: bool },
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Synth(#[from] SynthError),
}

/// How a segment travels through Z.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PathKind {
    /// Per segment: the straight line for keys near each other in pose, the footage path for
    /// keys far apart (the rule is `footage::route`'s).
    #[default]
    Auto,
    /// The straight line between the two keys' codes.
    Linear,
    /// A centripetal Catmull–Rom spline through all keys' codes.
    Spline,
    /// The shortest path through the training codes, smoothed.
    Manifold,
    /// The shortest path through the training codes, drawn from the real frames it passes.
    Footage,
}

impl PathKind {
    /// All kinds, in menu order.
    pub const ALL: [PathKind; 5] = [PathKind::Auto, PathKind::Linear, PathKind::Spline, PathKind::Manifold, PathKind::Footage];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            PathKind::Auto => "auto",
            PathKind::Linear => "linear",
            PathKind::Spline => "spline",
            PathKind::Manifold => "manifold",
            PathKind::Footage => "footage",
        }
    }

    /// Whether planning this kind needs the training codes' graph.
    pub fn needs_graph(self) -> bool {
        matches!(self, PathKind::Manifold | PathKind::Footage)
    }
}

impl fmt::Display for PathKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

fn via_problem(position: usize, not_a_node: bool) -> String {
    let nth = position + 1;
    match not_a_node {
        true => format!("via frame {nth} is no frame the model was trained on: choose another frame"),
        false => format!(
            "no route through the training frames reaches via frame {nth} (it shares no poses with the frames before it): choose another frame, or try more --neighbours"
        ),
    }
}

/// One segment's choices.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Segment {
    pub path: PathKind,
    pub ease: Ease,
    /// Training frames the path must pass, in order ([`via`]): the segment then runs through
    /// the graph (a footage path, or the manifold path where that is its kind).
    pub via: Via,
    /// Paths through the graph: 0 (the default) passes as many real frames as the hop cost
    /// asks, 1 takes the most direct route (the geodesic), past the fewest ([`HopCost`]).
    pub directness: f64,
}

impl Segment {
    /// A segment of `path` timed by `ease`, with no via frame.
    pub fn new(path: PathKind, ease: Ease) -> Self {
        Self { path, ease, via: Via::NONE, directness: 0.0 }
    }

    /// The same segment passing `via`.
    #[must_use]
    pub fn via(self, via: Via) -> Self {
        Self { via, ..self }
    }

    /// The same segment `directness` direct (0..=1).
    #[must_use]
    pub fn direct(self, directness: f64) -> Self {
        Self { directness: directness.clamp(0.0, 1.0), ..self }
    }
}

/// What a manifold path minimises over the graph's edges (lengths: Euclidean distance in Z).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum HopCost {
    /// Total length: the geodesic; prefers long hops between distant neighbours.
    Distance,
    /// Sum of squared hop lengths: prefers many short hops, so the path stays closer to the
    /// training codes (measured on the demo model: `docs/methods.md`, hop cost).
    /// The default, for that reason.
    #[default]
    Squared,
}

impl HopCost {
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            HopCost::Distance => "distance",
            HopCost::Squared => "squared",
        }
    }

    /// What a hop of `length` costs on a segment of `directness` (0 today's rule, 1 the
    /// geodesic): squared hops weigh `length^(2 − directness)`, so that a more direct segment
    /// takes longer hops past fewer real frames and covers less of Z, at a slower pace.
    fn cost(self, length: f64, directness: f64) -> f64 {
        match self {
            HopCost::Distance => length,
            HopCost::Squared if directness <= 0.0 => length * length,
            HopCost::Squared => length.powf(2.0 - directness.min(1.0)),
        }
    }
}

/// Settings of manifold paths (stored in projects: [`crate::project::Synthesis::paths`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ManifoldOptions {
    /// Neighbours per training code in the kNN graph.
    pub neighbours: usize,
    /// Smoothing strength `s` of [`resample::smooth`]: 0 = through the training codes.
    pub smooth: f64,
    /// What the shortest path minimises.
    pub cost: HopCost,
    /// How footage paths spend their time.
    pub pace: Pace,
}

impl Default for ManifoldOptions {
    fn default() -> Self {
        Self { neighbours: DEFAULT_NEIGHBOURS, smooth: DEFAULT_SMOOTH, cost: HopCost::Squared, pace: Pace::Even }
    }
}

/// A resolved keyframe at an output time; `training_index` is the training frame it is (for
/// source-frame keys), which is its node in the manifold graph.
#[derive(Debug, Clone)]
pub struct TimedKey {
    pub key: Key,
    pub time: u32,
    pub training_index: Option<usize>,
}

/// The in-betweens of one segment: path codes (row-major, |Z| each) and blend weights.
#[derive(Debug, Clone)]
pub struct SegmentPlan {
    /// The kind the segment takes (`auto` resolved) and why.
    pub kind: PathKind,
    pub reason: Reason,
    pub codes: Vec<f32>,
    /// Each in-between's blend weight between the segment's keys; on a footage path, between
    /// the two nodes of its hop.
    pub weights: Vec<f32>,
    /// Manifold and footage paths: the graph nodes visited, ends included (training frame
    /// indices; nodes ≥ N are keys added to the graph). Empty for other kinds.
    pub nodes: Vec<usize>,
    /// Footage paths: which in-betweens lie between which nodes of `nodes`. Empty for other kinds.
    pub hops: Vec<Hop>,
}

impl SegmentPlan {
    /// Each in-between's code, |Z| = `k` values each (empty codes when `k` is 0: keys drawn
    /// without a model).
    pub fn code_rows(&self, k: usize) -> Vec<Vec<f32>> {
        match k {
            0 => vec![Vec::new(); self.weights.len()],
            k => self.codes.chunks_exact(k).map(<[f32]>::to_vec).collect(),
        }
    }

    /// The training frames the segment's path passes, keys excluded (for the editor's strip).
    pub fn passes(&self, training: usize) -> Vec<usize> {
        match self.nodes.len() {
            0..=2 => Vec::new(),
            n => self.nodes[1..n - 1].iter().copied().filter(|&v| v < training).collect(),
        }
    }
}

/// The kind each segment takes, `auto` resolved ([`footage::route`]; `graph` measures keys
/// that are no clip frames).
pub fn routes(keys: &[TimedKey], segments: &[Segment], graph: Option<&KnnGraph>) -> Vec<(PathKind, Reason)> {
    keys.windows(2)
        .zip(segments)
        .map(|(w, s)| match (s.via.is_empty(), s.path) {
            (true, _) => footage::route(s.path, &w[0].key, &w[1].key, graph),
            (false, PathKind::Manifold) => (PathKind::Manifold, Reason::Via),
            (false, _) => (PathKind::Footage, Reason::Via),
        })
        .collect()
}

/// Whether planning `segments` through `keys` needs the training codes' graph: a segment on
/// the graph's paths, or an `auto` one whose route is measured in Z.
pub fn needs_graph(keys: &[TimedKey], segments: &[Segment]) -> bool {
    keys.windows(2).zip(segments).any(|(w, s)| {
        if !s.via.is_empty() {
            return true;
        }
        let by_codes = s.path == PathKind::Auto && footage::routes_by_codes(&w[0].key, &w[1].key);
        by_codes || footage::route(s.path, &w[0].key, &w[1].key, None).0.needs_graph()
    })
}

/// The training frame a keyframe is, if it is a source frame of `model`.
pub fn training_index(model: &Model, key: &Keyframe) -> Option<usize> {
    match key {
        Keyframe::Frame(n) => model.meta.kept_for_number(*n),
        Keyframe::Image(_) | Keyframe::Pose(_) => None,
    }
}

/// The training frames' codes in Z without the decoder: what paths through the training
/// frames are planned on. A trained model's, or a new model's as its decoder starts training
/// (the PCA is fitted in seconds; [`crate::model::train::train_seen`]), so that footage paths
/// can be planned, and drawn by the flow warp between their real frames, long before the
/// decoder's first checkpoint.
#[derive(Debug, Clone)]
pub struct Codes {
    k: usize,
    rows: Vec<f32>,
    segments: Vec<u32>,
}

impl Codes {
    /// A model's training codes.
    pub fn of(model: &Model) -> Self {
        Self { k: model.k(), rows: model.codes.clone(), segments: model.meta.segments.clone() }
    }

    /// |Z|.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Training frames.
    pub fn len(&self) -> usize {
        self.rows.len().checked_div(self.k).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Training frame `j`'s code.
    pub fn code(&self, j: usize) -> &[f32] {
        &self.rows[j * self.k..(j + 1) * self.k]
    }

    /// The manifold graph over these codes.
    pub fn graph(&self, neighbours: usize) -> KnnGraph {
        KnnGraph::build(&self.rows, self.k, &self.segments, neighbours)
    }
}

/// The manifold graph of a model's training codes.
pub fn model_graph(model: &Model, neighbours: usize) -> KnnGraph {
    KnnGraph::build(&model.codes, model.k(), &model.meta.segments, neighbours)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn names_are_clap_and_serde_names() {
        for k in PathKind::ALL {
            assert_eq!(PathKind::from_str(k.name(), false), Ok(k));
            assert_eq!(serde_json::to_string(&k).unwrap(), format!("\"{k}\""));
        }
        assert_eq!(PathKind::value_variants(), &PathKind::ALL);
        for c in [HopCost::Distance, HopCost::Squared] {
            assert_eq!(HopCost::from_str(c.name(), false), Ok(c));
        }
        assert!(PathKind::from_str("zigzag", false).is_err());
    }
}
