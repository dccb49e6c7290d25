//! The editor's worker on its own, without a window: an edit recomputes only the segment it
//! touches, and that segment's in-betweens are the straight-line warp interpolation computed
//! independently; a preview is answered while an export runs; training from the worker reports
//! losses, hands over checkpoints as preview models, pauses, resumes, cancels with a checkpoint
//! kept, and resumes from it; before the first checkpoint, a new video's clip alone draws the
//! default in-betweens; a saved project renders its own frames whatever the defaults of
//! the build that opens it.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use chad::inbetween::warp::{FlowMotion, KeyFlow, Motion, Sampling, WarpOptions};
use chad::keys::Key;
use chad::model::Model;
use chad::path::PathKind;
use chad::pixels::Rgba;
use chad::project::{segment_specs, Command, ExportSettings, Project, Synthesis};
use chad::worker::{Cancel, Event, ExportJob, Job, Task, TrainRequest, Worker};

fn worker() -> Worker {
    Worker::spawn(None, false, Arc::new(|| {})).expect("worker")
}

/// Receives events until `done` says so (panics after `secs`).
fn until(w: &Worker, secs: u64, mut done: impl FnMut(&Event) -> bool) -> Vec<Event> {
    let t0 = Instant::now();
    let mut seen = Vec::new();
    loop {
        let left = Duration::from_secs(secs).checked_sub(t0.elapsed()).unwrap_or_else(|| panic!("timed out; events: {seen:?}"));
        let e = w.events.recv_timeout(left).unwrap_or_else(|_| panic!("timed out; events: {seen:?}"));
        let stop = done(&e);
        seen.push(e);
        if stop {
            return seen;
        }
    }
}

/// A tiny network on the fixture that trains for far longer than any test waits.
fn long_tiny_training(checkpoint_every: u64) -> chad::model::train::TrainConfig {
    chad::model::train::TrainConfig {
        z_dim: 6,
        batch: 10,
        start_frames: 10,
        final_epochs: 10_000,
        field_res: 8,
        checkpoint_every,
        ..Default::default()
    }
}

/// A worker with the editor fixture's model and clip open.
fn opened_worker() -> Worker {
    let (frames, model_path) = common::editor_fixture();
    let w = worker();
    w.send(Job::Open { model: model_path.clone(), source: frames.clone(), cancel: Cancel::default() });
    until(&w, 60, |e| matches!(e, Event::Opened { .. }));
    w
}

/// The export of `doc` (its segments and settings, at 12 fps) into `folder` with `settings`.
fn export_job(doc: &Project, folder: &std::path::Path, settings: ExportSettings) -> Job {
    Job::Export(ExportJob {
        specs: segment_specs(doc),
        synthesis: doc.synthesis,
        first: doc.keys[0].key_ref(),
        poses: Vec::new(),
        folder: folder.to_path_buf(),
        settings,
        fps: 12.0,
        cancel: Cancel::default(),
    })
}

fn project(keys: &[(u32, u32)]) -> Project {
    let (frames, model) = common::editor_fixture();
    let mut p = Project::new(frames.clone(), model.clone(), chad::video::Preprocess::default(), 12.0);
    for &(time, source_frame) in keys {
        chad::project::apply(&mut p, &Command::AddKey { time, source_frame }, &Default::default()).expect("key");
    }
    p
}

#[test]
fn an_edit_recomputes_only_the_segment_it_touches() {
    let (frames, model_path) = common::editor_fixture();
    let w = opened_worker();
    let mut doc = project(&[(0, 1), (4, 5), (9, 10)]);
    let specs = segment_specs(&doc);
    w.send(Job::Render { specs: specs.clone(), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
    let mut got = Vec::new();
    until(&w, 60, |e| {
        if let Event::Segment { key, .. } = e {
            got.push(*key);
        }
        got.len() == 2
    });
    got.sort_by_key(|k| k.from);
    assert_eq!(got, vec![specs[0].key, specs[1].key]);
    // Change the last key's frame: only the second segment comes back.
    let id = doc.keys[2].id;
    chad::project::apply(&mut doc, &Command::SetKeySource { id, source_frame: 8 }, &Default::default()).expect("edit");
    let edited = segment_specs(&doc);
    w.send(Job::Render { specs: edited.clone(), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
    let events = until(&w, 60, |e| matches!(e, Event::Segment { .. }));
    let Some(Event::Segment { key, frames: shown, .. }) = events.last() else { unreachable!() };
    assert_eq!(*key, edited[1].key);
    std::thread::sleep(Duration::from_millis(400));
    assert!(w.events.try_recv().is_err(), "the untouched segment was recomputed");
    // The in-betweens are the straight-line warp interpolation of the two keys.
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::worker::session::load_training_clip(&model, frames, &mut |_, _| true).expect("clip");
    let key = |n: u32| {
        let i = model.meta.kept_for_number(n).expect("frame");
        Key::from_clip(&clip, i, model.code(i).to_vec())
    };
    let ts: Vec<f32> = (1..=4).map(|j| j as f32 / 5.0).collect();
    let want = chad::inbetween::warp::interpolate(&model, &key(5), &key(8), &ts).expect("interpolate");
    assert_eq!(shown.len(), 4);
    for (got, want) in shown.iter().zip(&want) {
        let want = Rgba::from_planar(want, 128);
        let diff = got.pixels.iter().zip(&want.pixels).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
        assert!(diff <= 1, "in-between differs from the reference by {diff}");
    }
}

/// The in-betweens of every segment of `doc`, as the editor's worker draws them (CPU).
fn rendered(doc: &Project) -> Vec<Vec<f32>> {
    let (frames, model_path) = common::editor_fixture();
    let mut session = chad::worker::session::load(model_path, frames, &mut |_, _| true).expect("session");
    let cpu = chad::gpu::Backend::Cpu;
    let each = |s: &chad::project::SegmentSpec| session.render(&s.key, &doc.synthesis, &cpu, &Cancel::default()).expect("render").frames;
    segment_specs(doc).iter().flat_map(each).collect()
}

/// Settings that differ from today's defaults in every warp option, as the defaults of an
/// earlier build might have.
fn other_defaults() -> Synthesis {
    let motion = Motion::Flow(FlowMotion { key_flow: KeyFlow::Fine, splat: false, fallback: false, tangents: false });
    let warp = WarpOptions { motion, sampling: Sampling::Bicubic, keep_texture: false, refiner: false };
    Synthesis { path: PathKind::Linear, warp, ..Synthesis::default() }
}

/// A saved project renders what it rendered when it was saved, whatever the defaults of the
/// build that opens it. Saved with settings other than today's defaults (the defaults of the
/// build that saved it, say), it opens with those settings and the same pixels, which are not
/// today's defaults' pixels. And a file of a build whose defaults were other than today's
/// (commit 29db0f6: no footage tangents yet, so its files have no `tangents` field) renders
/// without tangents, as that build did, not with today's default tangents.
#[test]
fn a_saved_project_renders_its_own_frames_whatever_the_defaults() {
    let dir = tempfile::tempdir().expect("dir");
    let path = dir.path().join("p.chad");
    let mut doc = project(&[(0, 1), (6, 7)]);
    doc.synthesis = other_defaults();
    let saved = rendered(&doc);
    doc.save(&path).expect("save");
    let opened = Project::load(&path).expect("load");
    assert_eq!(opened.synthesis, other_defaults());
    assert_eq!(rendered(&opened), saved);
    let today = Project { synthesis: Synthesis::default(), ..opened };
    assert_ne!(rendered(&today), saved, "the settings made no difference: the test shows nothing");

    let mut old: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("json");
    if let Some(fields) = old.as_object_mut() {
        fields.remove("settings_version");
    }
    old["synthesis"]["warp"] = serde_json::json!({
        "motion": "flow", "refine": true, "trusted": false, "sampling": "bspline", "visibility": false, "pixel_trust": false,
        "refiner": true, "keep_texture": true, "splat": true, "fallback": true, "key_flow": "fast"
    });
    std::fs::write(&path, old.to_string()).expect("write");
    let opened = Project::load(&path).expect("load the old file");
    let then = WarpOptions { motion: Motion::Flow(FlowMotion { tangents: false, ..FlowMotion::default() }), ..WarpOptions::default() };
    assert_eq!(opened.synthesis.warp, then);
    let as_then = Project { synthesis: Synthesis { warp: then, ..opened.synthesis }, ..opened.clone() };
    let with_tangents = Project { synthesis: Synthesis { warp: WarpOptions::default(), ..opened.synthesis }, ..opened.clone() };
    let frames = rendered(&opened);
    assert_eq!(frames, rendered(&as_then));
    assert_ne!(frames, rendered(&with_tangents), "today's default tangents changed nothing: the test shows nothing");
}

#[test]
fn a_preview_is_answered_while_an_export_runs() {
    let w = opened_worker();
    // Eleven segments of 24 in-betweens: the export renders one at a time.
    let keys: Vec<(u32, u32)> = (0..12).map(|i| (i * 25, [1, 10, 3, 8, 5][i as usize % 5])).collect();
    let doc = project(&keys);
    let dir = tempfile::tempdir().expect("dir");
    w.send(export_job(&doc, &dir.path().join("out"), ExportSettings::default()));
    // Once its first segment is in, ask for a preview of another.
    until(&w, 120, |e| matches!(e, Event::Progress { task: Task::Export, done, .. } if *done > 1));
    let preview = project(&[(0, 2), (5, 9)]);
    let specs = segment_specs(&preview);
    w.send(Job::Render { specs: specs.clone(), synthesis: preview.synthesis, focus: 0, poses: Vec::new(), view: None });
    let events = until(&w, 300, |e| matches!(e, Event::Exported { .. } | Event::ExportFailed(_) | Event::Cancelled(_)));
    let shown = events.iter().position(|e| matches!(e, Event::Segment { key, .. } if *key == specs[0].key));
    let shown = shown.unwrap_or_else(|| panic!("the preview waited for the whole export: {events:?}"));
    let export_went_on =
        events[shown..].iter().any(|e| matches!(e, Event::Progress { task: Task::Export, message, .. } if message == "rendering"));
    assert!(export_went_on, "the preview came only after the export's last segment");
    match events.last() {
        Some(Event::Exported { files }) => assert_eq!(files.len(), 1 + 11 * 25),
        other => panic!("the export did not finish: {other:?}"),
    }
    assert_eq!(common::pngs(&dir.path().join("out")).len(), 1 + 11 * 25);
}

/// A new video shows in-betweens before its model exists: once the training run has decoded
/// the clip, the default warp on the straight line is drawn from the keys alone, the same
/// pixels a trained model's session draws (the flow motion on a straight line decodes
/// nothing); what needs the model (the generator, a path through Z) says it waits for it, as a
/// waiting error, not a failure of its own.
#[test]
fn a_new_video_draws_what_needs_no_model_before_the_first_checkpoint() {
    let (frames, _) = common::editor_fixture();
    let dir = tempfile::tempdir().expect("dir");
    // No checkpoint comes while the test runs.
    let config = long_tiny_training(1_000_000);
    let preprocess = chad::video::Preprocess::default();
    let out = dir.path().join("new.model.chad");
    let w = worker();
    w.send(Job::Train(TrainRequest { video: frames.clone(), preprocess, out, resume: false, config, gan: None }));
    let events = until(&w, 60, |e| matches!(e, Event::Opened { .. }));
    assert!(matches!(events.last(), Some(Event::Opened { model: None, .. })), "the clip comes first, without a model");
    let mut doc = project(&[(0, 1), (4, 5), (9, 10)]);
    let specs = segment_specs(&doc);
    w.send(Job::Render { specs: specs.clone(), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
    let mut shown = std::collections::HashMap::new();
    until(&w, 60, |e| {
        match e {
            Event::Segment { key, frames, route, .. } => {
                assert_eq!(route.as_ref().map(|r| r.kind), Some(PathKind::Linear));
                shown.insert(*key, frames.clone());
            }
            Event::Opened { model: Some(_), .. } => panic!("a checkpoint came: the test would not show the clip alone"),
            Event::RenderFailed { error, .. } => panic!("the default warp needs no model: {error}"),
            _ => {}
        }
        shown.len() == 2
    });
    let want = rendered(&doc);
    let got: Vec<&Rgba> = specs.iter().flat_map(|s| shown[&s.key].iter()).collect();
    assert_eq!(got.len(), want.len());
    for (got, want) in got.iter().zip(&want) {
        assert_eq!(got.pixels, Rgba::from_planar(want, 128).pixels, "drawn without the model, the frames differ from the trained model's");
    }
    // The generator and a path through Z wait for the model.
    for (method, path) in [(chad::inbetween::Method::Gan, PathKind::Linear), (chad::inbetween::Method::Warp, PathKind::Manifold)] {
        doc.synthesis = Synthesis { method, path, ..doc.synthesis };
        w.send(Job::Render { specs: segment_specs(&doc), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
        let this = |k: &chad::project::segments::SegmentKey| k.method == method && k.path == path;
        let events = until(&w, 60, |e| matches!(e, Event::RenderFailed { key, .. } | Event::Segment { key, .. } if this(key)));
        match events.last() {
            Some(Event::RenderFailed { error: chad::worker::JobError::Untrained(what), .. }) if method != chad::inbetween::Method::Warp => {
                assert!(what.contains("generator"), "{what}");
            }
            Some(Event::RenderFailed { error: e @ chad::worker::JobError::UntrainedPath { kind: PathKind::Manifold, .. }, .. }) => {
                assert!(e.to_string().contains("waits for the model"), "{e}");
            }
            other => panic!("{method:?} on a {path:?} path before the model: {other:?}"),
        }
    }
    // A posed key is solved on the manifold: its segments wait, and the worker does not try
    // (and fail) to solve it over and over.
    doc.synthesis = Synthesis::default();
    let id = doc.keys[1].id;
    let handles = vec![chad::pose::Handle::drag([40.0, 50.0], [44.0, 52.0])];
    chad::project::apply(&mut doc, &Command::SetPose { id, handles, gesture: None }, &Default::default()).expect("pose");
    let posed = doc.keys[1].key_ref();
    let poses = chad::project::pose_table(&doc);
    w.send(Job::Render { specs: segment_specs(&doc), synthesis: doc.synthesis, focus: 0, poses, view: None });
    let events = until(&w, 60, |e| matches!(e, Event::RenderFailed { key, .. } if key.to == posed || key.from == posed));
    match events.last() {
        Some(Event::RenderFailed { error: chad::worker::JobError::Untrained(what), .. }) => assert!(what.contains("pose"), "{what}"),
        other => panic!("a posed key before the model: {other:?}"),
    }
    std::thread::sleep(Duration::from_millis(300));
    let later: Vec<Event> = w.events.try_iter().collect();
    assert!(
        !events.iter().chain(&later).any(|e| matches!(e, Event::PoseFailed { .. })),
        "the worker tried to solve a pose without a model"
    );
    w.train_control.cancel();
    until(&w, 60, |e| matches!(e, Event::Cancelled(Task::Train)));
}

/// Far keys need no decoder: seconds into a new video's training (its PCA fitted, no
/// checkpoint yet), a footage path is planned on the codes and drawn between the real frames
/// it passes. Each cross-faded in-between is checked to be a mix of two consecutive frames of
/// the route (keys and passes), found by least squares.
#[test]
fn far_keys_are_drawn_from_the_footage_before_the_decoder_has_a_checkpoint() {
    let dir = tempfile::tempdir().expect("dir");
    // A blob that moves a little each frame, so that the path from the first frame to the last
    // passes frames between them.
    let frames = &common::blob_folder(dir.path(), 128, 10, (40.0, 50.0), (1.5, 1.0)).expect("frames");
    let out = dir.path().join("new.model.chad");
    let w = worker();
    let request = TrainRequest {
        video: frames.clone(),
        preprocess: chad::video::Preprocess::default(),
        out,
        resume: false,
        config: long_tiny_training(1_000_000),
        gan: None,
    };
    w.send(Job::Train(request));
    until(&w, 60, |e| matches!(e, Event::Opened { model: None, .. }));
    let mut doc = project(&[(0, 1), (12, 10)]);
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    for method in [chad::inbetween::Method::Crossfade, chad::inbetween::Method::Warp] {
        doc.synthesis = Synthesis { method, path: PathKind::Footage, ..doc.synthesis };
        w.send(Job::Render { specs: segment_specs(&doc), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
        // The segment may first say it waits (the PCA not fitted yet); it is drawn once fitted.
        let events = until(&w, 60, |e| match e {
            Event::Opened { model: Some(_), .. } => panic!("a checkpoint came: the test would not show the codes alone"),
            Event::Segment { key, .. } => key.method == method,
            _ => false,
        });
        let Some(Event::Segment { frames: shown, route, .. }) = events.last() else { unreachable!() };
        let route = route.as_ref().expect("route");
        assert_eq!(route.kind, PathKind::Footage, "{method:?}");
        assert!(!route.passes.is_empty() && route.passes.iter().all(|n| (2..=9).contains(n)), "passes {:?}", route.passes);
        assert_eq!(shown.len(), 11);
        if method != chad::inbetween::Method::Crossfade {
            continue;
        }
        let rgb = |n: u32| -> Vec<f32> {
            clip.frame(clip.kept_for_number(n).expect("a frame of the clip")).iter().map(|&v| f32::from(v) / 255.0).collect()
        };
        let stops: Vec<Vec<f32>> = std::iter::once(1).chain(route.passes.iter().copied()).chain([10]).map(rgb).collect();
        for (i, f) in shown.iter().enumerate() {
            let got: Vec<f32> = f.pixels.chunks_exact(4).flat_map(|p| p[..3].iter().map(|&v| f32::from(v) / 255.0)).collect();
            // The best mix (1 − s)·u + s·v of two consecutive stops, s in [0, 1].
            let fit = |u: &[f32], v: &[f32]| {
                let (mut num, mut den) = (0.0f64, 0.0f64);
                for ((&g, &a), &b) in got.iter().zip(u).zip(v) {
                    num += f64::from((g - a) * (b - a));
                    den += f64::from((b - a) * (b - a));
                }
                let s = if den > 0.0 { (num / den).clamp(0.0, 1.0) as f32 } else { 0.0 };
                got.iter().zip(u).zip(v).map(|((&g, &a), &b)| (g - ((1.0 - s) * a + s * b)).abs()).fold(0.0f32, f32::max)
            };
            let best = stops.windows(2).map(|p| fit(&p[0], &p[1])).fold(f32::INFINITY, f32::min);
            assert!(best <= 1.5 / 255.0, "in-between {i} is no mix of two consecutive frames of the route (off by {best})");
        }
    }
    w.train_control.cancel();
    until(&w, 60, |e| matches!(e, Event::Cancelled(Task::Train)));
}

/// Training on the clip of the open project's own model (a resumed run, the training bench)
/// keeps that model: the decoded clip is no news to it, so nothing waits for a model.
#[test]
fn training_on_the_open_models_own_clip_keeps_the_model() {
    let (frames, _) = common::editor_fixture();
    let w = opened_worker();
    let dir = tempfile::tempdir().expect("dir");
    let config = long_tiny_training(1_000_000);
    let preprocess = chad::video::Preprocess::default();
    let out = dir.path().join("again.model.chad");
    w.send(Job::Train(TrainRequest { video: frames.clone(), preprocess, out, resume: false, config, gan: None }));
    let mut steps = 0;
    let events = until(&w, 60, |e| {
        steps += usize::from(matches!(e, Event::TrainLoss { .. }));
        steps == 3
    });
    assert!(!events.iter().any(|e| matches!(e, Event::Opened { model: None, .. })), "the model was dropped for its own clip: {events:?}");
    w.train_control.cancel();
    until(&w, 60, |e| matches!(e, Event::Cancelled(Task::Train)));
}

#[test]
fn training_reports_previews_pauses_cancels_and_resumes() {
    let (frames, _) = common::editor_fixture();
    let dir = tempfile::tempdir().expect("dir");
    let out = dir.path().join("t.model.chad");
    let config = long_tiny_training(2);
    let request = TrainRequest {
        video: frames.clone(),
        preprocess: chad::video::Preprocess::default(),
        out: out.clone(),
        resume: false,
        config,
        gan: None,
    };
    let w = worker();
    w.send(Job::Train(request.clone()));
    let mut last_step = 0;
    until(&w, 120, |e| {
        if let Event::TrainLoss { step, loss, generator: false, .. } = e {
            assert!(loss.is_finite() && *step > last_step, "steps must increase");
            last_step = *step;
        }
        matches!(e, Event::Opened { model: Some(_), from_checkpoint: true, .. })
    });
    // Paused: no step for a while; resumed: steps again.
    // (The step in flight when pausing still reports; give it time to finish.)
    w.train_control.pause(true);
    std::thread::sleep(Duration::from_millis(1500));
    while w.events.try_recv().is_ok() {}
    std::thread::sleep(Duration::from_millis(1000));
    assert!(!w.events.try_iter().any(|e| matches!(e, Event::TrainLoss { .. })), "training went on while paused");
    w.train_control.pause(false);
    until(&w, 60, |e| matches!(e, Event::TrainLoss { .. }));
    w.train_control.cancel();
    until(&w, 60, |e| matches!(e, Event::Cancelled(Task::Train)));
    let ckpt = chad::model::train::checkpoint_path(&out);
    assert!(ckpt.exists() && !out.exists(), "cancel keeps the checkpoint and writes no model");
    let (saved, _) = Model::load(&ckpt).expect("checkpoint");
    let saved_step = saved.meta.training["step"].as_u64().expect("step");
    // Training again with resume picks up after the checkpoint's step, with the settings the
    // checkpoint was made with even where the request's differ (the editor asks with its
    // defaults, which a newer build may have changed: resuming the CLI's way would refuse).
    let other = chad::model::train::TrainConfig { lr_floor: 0.5, final_epochs: 9_000, ..request.config.clone() };
    w.send(Job::Train(TrainRequest { resume: true, config: other, ..request }));
    let events = until(&w, 60, |e| matches!(e, Event::TrainLoss { .. }));
    let Some(Event::TrainLoss { step, .. }) = events.last() else { unreachable!() };
    assert_eq!(*step, saved_step + 1);
    w.train_control.cancel();
    until(&w, 60, |e| matches!(e, Event::Cancelled(Task::Train)));
}

#[test]
fn a_model_from_another_clip_or_a_missing_file_is_refused_by_name() {
    let (_, model_path) = common::editor_fixture();
    let dir = tempfile::tempdir().expect("dir");
    // Same size and count, another motion: every fingerprint differs.
    let other = common::blob_folder(dir.path(), 128, 10, (60.0, 40.0), (-3.0, 2.0)).expect("frames");
    let w = worker();
    w.send(Job::Open { model: model_path.clone(), source: other.clone(), cancel: Cancel::default() });
    let events = until(&w, 60, |e| matches!(e, Event::OpenFailed(_) | Event::Opened { .. }));
    match events.last() {
        Some(Event::OpenFailed(e @ chad::worker::LoadError::WrongClip(_))) => assert!(e.to_string().contains("frames")),
        other => panic!("expected WrongClip, got {other:?}"),
    }
    w.send(Job::Open { model: dir.path().join("gone.chad"), source: other, cancel: Cancel::default() });
    let events = until(&w, 60, |e| matches!(e, Event::OpenFailed(_) | Event::Opened { .. }));
    assert!(matches!(events.last(), Some(Event::OpenFailed(chad::worker::LoadError::ModelMissing(p))) if p.ends_with("gone.chad")));
}

#[test]
fn dropping_the_worker_during_a_long_render_returns_promptly() {
    let w = opened_worker();
    // One segment of 2000 in-betweens: tens of seconds of work.
    let doc = project(&[(0, 1), (2001, 10)]);
    w.send(Job::Render { specs: segment_specs(&doc), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
    until(&w, 60, |e| matches!(e, Event::Progress { task: Task::Render, .. }));
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    drop(w);
    let took = t0.elapsed();
    println!("worker dropped during a render: {took:?}");
    assert!(took < chad::worker::SHUTDOWN_WAIT + Duration::from_millis(400), "closing waited {took:?} for the render");
}

#[test]
fn dropping_the_worker_during_training_stops_it_promptly_and_keeps_a_checkpoint() {
    let (frames, _) = common::editor_fixture();
    let dir = tempfile::tempdir().expect("dir");
    let out = dir.path().join("t.model.chad");
    let config = chad::model::train::TrainConfig { distill: 0.0, ..long_tiny_training(1000) };
    let w = worker();
    w.send(Job::Train(TrainRequest {
        video: frames.clone(),
        preprocess: chad::video::Preprocess::default(),
        out: out.clone(),
        resume: false,
        config,
        gan: None,
    }));
    until(&w, 120, |e| matches!(e, Event::TrainLoss { step: 5, .. }));
    let t0 = Instant::now();
    drop(w);
    let took = t0.elapsed();
    println!("worker dropped during training: {took:?}");
    assert!(took < chad::worker::SHUTDOWN_WAIT + Duration::from_millis(400), "closing waited {took:?} for training");
    // The training thread saves its checkpoint as it stops (a step is milliseconds here).
    let ckpt = chad::model::train::checkpoint_path(&out);
    let t1 = Instant::now();
    while !ckpt.exists() && t1.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(ckpt.exists(), "no checkpoint after the close");
    assert!(!out.exists(), "a cancelled training wrote a model");
}

/// A segment says what drew it: near keys under `auto` take the straight line, and a
/// footage path names the source frames it passes, each a frame of the clip other than the keys.
#[test]
fn a_segment_says_which_path_drew_it_and_the_frames_it_passes() {
    use chad::path::{PathKind, Reason};
    let w = opened_worker();
    let mut doc = project(&[(0, 1), (12, 10)]);
    let route_of = |w: &Worker, doc: &Project| {
        w.send(Job::Render { specs: segment_specs(doc), synthesis: doc.synthesis, focus: 0, poses: Vec::new(), view: None });
        let events = until(w, 60, |e| matches!(e, Event::Segment { .. }));
        let Some(Event::Segment { route, frames, .. }) = events.last() else { unreachable!() };
        assert_eq!(frames.len(), 11);
        route.clone().expect("a computed segment has its route")
    };
    let near = route_of(&w, &doc);
    assert_eq!((near.kind, near.reason), (PathKind::Linear, Reason::Near));
    assert!(near.passes.is_empty());
    doc.synthesis.path = PathKind::Footage;
    doc.synthesis.method = chad::inbetween::Method::Crossfade;
    let far = route_of(&w, &doc);
    assert_eq!((far.kind, far.reason), (PathKind::Footage, Reason::Chosen));
    // The frames are those of the graph's path planned here from the model alone.
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::worker::session::load_training_clip(&model, frames, &mut |_, _| true).expect("clip");
    let key =
        |i: usize, time: u32| chad::path::TimedKey { key: Key::from_clip(&clip, i, model.code(i).to_vec()), time, training_index: Some(i) };
    let graph = chad::path::model_graph(&model, chad::path::DEFAULT_NEIGHBOURS);
    let seg = [chad::path::Segment::new(PathKind::Footage, chad::path::Ease::Linear)];
    let plans = chad::path::plan(&[key(0, 0), key(9, 12)], &seg, Some(&graph), &chad::path::ManifoldOptions::default()).expect("plan");
    let want: Vec<u32> = plans[0].passes(clip.len()).iter().map(|&j| clip.numbers[j]).collect();
    assert_eq!(far.passes, want);
    assert!(far.passes.iter().all(|n| (2..=9).contains(n)), "passes {:?}", far.passes);
}

/// Training from the editor on a video cut short is refused with both counts, nothing written;
/// the probe of the new-model dialog already says it is cut short.
#[test]
fn training_on_a_truncated_video_is_refused_naming_both_counts() {
    let dir = tempfile::tempdir().expect("dir");
    let bytes =
        std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/testsrc_bframes.mp4")).expect("fixture");
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() - 150]).expect("write");
    let truncation = chad::video::survey_source(&cut).expect("opens").truncation.expect("cut short");
    let w = worker();
    w.send(Job::Probe { path: cut.clone() });
    let events = until(&w, 60, |e| matches!(e, Event::Probed { .. } | Event::ProbeFailed { .. }));
    assert!(matches!(events.last(), Some(Event::Probed { truncation: Some(t), .. }) if *t == truncation), "{events:?}");
    let out = dir.path().join("cut.model.chad");
    w.send(Job::Train(TrainRequest {
        video: cut,
        preprocess: chad::video::Preprocess::default(),
        out: out.clone(),
        resume: false,
        config: long_tiny_training(1000),
        gan: None,
    }));
    let events = until(&w, 60, |e| matches!(e, Event::TrainFailed(_) | Event::TrainFinished { .. }));
    let Some(Event::TrainFailed(e)) = events.last() else { panic!("expected a refusal: {events:?}") };
    let msg = e.to_string();
    let counts = format!("truncated: {} of 12 frames are readable", truncation.readable);
    assert!(msg.contains(&counts) && msg.matches("cut.mp4").count() == 1, "{msg}");
    assert!(!out.exists() && !chad::model::train::checkpoint_path(&out).exists());
}

/// A worker holding a 3:2 folder of eight 192×128 frames (a block moving right), cropped whole
/// and decoded at 128² (no model), and a project with keys on frames 0 and 6 five frames
/// apart; the source frames too.
fn wide_clip(dir: &std::path::Path) -> (Worker, Project, Vec<image::RgbImage>) {
    let frames = dir.join("wide");
    std::fs::create_dir_all(&frames).expect("folder");
    let (w, h) = (192u32, 128u32);
    let source: Vec<image::RgbImage> = (0..8)
        .map(|i| {
            image::RgbImage::from_fn(w, h, |x, y| {
                let inside = (x as i64 - 60 - 6 * i).abs() < 20 && (y as i64 - 64).abs() < 24;
                if inside {
                    image::Rgb([(200 + x % 7 * 5) as u8, 60, (y % 5 * 30) as u8])
                } else {
                    image::Rgb([30, (x / 3) as u8, 90])
                }
            })
        })
        .collect();
    for (i, img) in source.iter().enumerate() {
        img.save(frames.join(format!("frame_{i:04}.png"))).expect("frame");
    }
    let pre = chad::video::Preprocess { crop: chad::video::Crop::Rect { x: 0, y: 0, w, h }, ..chad::video::Preprocess::default() };
    let clip = chad::video::load_clip(&frames, &pre, true, &mut |_, _| true).expect("clip");
    assert_eq!((clip.res, clip.crop_size()), (128, (w, h)));
    let wk = worker();
    wk.send(Job::Decoded { clip: Arc::new(clip) });
    until(&wk, 60, |e| matches!(e, Event::Opened { .. }));
    let mut doc = Project::new(frames, dir.join("none.chad"), pre, 12.0);
    for (time, source_frame) in [(0, 0), (5, 6)] {
        chad::project::apply(&mut doc, &Command::AddKey { time, source_frame }, &Default::default()).expect("key");
    }
    (wk, doc, source)
}

/// An export at the source's size: a 3:2 folder of frames cropped whole (the model sees it at
/// 128²) exports every frame at the crop's own 192×128, its keys the source's own pixels (not
/// the model's square scaled back), at a custom size of that shape at that size, at the
/// model's size as 128² squares; a method drawn at the model's size only is refused at the
/// source's size before any file is written.
#[test]
fn an_export_is_written_at_the_footages_own_size_and_shape() {
    let dir = tempfile::tempdir().expect("dir");
    let (wk, doc, source) = wide_clip(dir.path());
    let (w, h) = (192u32, 128u32);
    let export = |size, synthesis: Synthesis, out: &str| {
        let folder = dir.path().join(out);
        let settings = ExportSettings { size, ..ExportSettings::default() };
        wk.send(export_job(&Project { synthesis, ..doc.clone() }, &folder, settings));
        let events = until(&wk, 120, |e| matches!(e, Event::Exported { .. } | Event::ExportFailed(_) | Event::Cancelled(_)));
        (events.last().cloned(), folder)
    };
    use chad::path::sized::OutputSize;
    let dims = |folder: &std::path::Path| -> Vec<(u32, u32)> {
        common::pngs(folder).iter().map(|p| image::image_dimensions(folder.join(p)).expect("png")).collect()
    };
    let (done, folder) = export(OutputSize::Source, doc.synthesis, "source");
    assert!(matches!(done, Some(Event::Exported { ref files }) if files.len() == 6), "{done:?}");
    assert_eq!(dims(&folder), vec![(w, h); 6]);
    let pngs = common::pngs(&folder);
    for (png, key) in [(&pngs[0], &source[0]), (&pngs[5], &source[6])] {
        assert_eq!(&image::open(folder.join(png)).expect("png").to_rgb8(), key, "a key is the source's own frame");
    }
    let (done, folder) = export(OutputSize::Size(96, 64), doc.synthesis, "half");
    assert!(matches!(done, Some(Event::Exported { .. })), "{done:?}");
    assert_eq!(dims(&folder), vec![(96, 64); 6]);
    let (done, folder) = export(OutputSize::Model, doc.synthesis, "model");
    assert!(matches!(done, Some(Event::Exported { .. })), "{done:?}");
    assert_eq!(dims(&folder), vec![(128, 128); 6]);
    let crossfade = Synthesis { method: chad::inbetween::Method::Crossfade, ..doc.synthesis };
    let (done, folder) = export(OutputSize::Source, crossfade, "refused");
    let why = match done {
        Some(Event::ExportFailed(e)) => e.to_string(),
        other => panic!("a cross-fade at the source's size was not refused: {other:?}"),
    };
    assert!(why.contains("model's size only") && why.contains("choose “Size: model”"), "{why}");
    assert!(!folder.exists() || common::pngs(&folder).is_empty());
}

/// The viewer's size: once a segment is on screen at the model's size, a render request with
/// the viewer's size on screen draws it again there (the keys cut from the source at that
/// size, sent too), the same frames an export at that size writes.
#[test]
fn the_viewer_gets_the_inbetweens_at_its_own_size() {
    let dir = tempfile::tempdir().expect("dir");
    let (wk, doc, _) = wide_clip(dir.path());
    let specs = segment_specs(&doc);
    wk.send(Job::Render { specs, synthesis: doc.synthesis, focus: 2, poses: Vec::new(), view: Some((96, 64)) });
    let events = until(&wk, 120, |e| matches!(e, Event::Segment { frames, .. } if frames.first().is_some_and(|f| f.width == 96)));
    let first = events.iter().position(|e| matches!(e, Event::Segment { .. }));
    assert!(
        matches!(first.map(|i| &events[i]), Some(Event::Segment { frames, .. }) if frames[0].width == 128),
        "the model's size comes first"
    );
    let keys = events.iter().find_map(|e| if let Event::ViewKeys { size, keys } = e { Some((*size, keys.clone())) } else { None });
    let (size, keys) = keys.unwrap_or_else(|| panic!("no keys at the viewer's size: {events:?}"));
    assert_eq!((size, keys.len()), ((96, 64), 2));
    let Some(Event::Segment { frames, .. }) = events.last() else { panic!("no segment") };
    assert_eq!((frames.len(), frames[0].width, frames[0].height), (4, 96, 64));
    // The export at that size writes the same in-betweens.
    let folder = dir.path().join("half");
    let settings = ExportSettings { size: chad::path::sized::OutputSize::Size(96, 64), ..ExportSettings::default() };
    wk.send(export_job(&doc, &folder, settings));
    until(&wk, 120, |e| matches!(e, Event::Exported { .. }));
    let pngs = common::pngs(&folder);
    for (i, frame) in frames.iter().enumerate() {
        let png = image::open(folder.join(&pngs[i + 1])).expect("png").to_rgba8();
        assert!(png.as_raw() == &frame.pixels, "in-between {i} differs from the export's");
    }
}

/// Closing mid-export (the worker dropped while it renders) leaves no file behind, and an
/// earlier export of the same names in that folder stays whole.
#[test]
fn closing_mid_export_leaves_the_folder_as_it_was() {
    let w = opened_worker();
    let keys: Vec<(u32, u32)> = (0..12).map(|i| (i * 25, [1, 10, 3, 8, 5][i as usize % 5])).collect();
    let doc = project(&keys);
    let dir = tempfile::tempdir().expect("dir");
    let folder = dir.path().join("out");
    std::fs::create_dir_all(&folder).expect("folder");
    std::fs::write(folder.join("frame_0001.png"), b"earlier").expect("earlier");
    w.send(export_job(&doc, &folder, ExportSettings::default()));
    until(&w, 120, |e| matches!(e, Event::Progress { task: Task::Export, done, .. } if *done > 30));
    drop(w);
    let left: Vec<String> =
        std::fs::read_dir(&folder).expect("folder").filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(left, vec!["frame_0001.png".to_string()], "files left behind");
    assert_eq!(std::fs::read(folder.join("frame_0001.png")).expect("earlier"), b"earlier");
}

/// A posed key exports at another size than the model's: its picture is the source frame cut at
/// that size, warped by the pose's field resampled to that size (`pose::posed_frame_sized`),
/// and the segment into it is drawn there too.
#[test]
fn a_posed_key_exports_at_the_output_size() {
    use chad::path::sized::OutputSize;
    let (frames, model_path) = common::editor_fixture();
    let w = opened_worker();
    let plain = project(&[(0, 1), (4, 5)]);
    let mut doc = plain.clone();
    let handles = vec![chad::pose::Handle::drag([40.0, 50.0], [44.0, 52.0])];
    let id = doc.keys[1].id;
    chad::project::apply(&mut doc, &Command::SetPose { id, handles: handles.clone(), gesture: None }, &Default::default()).expect("pose");
    let dir = tempfile::tempdir().expect("dir");
    let settings = ExportSettings { size: OutputSize::Size(64, 64), ..ExportSettings::default() };
    let export = |doc: &Project, name: &str| {
        let folder = dir.path().join(name);
        let Job::Export(mut job) = export_job(doc, &folder, settings.clone()) else { unreachable!() };
        job.poses = chad::project::pose_table(doc);
        w.send(Job::Export(job));
        let events = until(&w, 120, |e| matches!(e, Event::Exported { .. } | Event::ExportFailed(_)));
        assert!(matches!(events.last(), Some(Event::Exported { files }) if files.len() == 5), "{name}: {:?}", events.last());
        let pngs = common::pngs(&folder);
        pngs.iter().map(|p| image::open(folder.join(p)).expect("png").to_rgb8()).collect::<Vec<_>>()
    };
    let unposed = export(&plain, "plain");
    let posed = export(&doc, "posed");
    assert!(posed.iter().all(|f| f.dimensions() == (64, 64)));
    // The library's pose of that key, drawn on the source frame at 64² (what the unposed export
    // wrote as its last key).
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::worker::session::load_training_clip(&model, frames, &mut |_, _| true).expect("clip");
    let i = model.meta.kept_for_number(5).expect("frame 5");
    let reference = Key::from_clip(&clip, i, model.code(i).to_vec());
    let poser = chad::pose::Poser::new(&model).expect("poser");
    let (_, solution) = chad::keys::posed(&poser, &reference, &handles, &chad::pose::SolveParams::default()).expect("solve");
    let want = chad::pose::posed_frame_sized(&model, unposed[4].as_raw(), (64, 64), &reference.code, &solution.code).expect("posed");
    assert_eq!(posed[4].as_raw(), &want, "the posed key at 64² is the pose's field on the source's frame at 64²");
    assert_ne!(posed[4], unposed[4], "the key is posed");
    assert_eq!(posed[0], unposed[0], "the first key is a plain frame");
    assert!((1..4).any(|j| posed[j] != unposed[j]), "the in-betweens run into the posed key");
}
