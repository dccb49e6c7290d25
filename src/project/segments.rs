//! The segments of an animation: each pair of consecutive keys, with everything its
//! in-betweens depend on. A [`SegmentKey`] is the cache key of the worker's results, so an edit
//! recomputes only the segments whose key changed: retiming a whole run of keys keeps every
//! segment whose length is unchanged, and λ is not part of it (a λ change is a re-blend).

use super::{KeyRef, Project};
use crate::inbetween::warp::WarpOptions;
use crate::inbetween::{Align, Method, Structure};
use crate::path::{Ease, HopCost, ManifoldOptions, Pace, PathKind, Via};

/// What a segment's in-betweens depend on (not where it sits in time, not λ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SegmentKey {
    pub from: KeyRef,
    pub to: KeyRef,
    pub inbetweens: u32,
    pub ease: Ease,
    /// The segment's own method and path where the artist chose them, else the project's.
    pub method: Method,
    pub path: PathKind,
    /// Source frames the path must pass, in order, and how direct a path through the footage
    /// is (percent).
    pub via: Via,
    pub directness: u8,
    /// Spline paths bend towards the keys before and after the segment.
    pub before: Option<KeyRef>,
    pub after: Option<KeyRef>,
    /// Detail transfer only: its settings, which the render draws with.
    pub detail: Option<DetailKey>,
    /// The warp's refinement and sampling, where a warp is drawn (the warp method, detail on
    /// the warp's structure).
    pub warp: Option<WarpOptions>,
    /// Where the path may run through the training frames (`auto`, manifold, footage): the
    /// graph's settings, which the planner reads.
    pub paths: Option<PathsKey>,
}

impl SegmentKey {
    /// The path settings the segment is planned with (the defaults where its path never runs
    /// through the training frames, which never reads them).
    pub fn paths(&self) -> ManifoldOptions {
        self.paths.map_or_else(ManifoldOptions::default, |p| p.options())
    }

    /// The structure detail transfer draws on (the warp's for every other method).
    pub fn structure(&self) -> Structure {
        self.detail.map_or(Structure::Warp, |d| d.structure)
    }

    /// Detail transfer's settings for this segment at λ (a re-blend, so not in the key), or
    /// `None` for another method.
    pub fn detail_params(&self, lambda: f32) -> Option<crate::inbetween::DetailParams> {
        self.detail.map(|d| d.params(lambda))
    }
}

/// Detail transfer's settings as a segment's key holds them (the weights as bits, so that the
/// key can be hashed), λ aside: the one source the render reads them from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DetailKey {
    pub k: usize,
    alpha: u32,
    beta: u32,
    pub align: Align,
    pub structure: Structure,
    pub trust: bool,
    pub dissolve: usize,
}

impl DetailKey {
    /// What a detail segment reads of the project's settings.
    pub fn of(s: &super::Synthesis) -> Self {
        Self {
            k: s.k,
            alpha: s.alpha.to_bits(),
            beta: s.beta.to_bits(),
            align: s.align,
            structure: s.structure,
            trust: s.trust,
            dissolve: s.dissolve,
        }
    }

    /// The settings the render draws with, at `lambda`.
    pub fn params(&self, lambda: f32) -> crate::inbetween::DetailParams {
        let weights = (f32::from_bits(self.alpha), f32::from_bits(self.beta), lambda);
        let chosen = crate::inbetween::DetailParams::chosen(self.k, weights, self.align, self.structure);
        crate::inbetween::DetailParams { trust: self.trust, dissolve: self.dissolve, ..chosen }
    }
}

/// The training frames' graph settings as a segment's key holds them (the smoothing as bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PathsKey {
    neighbours: usize,
    smooth: u64,
    cost: HopCost,
    pace: Pace,
}

impl PathsKey {
    pub fn of(o: &ManifoldOptions) -> Self {
        Self { neighbours: o.neighbours, smooth: o.smooth.to_bits(), cost: o.cost, pace: o.pace }
    }

    /// The settings the planner reads.
    pub fn options(&self) -> ManifoldOptions {
        ManifoldOptions { neighbours: self.neighbours, smooth: f64::from_bits(self.smooth), cost: self.cost, pace: self.pace }
    }
}

/// A segment at its place in the animation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SegmentSpec {
    pub key: SegmentKey,
    /// Output time of the first key; in-between j (1-based) is at `start_time + j`.
    pub start_time: u32,
}

impl SegmentSpec {
    /// Output time of the segment's last key.
    pub fn end_time(&self) -> u32 {
        self.start_time + self.key.inbetweens + 1
    }

    /// Whether `time` is an in-between of this segment (not a key).
    pub fn contains(&self, time: u32) -> bool {
        time > self.start_time && time < self.end_time()
    }

    /// How far the segment is from output time `focus`: 0 when `focus` is one of its
    /// in-betweens, else 1 + the distance to its nearer key (the worker's order of work).
    pub fn distance(&self, focus: u32) -> u32 {
        if self.contains(focus) {
            0
        } else {
            1 + self.start_time.abs_diff(focus).min(self.end_time().abs_diff(focus))
        }
    }
}

/// The handles of every posed key of `doc`, by what the key shows (for the worker, which
/// solves each pose once).
pub fn pose_table(doc: &Project) -> Vec<(KeyRef, Vec<crate::pose::Handle>)> {
    let mut out: Vec<(KeyRef, Vec<crate::pose::Handle>)> =
        doc.keys.iter().filter(|k| k.is_posed()).map(|k| (k.key_ref(), k.pose.clone())).collect();
    out.sort_by_key(|p| p.0);
    out.dedup_by_key(|p| p.0);
    out
}

/// The segments of `doc`, in time order: each with the project's settings, or its own path
/// and method where the artist chose them.
pub fn segment_specs(doc: &Project) -> Vec<SegmentSpec> {
    let keys = &doc.keys;
    keys.windows(2)
        .enumerate()
        .map(|(i, w)| {
            let choice = &w[0].segment;
            let (method, path) = (choice.method.unwrap_or(doc.synthesis.method), choice.path.unwrap_or(doc.synthesis.path));
            let spline = path == PathKind::Spline;
            let read = Read::of(&doc.synthesis, method, path, !choice.via.is_empty());
            let key = SegmentKey {
                from: w[0].key_ref(),
                to: w[1].key_ref(),
                inbetweens: w[1].time - w[0].time - 1,
                ease: w[0].ease,
                method,
                path,
                // A choice of more via frames than a segment holds is refused by its command.
                via: Via::new(&choice.via).unwrap_or_default(),
                directness: if read.paths.is_some() { choice.directness } else { 0 },
                before: if spline && i > 0 { Some(keys[i - 1].key_ref()) } else { None },
                after: if spline { keys.get(i + 2).map(super::KeyFrame::key_ref) } else { None },
                detail: read.detail,
                warp: read.warp,
                paths: read.paths,
            };
            SegmentSpec { start_time: w[0].time, key }
        })
        .collect()
}

/// What a segment reads of the synthesis settings, as its method and path read them (only
/// that, so that a change of another stays a cache hit): [`SegmentKey`]'s fields of the same
/// names.
struct Read {
    detail: Option<DetailKey>,
    warp: Option<WarpOptions>,
    paths: Option<PathsKey>,
}

impl Read {
    /// What a segment of `method` and `path` reads of `s`; with via frames its path runs
    /// through the training frames whatever its kind.
    fn of(s: &super::Synthesis, method: Method, path: PathKind, via: bool) -> Self {
        let through_footage = via || matches!(path, PathKind::Auto | PathKind::Manifold | PathKind::Footage);
        let warp = method == Method::Warp || (method == Method::Detail && s.structure == Structure::Warp);
        Self {
            detail: (method == Method::Detail).then(|| DetailKey::of(s)),
            warp: warp.then_some(s.warp),
            paths: through_footage.then(|| PathsKey::of(&s.paths)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::project::command::{apply, Bounds, Command};
    use crate::project::tests::sample;
    use crate::project::KeyId;

    #[test]
    fn an_edit_changes_only_the_segments_it_touches() {
        let mut p = sample();
        let before = segment_specs(&p);
        assert_eq!(before.len(), 2);
        assert_eq!((before[0].key.inbetweens, before[1].key.inbetweens), (11, 17));
        apply(&mut p, &Command::SetKeySource { id: KeyId(3), source_frame: 91 }, &Bounds::default()).unwrap();
        let after = segment_specs(&p);
        assert_eq!(after[0], before[0]);
        assert_ne!(after[1].key, before[1].key);
        // λ is a re-blend, not a new segment.
        let mut s = p.synthesis;
        s.lambda = 3.0;
        apply(&mut p, &Command::SetSynthesis { synthesis: s, gesture: None }, &Bounds::default()).unwrap();
        assert_eq!(segment_specs(&p), after);
        // Shifting the last two keys together moves the second segment but keeps its key.
        apply(&mut p, &Command::SetInbetweens { id: KeyId(1), inbetweens: 5 }, &Bounds::default()).unwrap();
        let shifted = segment_specs(&p);
        assert_eq!(shifted[1].key, after[1].key);
        assert_eq!(shifted[1].start_time, 6);
        assert!(shifted[1].contains(7) && !shifted[1].contains(6) && !shifted[1].contains(shifted[1].end_time()));
    }

    #[test]
    fn a_segments_own_choice_overrides_the_projects_for_that_segment_only() {
        use crate::project::SegmentChoice;
        let mut p = sample();
        let before = segment_specs(&p);
        let choice = SegmentChoice { path: Some(PathKind::Footage), method: Some(Method::Flow), via: vec![55, 60], directness: 30 };
        apply(&mut p, &Command::SetSegment { id: KeyId(2), segment: choice }, &Bounds::default()).unwrap();
        let after = segment_specs(&p);
        assert_eq!(after[0], before[0]);
        let k = after[1].key;
        assert_eq!((k.path, k.method, k.via.as_slice(), k.directness), (PathKind::Footage, Method::Flow, &[55, 60][..], 30));
        assert!(k.warp.is_none() && k.detail.is_none() && k.paths.is_some());
        // The project's method changes the first segment only: the second keeps its own.
        let mut s = p.synthesis;
        s.method = Method::Crossfade;
        apply(&mut p, &Command::SetSynthesis { synthesis: s, gesture: None }, &Bounds::default()).unwrap();
        let third = segment_specs(&p);
        assert_eq!((third[0].key.method, third[1].key), (Method::Crossfade, k));
    }
}
