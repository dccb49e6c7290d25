//! What the worker holds for an open project: the model, its training clip (checked frame by
//! frame against the model's fingerprints, so a model from another clip is refused), the
//! manifold graph, and the in-betweens computed so far, per segment. While a new video's model
//! trains, the clip alone ([`Session::untrained`]): what needs no model is drawn from it, and
//! the rest says it waits for the model.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use super::{Cancel, JobError};
use crate::gpu::{Backend, BlendFrame};
use crate::inbetween::Render;
use crate::keys::{Key, KeyError};
use crate::model::Model;
use crate::path::{self, KnnGraph, Segment, TimedKey};
use crate::pose::{Handle, PoseError};
use crate::project::segments::SegmentKey;
use crate::project::{KeyRef, Synthesis};
use crate::video::Clip;

mod poses;

/// One computed segment: its in-betweens (planar f32) and, for detail transfer, each frame's
/// blend kept for λ changes.
#[derive(Default)]
pub struct SegmentResult {
    pub frames: Vec<Vec<f32>>,
    pub blends: Vec<BlendFrame>,
    /// λ the frames were blended at (detail only).
    pub lambda: f32,
    /// What drew the segment (`None` for a failed one).
    pub route: Option<super::types::Route>,
    /// How much λ's whole travel changes its frames, on average (detail transfer only; 0–1).
    pub travel: Option<f32>,
    /// `(height, width)` the segment was last sent to the viewer at, drawn at the viewer's
    /// size; `None`: only at the model's. `frames` are the model's size either way.
    pub size: Option<(usize, usize)>,
    /// The viewer's size `(height, width)` the segment cannot be drawn at (and why not), so its
    /// frames stay at the model's there.
    pub view_refused: Option<((usize, usize), String)>,
    /// The plan it was drawn by, which the viewer-size pass and an export draw by again.
    pub planned: Option<Arc<Planned>>,
}

/// A planned segment: its two keys at the model's size and its plan (what [`path::segment`] draws).
pub struct Planned {
    pub a: Key,
    pub b: Key,
    pub plan: path::SegmentPlan,
}

/// The loaded model with its clip, or the clip alone before training's first checkpoint
/// (with the training codes once the PCA is fitted).
pub struct Session {
    pub model: Option<Arc<Model>>,
    pub clip: Arc<Clip>,
    /// The training frames' codes: the model's, or before its first checkpoint the new
    /// model's PCA codes ([`Session::fitted`]), so that footage paths need not wait for the
    /// decoder.
    codes: Option<Arc<path::Codes>>,
    /// The training codes' graph and the neighbours it was built with.
    graph: Option<(usize, KnnGraph)>,
    pub cache: HashMap<SegmentKey, SegmentResult>,
    /// The handles of the posed keys the editor asked for last.
    poses: HashMap<KeyRef, Vec<Handle>>,
    /// Solved poses (with the mean remaining handle error in pixels), or why they failed.
    posed: HashMap<KeyRef, Result<(Key, f32), Arc<PoseError>>>,
    /// Source frames cut at the viewer's size `(width, height)`, by number (keys and footage
    /// nodes of the segments drawn at it), at most [`VIEW_FRAMES`] of them.
    pub view_frames: Option<((u32, u32), HashMap<u32, Key>)>,
}

/// Computed segments kept beyond the wanted ones ([`Session::prune`]).
pub const KEPT_UNWANTED: usize = 64;

/// Source frames kept at the viewer's size (about 20 MB for a viewer of 300 × 500 pixels,
/// 200 MB at 1920 × 1080).
pub const VIEW_FRAMES: usize = 32;

impl Session {
    pub fn new(model: Arc<Model>, clip: Arc<Clip>) -> Self {
        let codes = Some(Arc::new(path::Codes::of(&model)));
        Self { model: Some(model), codes, ..Self::untrained(clip) }
    }

    /// A new video's clip before any model is trained on it.
    pub fn untrained(clip: Arc<Clip>) -> Self {
        Self {
            model: None,
            clip,
            codes: None,
            graph: None,
            cache: HashMap::new(),
            poses: HashMap::new(),
            posed: HashMap::new(),
            view_frames: None,
        }
    }

    /// Takes a new model's training codes (its PCA fitted, its decoder not trained yet) into a
    /// session without a model, when they are codes of this session's clip: the segments that
    /// waited for them are computed again. `false` when they are not taken.
    pub fn fitted(&mut self, codes: Arc<path::Codes>) -> bool {
        if self.model.is_some() || codes.len() != self.clip.len() {
            return false;
        }
        self.codes = Some(codes);
        self.graph = None;
        // Failures are kept as empty results (not retried in a loop): what waited is retried.
        self.cache.retain(|_, r| r.route.is_some());
        true
    }

    /// Whether this session's model was trained on exactly `clip`'s frames (same resolution,
    /// same kept frames by their fingerprints).
    pub fn knows(&self, clip: &Clip) -> bool {
        self.model.as_ref().is_some_and(|m| {
            m.meta.res() == clip.res as usize
                && m.meta.hashes.len() == clip.len()
                && m.meta.hashes.iter().enumerate().all(|(i, &h)| crate::hash::fingerprint(clip.frame(i)) == h)
        })
    }

    /// Forgets computed segments no longer `wanted` once more than [`KEPT_UNWANTED`] of them
    /// are kept (for undo's way back), so that a long session of edits does not hold every
    /// segment it ever computed.
    pub fn prune(&mut self, wanted: &[crate::project::segments::SegmentSpec]) {
        let wanted: std::collections::HashSet<SegmentKey> = wanted.iter().map(|s| s.key).collect();
        if self.cache.len() > wanted.len() + KEPT_UNWANTED {
            self.cache.retain(|k, _| wanted.contains(k));
        }
    }

    /// The frames' side in pixels (the model's resolution, which its clip was decoded at).
    pub fn res(&self) -> usize {
        self.clip.res as usize
    }

    /// The model, or what needs it as the error that says it is not trained yet.
    fn model(&self, what: &'static str) -> Result<&Arc<Model>, JobError> {
        self.model.as_ref().ok_or(JobError::Untrained(what))
    }

    /// The key a [`KeyRef`] shows: the source frame, posed by its handles (solved once, then
    /// cached; a failed solve is remembered too, so it is not retried in a loop).
    pub fn key(&mut self, r: KeyRef) -> Result<Key, JobError> {
        Ok(self.posed_key(r)?.0)
    }

    /// The key for a source frame number.
    fn frame_key(&self, number: u32) -> Result<Key, JobError> {
        let i = self.clip.kept_for_number(number).ok_or_else(|| {
            let (first, last) = self.clip.source_range();
            JobError::FrameOutOfRange { number, first, last }
        })?;
        let code = self.codes.as_ref().map_or_else(Vec::new, |c| c.code(i).to_vec());
        Ok(Key::from_clip(&self.clip, i, code))
    }

    fn timed_key(&mut self, r: KeyRef, time: u32) -> Result<TimedKey, JobError> {
        // A posed key is no training frame: paths through the manifold start from its code.
        let training_index = if r.pose == 0 { self.clip.kept_for_number(r.frame) } else { None };
        Ok(TimedKey { key: self.key(r)?, time, training_index })
    }

    /// The keys around a segment at their relative times (only spline paths look beyond it),
    /// and its plan.
    ///
    /// # Errors
    /// A key that cannot be made, a path that cannot be planned (or waits for the model).
    pub fn plan(&mut self, key: &SegmentKey) -> Result<Planned, JobError> {
        let n = key.inbetweens;
        let mut frames = Vec::new();
        let mut times = Vec::new();
        let mut first = 0usize;
        if let Some(b) = key.before {
            frames.push(b);
            times.push(0);
            first = 1;
        }
        let t0 = times.last().map_or(0, |t| t + 1);
        frames.extend([key.from, key.to]);
        times.extend([t0, t0 + n + 1]);
        if let Some(a) = key.after {
            frames.push(a);
            times.push(t0 + n + 2);
        }
        let keys: Vec<TimedKey> = frames.iter().zip(&times).map(|(&f, &t)| self.timed_key(f, t)).collect::<Result<_, _>>()?;
        let mut segs = vec![Segment::new(key.path, key.ease); keys.len() - 1];
        // The via frames, as training frames: only the segment itself passes them.
        let via = key.via.map(|n| self.clip.kept_for_number(n).map(|j| j as u32)).map_err(|number| {
            let (first, last) = self.clip.source_range();
            JobError::FrameOutOfRange { number, first, last }
        })?;
        segs[first] = segs[first].via(via).direct(f64::from(key.directness) / 100.0);
        let opts = key.paths();
        let stale = self.graph.as_ref().is_none_or(|(n, _)| *n != opts.neighbours);
        if let Some(codes) = self.codes.as_ref().filter(|_| stale && path::needs_graph(&keys, &segs)) {
            self.graph = Some((opts.neighbours, codes.graph(opts.neighbours)));
        }
        let mut plans = match path::plan(&keys, &segs, self.graph.as_ref().map(|(_, g)| g), &opts) {
            Err(path::PathError::Untrained { kind, reason, .. }) => return Err(JobError::UntrainedPath { kind, reason }),
            plans => plans?,
        };
        let plan = plans.swap_remove(first);
        // On the PCA's codes alone, what is drawn must read no decoder: the straight line and
        // the footage path do; a spline or manifold path bends off it, by the decoder's field.
        if self.model.is_none() && !matches!(plan.kind, path::PathKind::Linear | path::PathKind::Footage) {
            return Err(JobError::UntrainedPath { kind: plan.kind, reason: plan.reason });
        }
        let (mut a, mut b) = (keys[first].key.clone(), keys[first + 1].key.clone());
        if self.model.is_none() {
            // Planned on the PCA's codes, drawn without any: nothing drawn without a model
            // reads the decoder (k = 0 throughout, as the footage path's nodes: `path::spans`).
            a.code.clear();
            b.code.clear();
        }
        Ok(Planned { a, b, plan })
    }

    /// Computes a segment's in-betweens (keys excluded) at the model's size, by the one entry
    /// point ([`path::segment`]), checking `stop` after each in-between; detail transfer's
    /// blends are kept for λ changes.
    pub fn render(&mut self, key: &SegmentKey, synthesis: &Synthesis, backend: &Backend, stop: &Cancel) -> Result<SegmentResult, JobError> {
        let planned = self.planned(key)?;
        let Planned { a, b, plan } = planned.as_ref();
        let how = self.how(key, synthesis.lambda, backend);
        let d = path::Drawer { model: self.model.as_deref(), res: self.res(), how: &how };
        let mut out = SegmentResult { lambda: synthesis.lambda, ..SegmentResult::default() };
        let mut travels = Vec::new();
        let done = path::segment(&d, (a, b), plan, path::At::Model, &mut |f| {
            out.frames.push(f.pixels.into_vec());
            out.blends.extend(f.blend);
            travels.extend(f.travel);
            !stop.is_cancelled()
        })
        .map_err(drawing_error)?;
        if !done && out.frames.len() < plan.weights.len() {
            return Err(JobError::Cancelled);
        }
        let passes = plan.passes(self.clip.len()).iter().map(|&j| self.clip.numbers[j]).collect();
        out.route = Some(super::types::Route { kind: plan.kind, reason: plan.reason, passes });
        out.travel = mean_travel(&travels);
        out.planned = Some(planned.clone());
        Ok(out)
    }

    /// The plan of segment `key`: the one its computed frames were drawn by, kept with them, or
    /// planned now ([`Session::plan`]).
    ///
    /// # Errors
    /// As [`Session::plan`].
    pub fn planned(&mut self, key: &SegmentKey) -> Result<Arc<Planned>, JobError> {
        match self.cache.get(key).and_then(|r| r.planned.clone()) {
            Some(planned) => Ok(planned),
            None => self.plan(key).map(Arc::new),
        }
    }

    /// How the segment `key` is drawn at λ, on `backend`: its method and the settings its key
    /// holds (the one source of them: the cache key is what is drawn), with this session's clip.
    pub fn how<'a>(&'a self, key: &SegmentKey, lambda: f32, backend: &'a Backend) -> Render<'a> {
        Render {
            method: key.method,
            detail: key.detail_params(lambda).unwrap_or_default(),
            clip: Some(&self.clip),
            backend: Some(backend),
            warp: key.warp.unwrap_or_default(),
        }
    }

    /// Where this session's pictures at the output size come from: its clip's video, frame
    /// size and crop, and (with a model) the footage for footage paths. `shown` maps a source
    /// frame number to the frame it shows ([`Session::shown`]).
    pub fn source<'a>(&'a self, shown: &'a dyn Fn(u32) -> u32) -> path::sized::Source<'a> {
        let clip = self.clip.as_ref();
        path::sized::Source {
            video: &clip.source.path,
            frame: (clip.source.width, clip.source.height),
            crop: &clip.preprocess.crop,
            shown,
            footage: Some(clip),
        }
    }

    /// The source frame that source frame number `n` shows ([`Clip::shown`]).
    pub fn shown(&self, n: u32) -> u32 {
        self.clip.shown(n)
    }
}

/// A segment's λ travel from its frames' ([`crate::synth::blend::travel`]): their mean, `None`
/// for frames drawn without a blend.
pub fn mean_travel(travels: &[f32]) -> Option<f32> {
    (!travels.is_empty()).then(|| travels.iter().sum::<f32>() / travels.len() as f32)
}

/// A drawing failure as the job reports it: what needs a trained model as what waits for the
/// model ([`JobError::Untrained`]), a model or GPU failure as itself (with its fix), the rest
/// as the path's.
pub fn drawing_error(e: path::PathError) -> JobError {
    use crate::inbetween::SynthError;
    use crate::model::ModelError;
    match e {
        path::PathError::Model(ModelError::Untrained(what)) | path::PathError::Synth(SynthError::Model(ModelError::Untrained(what))) => {
            JobError::Untrained(what)
        }
        path::PathError::Model(e) | path::PathError::Synth(SynthError::Model(e)) => e.into(),
        path::PathError::Synth(SynthError::Gpu(e)) => e.into(),
        path::PathError::Synth(e) => JobError::Synth(Arc::new(e)),
        e => e.into(),
    }
}

/// Loads a model and its training clip. Errors name the file that is missing or wrong.
pub fn load(model_path: &Path, source_path: &Path, progress: &mut dyn FnMut(usize, Option<usize>) -> bool) -> Result<Session, LoadError> {
    if !model_path.exists() {
        return Err(LoadError::ModelMissing(model_path.display().to_string()));
    }
    let (model, _) = Model::load(model_path).map_err(|e| LoadError::Model(format!("{}: {e:#}", model_path.display())))?;
    let clip = load_training_clip(&model, source_path, progress)?;
    Ok(Session::new(Arc::new(model), Arc::new(clip)))
}

/// Decodes `source_path` the way `model` was trained and checks every frame's fingerprint
/// ([`crate::keys::load_training_clip`]), with the errors the editor tells apart.
pub fn load_training_clip(
    model: &Model,
    source_path: &Path,
    progress: &mut dyn FnMut(usize, Option<usize>) -> bool,
) -> Result<Clip, LoadError> {
    if !source_path.exists() {
        return Err(LoadError::SourceMissing(source_path.display().to_string()));
    }
    crate::keys::load_training_clip(model, source_path.to_path_buf(), progress).map_err(|e| match e {
        KeyError::Video(crate::video::VideoError::Cancelled) => LoadError::Cancelled,
        KeyError::WrongClip { .. } => LoadError::WrongClip(source_path.display().to_string()),
        e => LoadError::Source(format!("{}: {e:#}", source_path.display())),
    })
}

/// Why a project could not be opened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoadError {
    #[error("the model file {0} is missing: point the project to it, or train a model")]
    ModelMissing(String),
    #[error("the source clip {0} is missing: point the project to it")]
    SourceMissing(String),
    #[error("{0}")]
    Model(String),
    #[error("{0}")]
    Source(String),
    #[error("{0} is not the clip this model was trained on (its frames differ): point the project to the right clip or model")]
    WrongClip(String),
    #[error("cancelled")]
    Cancelled,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::project::{apply, segment_specs, Command, Project};

    /// Segments of `n` in-betweens between two keys.
    fn specs(n: u32) -> Vec<crate::project::segments::SegmentSpec> {
        let mut p = Project::new("clip".into(), "model.chad".into(), crate::video::Preprocess::default(), 12.0);
        for (time, source_frame) in [(0, 0), (n + 1, 1)] {
            apply(&mut p, &Command::AddKey { time, source_frame }, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
        }
        segment_specs(&p)
    }

    /// The plan a segment's frames were drawn by is kept with them and drawn by again (by the
    /// viewer-size pass and an export); a segment not computed is planned afresh.
    #[test]
    fn a_computed_segments_plan_is_drawn_by_again() {
        let res = 32;
        let pixels: Vec<u8> = (0..4 * 3 * res * res).map(|i| (i * 7 % 251) as u8).collect();
        let mut s = Session::untrained(Arc::new(Clip::in_memory(res as u32, pixels, "x")));
        let key = specs(2)[0].key;
        let (first, again) = (s.planned(&key).unwrap_or_else(|e| panic!("{e}")), s.planned(&key).unwrap_or_else(|e| panic!("{e}")));
        assert!(!Arc::ptr_eq(&first, &again), "a segment not computed is planned afresh");
        let r = s.render(&key, &Synthesis::default(), &Backend::Cpu, &Cancel::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.frames.len(), 2);
        s.cache.insert(key, r);
        let kept = s.planned(&key).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.cache[&key].planned.as_ref().is_some_and(|p| Arc::ptr_eq(p, &kept)), "the computed segment's own plan");
    }

    /// Unwanted segments stay (undo's way back) until more than [`KEPT_UNWANTED`] pile up,
    /// then only the wanted ones are kept.
    #[test]
    fn pruning_bounds_the_unwanted_segments() {
        let mut s = Session::untrained(Arc::new(Clip::in_memory(4, vec![0; 3 * 16], "x")));
        let fill = |s: &mut Session, range: std::ops::RangeInclusive<u32>| {
            for n in range {
                s.cache.insert(specs(n)[0].key, SegmentResult::default());
            }
        };
        fill(&mut s, 1..=60);
        let wanted = specs(4);
        s.prune(&wanted);
        assert_eq!(s.cache.len(), 60, "within the bound everything stays");
        fill(&mut s, 61..=70);
        s.prune(&wanted);
        assert_eq!(s.cache.len(), 1, "past the bound only the wanted segment stays");
    }
}
