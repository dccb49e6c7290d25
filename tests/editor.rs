//! The editor driven through egui_kittest (wgpu renderer; lavapipe in CI): keyframes added
//! with the button and with K, dragged to a new time, undo/redo restoring the document exactly;
//! the λ slider re-blending the visible frame to what a one-shot blend at the new λ gives
//! (CPU and GPU backends); export writing exactly the expected files; a missing model reported
//! with a way to fix it; the inspector showing the chosen motion's own controls only; and a
//! snapshot of the main window; a clip of two takes scrubbed take to take, its frames named and
//! typed by take (`2:3`).

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]
// Helpers of the tests: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

mod common;
/// The window at its minimum size and its other rough edges.
#[path = "editor/layout.rs"]
mod layout;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use chad::editor::{EditorApp, EditorOptions};
use chad::inbetween::warp::{ManifoldMotion, Motion, MotionKind};
use chad::inbetween::{synthesize, DetailParams, Method, Render, Span, StageTimes, Structure};
use chad::keys::Key;
use chad::model::Model;
use chad::project::{Command, ExportSettings, Project, Synthesis};
use chad::video::Preprocess;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;

fn fixture() -> &'static (PathBuf, PathBuf) {
    common::editor_fixture()
}

/// A project with keys at times 0 and 8 showing source frames 1 and 10.
fn project() -> Project {
    let (frames, model) = fixture();
    let mut p = Project::new(frames.clone(), model.clone(), Preprocess::default(), 12.0);
    let b = chad::project::command::Bounds::default();
    chad::project::apply(&mut p, &Command::AddKey { time: 0, source_frame: 1 }, &b).unwrap();
    chad::project::apply(&mut p, &Command::AddKey { time: 8, source_frame: 10 }, &b).unwrap();
    p
}

fn harness(doc: &Project, gpu: Option<bool>) -> Harness<'static, EditorApp> {
    let dir = tempfile::tempdir().unwrap().keep();
    let path = dir.join("test.chad");
    doc.save(&path).unwrap();
    Harness::builder().with_size(egui::vec2(1200.0, 780.0)).wgpu().build_eframe(move |cc| {
        EditorApp::new(cc, EditorOptions { open: Some(path), config_dir: None, automation: None, gpu, no_vsync: false })
    })
}

/// Steps the UI until the model is loaded and every segment is on screen.
fn settle(h: &mut Harness<'_, EditorApp>) {
    let t0 = Instant::now();
    loop {
        h.step();
        let app = h.state();
        if let Some(n) = app.ui.notice.as_ref().filter(|n| n.error) {
            panic!("editor error: {}", n.text);
        }
        if app.ui.loaded.is_some() && app.is_idle() {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "the editor did not settle");
        std::thread::sleep(Duration::from_millis(10));
    }
    h.run_steps(2);
}

/// Steps the UI until `done` (files are read and written on a thread of their own).
fn step_until(h: &mut Harness<'_, EditorApp>, what: &str, done: impl Fn(&EditorApp) -> bool) {
    let t0 = Instant::now();
    while !done(h.state()) {
        h.step();
        assert!(t0.elapsed() < Duration::from_secs(30), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
    h.run_steps(1);
}

/// Where the animation viewer (on screen at `rect`) shows the model-frame pixel (`x`, `y`) of
/// the model's 128² frame.
fn viewer_point(rect: egui::Rect, x: f32, y: f32) -> egui::Pos2 {
    egui::pos2(rect.min.x + (x + 0.5) / 128.0 * rect.width(), rect.min.y + (y + 0.5) / 128.0 * rect.height())
}

/// Drags the pointer from screen point `from` to `to` in four steps, as a hand would, then
/// lets the UI take the drop for `settle` frames.
fn drag(h: &mut Harness<'_, EditorApp>, from: egui::Pos2, to: egui::Pos2, settle: usize) {
    h.drag_at(from);
    h.run_steps(1);
    for i in 1..=4 {
        h.hover_at(from + (to - from) * (i as f32 / 4.0));
        h.run_steps(1);
    }
    h.drop_at(to);
    h.run_steps(settle);
}

/// Drags the animation viewer's model-frame point `from` to `to` (pixels of the model's 128²
/// frame).
fn drag_in_viewer(h: &mut Harness<'_, EditorApp>, from: (f32, f32), to: (f32, f32)) {
    let rect = h.state().ui.output_rect;
    drag(h, viewer_point(rect, from.0, from.1), viewer_point(rect, to.0, to.1), 2);
}

fn key_rect(h: &Harness<'_, EditorApp>, time: u32, frame: u32) -> egui::Rect {
    h.get_by_label(&format!("Keyframe at frame {time} (source frame {frame})")).rect()
}

#[test]
fn keyframes_add_drag_undo_redo() {
    let mut h = harness(&project(), None);
    settle(&mut h);
    let original = h.state().doc.clone();
    // The button puts the scrubbed source frame at the playhead.
    h.state_mut().ui.scrub = 5;
    h.state_mut().ui.playhead = 3;
    h.get_by_label("Add keyframe at playhead").click();
    h.run_steps(2);
    let times: Vec<(u32, u32)> = h.state().doc.keys.iter().map(|k| (k.time, k.source_frame)).collect();
    assert_eq!(times, vec![(0, 1), (3, 5), (8, 10)]);
    // So does K.
    h.state_mut().ui.scrub = 7;
    h.state_mut().ui.playhead = 12;
    h.key_press(egui::Key::K);
    h.run_steps(2);
    let after_add = h.state().doc.clone();
    assert_eq!(after_add.keys.iter().map(|k| (k.time, k.source_frame)).collect::<Vec<_>>(), vec![(0, 1), (3, 5), (8, 10), (12, 7)]);
    // Drag the key at 3 to frame 5: the screen x of a frame follows from two keys' handles.
    let (a, b) = (key_rect(&h, 0, 1).center(), key_rect(&h, 8, 10).center());
    let x_of = |f: f32| a.x + (b.x - a.x) * f / 8.0;
    let from = key_rect(&h, 3, 5).center();
    let to = egui::pos2(x_of(5.0), from.y);
    drag(&mut h, from, to, 2);
    let dragged = h.state().doc.clone();
    assert_eq!(dragged.keys.iter().map(|k| (k.time, k.source_frame)).collect::<Vec<_>>(), vec![(0, 1), (5, 5), (8, 10), (12, 7)]);
    // Undo three times (Ctrl+Z) → exactly the original; redo (Ctrl+Shift+Z, Ctrl+Y) → exactly the dragged state.
    for _ in 0..3 {
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
        h.run_steps(1);
    }
    assert_eq!(h.state().doc, original);
    h.key_press_modifiers(egui::Modifiers::COMMAND | egui::Modifiers::SHIFT, egui::Key::Z);
    h.run_steps(1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Y);
    h.run_steps(1);
    assert_eq!(h.state().doc, after_add);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Y);
    h.run_steps(1);
    assert_eq!(h.state().doc, dragged);
}

/// The in-between at `time` as the UI holds it (RGBA8).
fn shown(app: &EditorApp, time: u32) -> Vec<u8> {
    let spec = chad::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(time)).expect("segment");
    app.ui.segments[&spec.key].frames[(time - spec.start_time - 1) as usize].pixels.clone()
}

/// Detail transfer of the in-between at `time` of the two-key project, blended from scratch at `lambda`.
fn reference(doc: &Project, time: u32, lambda: f32) -> Vec<u8> {
    chad::pixels::Rgba::from_planar(&reference_all(doc, lambda)[(time - doc.keys[0].time - 1) as usize], 128).pixels
}

/// Detail transfer of every in-between of the two-key project, blended from scratch at `lambda`
/// (planar, as drawn: clamped to [0, 1]).
fn reference_all(doc: &Project, lambda: f32) -> Vec<Vec<f32>> {
    let (_, model_path) = fixture();
    let (model, _) = Model::load(model_path).unwrap();
    let clip = chad::worker::session::load_training_clip(&model, &doc.resolve(None, &doc.source), &mut |_, _| true).unwrap();
    let key = |n: u32| {
        let i = model.meta.kept_for_number(n).unwrap();
        Key::from_clip(&clip, i, model.code(i).to_vec())
    };
    let (a, b) = (key(doc.keys[0].source_frame), key(doc.keys[1].source_frame));
    // The whole segment, as the worker renders it: the candidate path and the dissolves
    // depend on the neighbouring in-betweens.
    let n = doc.keys[1].time - doc.keys[0].time - 1;
    let ts = chad::inbetween::times(n as usize, false);
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let s = doc.synthesis;
    let params =
        DetailParams { k: s.k, alpha: s.alpha, beta: s.beta, lambda, align: s.align, structure: s.structure, ..DetailParams::default() };
    let how = Render { method: Method::Detail, detail: params, clip: Some(&clip), warp: s.warp, ..Render::default() };
    let out = synthesize(&model, &how, &Span { a: &a, b: &b, codes: &codes, ts: &ts }, &mut StageTimes::default()).unwrap();
    out.into_iter().map(|f| f.into_iter().map(|v| v.clamp(0.0, 1.0)).collect()).collect()
}

fn max_diff(a: &[u8], b: &[u8]) -> u8 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0)
}

/// The segment's λ travel is the mean change between its frames blended from scratch at λ = 0
/// and at λ = 10⁹ (the structure), and the inspector says it in one line under the slider.
fn travel_is_measured_and_said(h: &mut Harness<'_, EditorApp>) {
    let doc = h.state().doc.clone();
    let (low, high) = (reference_all(&doc, 0.0), reference_all(&doc, 1e9));
    let mad = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| f64::from((p - q).abs())).sum::<f64>() / a.len() as f64;
    let want = low.iter().zip(&high).map(|(a, b)| mad(a, b)).sum::<f64>() / low.len() as f64;
    let spec = chad::project::segment_specs(&doc).into_iter().find(|s| s.contains(4)).unwrap();
    let got = h.state().ui.segments[&spec.key].travel.expect("a detail segment's travel");
    assert!((f64::from(got) - want).abs() < 0.02 * want, "travel {got} against the one-shot ends' {want}");
    assert!(want > 1e-4, "the fixture's λ moves nothing ({want}): the test would not tell");
    h.run_steps(2);
    let _ = h.get_by_label(&chad::editor::inspector::travel_line(got));
}

#[test]
fn lambda_slider_reblends_the_visible_frame_on_cpu_and_gpu() {
    for gpu in [false, true] {
        let mut doc = project();
        // On γ's structure, which differs from the real frames' detail much more than the warp's
        // (on this fixture the two keys warp onto each other almost exactly), so λ shows.
        doc.synthesis = Synthesis { method: Method::Detail, lambda: 0.05, structure: Structure::Gan, ..Synthesis::default() };
        let mut h = harness(&doc, Some(gpu));
        settle(&mut h);
        assert!(h.state().ui.gpu_available, "the kittest wgpu renderer gives the worker a device");
        assert_eq!(h.state().ui.use_gpu, gpu);
        h.state_mut().ui.playhead = 4;
        h.run_steps(1);
        let before = shown(h.state(), 4);
        assert!(max_diff(&before, &reference(&h.state().doc, 4, 0.05)) <= 2, "initial blend differs from a one-shot solve");
        if !gpu {
            travel_is_measured_and_said(&mut h);
        }
        let reblends = h.state().ui.timings.lambda_ms.len();
        // Drag the slider to its right end (λ = 100).
        let slider = h.get_by_role_and_label(egui::accesskit::Role::Slider, "λ").rect();
        h.drag_at(slider.left_center() + egui::vec2(4.0, 0.0));
        h.run_steps(1);
        h.drop_at(slider.right_center() + egui::vec2(40.0, 0.0));
        h.run_steps(1);
        let lambda = h.state().doc.synthesis.lambda;
        assert!(lambda > 5.0, "the slider did not move λ ({lambda})");
        settle(&mut h);
        let app = h.state();
        assert!(app.ui.timings.lambda_ms.len() > reblends, "no re-blend of the visible frame arrived");
        let after = shown(app, 4);
        if app.ui.use_gpu {
            // On the GPU the viewer shows the blend's own texture, registered with the renderer.
            let spec = chad::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(4)).unwrap();
            assert_eq!(app.ui.native.get(&spec.key).map(Vec::len), Some(spec.key.inbetweens as usize));
        }
        assert!(max_diff(&before, &after) > 2, "the visible frame did not change");
        assert!(max_diff(&after, &reference(&app.doc, 4, lambda)) <= 2, "re-blend differs from a one-shot solve at the new λ (gpu {gpu})");
        // The pixels on screen: the centre of the output viewer shows the centre of the new frame.
        let rect = h.state().ui.output_rect;
        let img = h.render().unwrap();
        let ppp = img.width() as f32 / 1200.0;
        let on_screen = img.get_pixel((rect.center().x * ppp) as u32, (rect.center().y * ppp) as u32).0;
        let want = &after[(64 * 128 + 64) * 4..(64 * 128 + 64) * 4 + 3];
        for c in 0..3 {
            assert!(on_screen[c].abs_diff(want[c]) <= 6, "screen {on_screen:?} vs frame {want:?} (gpu {gpu})");
        }
        // One drag is one undo step.
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
        h.run_steps(1);
        assert_eq!(h.state().doc.synthesis.lambda, 0.05);
    }
}

#[test]
fn one_drag_of_a_value_and_one_spell_of_typing_are_one_undo_step_each() {
    use egui::accesskit::Role;
    let mut h = harness(&project(), None);
    settle(&mut h);
    let start = h.state().doc.clone();
    // Drag the frame rate over several frames: many changes, one step.
    let fps = h.get_by_role_and_label(Role::SpinButton, "Frame rate").rect();
    h.drag_at(fps.center());
    h.run_steps(1);
    for dx in [10.0, 20.0, 30.0, 40.0] {
        h.hover_at(fps.center() + egui::vec2(dx, 0.0));
        h.run_steps(1);
    }
    h.drop_at(fps.center() + egui::vec2(50.0, 0.0));
    h.run_steps(1);
    assert!(h.state().doc.fps > start.fps + 1.0, "the drag did not change the frame rate ({})", h.state().doc.fps);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(1);
    assert_eq!(h.state().doc, start, "one undo did not restore the frame rate from before the drag");
    // Type three characters into the export prefix, one frame each, then leave the field.
    h.state_mut().ui.dialog = chad::editor::state::Dialog::Export;
    h.run_steps(2);
    h.get_by_role_and_label(Role::TextInput, "Name prefix").focus();
    h.run_steps(1);
    for c in ["a", "b", "c"] {
        h.get_by_role_and_label(Role::TextInput, "Name prefix").type_text(c);
        h.run_steps(1);
    }
    h.key_press(egui::Key::Enter);
    h.run_steps(1);
    assert_eq!(h.state().doc.export.prefix, format!("{}abc", start.export.prefix));
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(1);
    assert_eq!(h.state().doc, start, "one undo did not remove all the typed characters");
}

#[test]
fn export_writes_exactly_the_expected_files() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("out");
    let mut doc = project();
    doc.export = ExportSettings {
        folder: Some(folder.clone()),
        prefix: "shot_".into(),
        padding: 3,
        start_index: 7,
        gif: false,
        mp4: false,
        size: chad::path::sized::OutputSize::Source,
    };
    let mut h = harness(&doc, None);
    settle(&mut h);
    h.state_mut().ui.dialog = chad::editor::state::Dialog::Export;
    h.run_steps(2);
    h.get_by_label("Export").click();
    h.run_steps(1);
    settle(&mut h);
    let want: Vec<String> = (7..16).map(|i| format!("shot_{i:03}.png")).collect();
    assert_eq!(common::pngs(&folder), want);
    // The first and last files are the keys' source frames, exactly.
    let (frames, _) = fixture();
    for (file, src) in [("shot_007.png", "f_001.png"), ("shot_015.png", "f_010.png")] {
        let got = image::open(folder.join(file)).unwrap().to_rgb8();
        let key = image::open(frames.join(src)).unwrap().to_rgb8();
        assert_eq!(got.as_raw(), key.as_raw(), "{file}");
    }
    assert_eq!(h.state().ui.last_export.len(), 9);
}

#[test]
fn a_missing_model_is_reported_with_a_fix_and_nothing_is_lost() {
    let mut doc = project();
    doc.model = PathBuf::from("/nonexistent/moved.model.chad");
    let mut h = harness(&doc, None);
    let t0 = Instant::now();
    while h.state().ui.notice.is_none() {
        h.step();
        assert!(t0.elapsed() < Duration::from_secs(30));
        std::thread::sleep(Duration::from_millis(10));
    }
    let n = h.state().ui.notice.clone().unwrap();
    assert!(n.error && n.text.contains("moved.model.chad") && n.fix == Some(chad::editor::state::Fix::LocateModel), "{n:?}");
    h.run_steps(2);
    h.get_by_label("Locate model…");
    assert_eq!(h.state().doc.keys, doc.keys);
    // Pointing to the model (what the dialog's answer does) opens it.
    h.state_mut().act(chad::editor::Action::Located { model: true, path: fixture().1.clone() });
    settle(&mut h);
    assert!(h.state().ui.loaded.is_some());
    assert_eq!(h.state().doc.keys, doc.keys);
}

/// The inspector shows the chosen motion's own controls only: the flow motion's key flow,
/// footage tangents and fallback; after the motion menu picks the manifold's field, its
/// refinement instead, and unticking it is one command that leaves the manifold unrefined.
#[test]
fn the_inspector_shows_the_motions_own_controls_only() {
    let mut h = harness(&project(), None);
    settle(&mut h);
    let shown = |h: &Harness<'_, EditorApp>, label: &str| h.query_by_label(label).is_some();
    assert!(shown(&h, "follow footage") && shown(&h, "fallback") && !shown(&h, "by flow"));
    h.get_by_value("flow + manifold bend").click();
    h.run_steps(2);
    h.get_by_label("manifold field").click();
    h.run_steps(2);
    assert_eq!(h.state().doc.synthesis.warp.motion, Motion::of(MotionKind::Manifold));
    assert!(shown(&h, "by flow") && !shown(&h, "follow footage") && !shown(&h, "fallback"));
    h.get_by_label("by flow").click();
    h.run_steps(2);
    assert_eq!(h.state().doc.synthesis.warp.motion, Motion::Manifold(ManifoldMotion { refine: None }));
}

#[test]
fn main_window_snapshot() {
    let mut h = harness(&project(), None);
    settle(&mut h);
    // On a keyframe: its pixels are the source frame's, whatever the CPU's floating point.
    h.state_mut().ui.playhead = 0;
    h.state_mut().ui.selected = h.state().doc.keys.first().map(|k| k.id);
    h.run_steps(3);
    h.snapshot("main_window");
}

#[test]
fn training_from_the_editor_previews_and_opens_the_new_model() {
    let (frames, _) = fixture();
    // Train on a copy of the clip so the new model lands in a folder of this test's own.
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip");
    std::fs::create_dir(&clip).unwrap();
    for e in std::fs::read_dir(frames).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), clip.join(e.file_name())).unwrap();
    }
    let mut h = harness(&project(), None);
    settle(&mut h);
    h.state_mut().act(chad::editor::Action::OpenPath(clip));
    let t0 = Instant::now();
    while !matches!(&h.state().ui.dialog, chad::editor::state::Dialog::NewModel(nm) if nm.first.is_some()) {
        h.step();
        assert!(t0.elapsed() < Duration::from_secs(30), "no preview of the clip");
        std::thread::sleep(Duration::from_millis(10));
    }
    // The model is written where the dialog says (the data folder's by default, for an
    // untitled project): here, a folder of this test's own.
    let out = dir.path().join("clip.model.chad");
    h.state_mut().act(chad::editor::Action::ModelOut(out.clone()));
    step_until(
        &mut h,
        "the folder checked",
        |app| matches!(&app.ui.dialog, chad::editor::state::Dialog::NewModel(nm) if nm.out_check.is_some()),
    );
    // γ is opt-in: tick it, so that both phases run from the editor.
    h.get_by_label(chad::editor::train_panel::GAN_BOX).click();
    h.run_steps(2);
    assert!(matches!(&h.state().ui.dialog, chad::editor::state::Dialog::NewModel(nm) if nm.gan));
    h.get_by_label("Train").click();
    h.run_steps(2);
    assert!(h.state().ui.train.running);
    // The decoded clip comes first, without a model: the status bar says what waits for it.
    let t0 = Instant::now();
    while h.state().ui.loaded.is_none() {
        h.step();
        assert!(t0.elapsed() < Duration::from_secs(60), "the clip was not decoded");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(h.state().ui.loaded.as_ref().is_some_and(|l| l.model.is_none()), "a model before the clip alone");
    h.run_steps(2);
    assert!(h.query_by_label("waiting for the model: far keys, poses, detail").is_some());
    // Losses arrive, then the finished model is swapped in: the clip is never loaded again,
    // and the picture on screen stays until the new model's replaces it.
    h.state_mut().command(&Command::AddKey { time: 0, source_frame: 1 });
    h.state_mut().command(&Command::AddKey { time: 4, source_frame: 5 });
    h.state_mut().ui.playhead = 2;
    let t0 = Instant::now();
    let mut shown = false;
    while h.state().ui.train.running || !h.state().is_idle() {
        h.step();
        let ui = &h.state().ui;
        assert!(ui.loaded.is_some() && !ui.running.iter().any(|r| r.task == chad::worker::Task::Open), "the editor reloads");
        assert!(!shown || ui.last_output.is_some(), "the picture went away");
        shown |= ui.last_output.is_some();
        assert!(t0.elapsed() < Duration::from_secs(300), "training did not finish");
        std::thread::sleep(Duration::from_millis(20));
    }
    let app = h.state();
    assert!(!app.ui.train.manifold_loss.is_empty() && !app.ui.train.generator_loss.is_empty());
    assert_eq!(app.doc.model, out);
    assert!(out.exists());
    let loaded = app.ui.loaded.as_ref().unwrap();
    assert!(!loaded.from_checkpoint && loaded.model.as_ref().is_some_and(|m| m.meta.numbers.len() == 10) && loaded.has_generator());
}

#[test]
fn playback_follows_the_frame_rate_and_loops_and_the_transport_keys_work() {
    // kittest advances time by 0.25 s a step; at 12 fps that is 3 frames, over 9 frames (keys at 0 and 8).
    let mut h = harness(&project(), None);
    settle(&mut h);
    h.key_press(egui::Key::Space);
    h.step();
    // (A key press is two events, each its own pass, so play may have started a step earlier.)
    let mut p = h.state().ui.playhead;
    assert!(p == 0 || p == 3, "{p}");
    for _ in 0..5 {
        h.step();
        assert_eq!(h.state().ui.playhead, (p + 3) % 9);
        p = h.state().ui.playhead;
    }
    h.key_press(egui::Key::Space);
    h.step();
    let stopped = h.state().ui.playhead;
    h.run_steps(3);
    assert_eq!(h.state().ui.playhead, stopped, "paused playback moved");
    h.key_press(egui::Key::Home);
    h.step();
    h.key_press(egui::Key::ArrowRight);
    h.step();
    assert_eq!(h.state().ui.playhead, 1);
    h.key_press(egui::Key::End);
    h.step();
    assert_eq!(h.state().ui.playhead, 8);
}

#[test]
fn save_as_then_open_restores_the_project() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("anim.chad");
    let mut h = harness(&project(), None);
    settle(&mut h);
    h.state_mut().act(chad::editor::Action::SaveAs(path.clone()));
    settle(&mut h);
    let saved = h.state().doc.clone();
    assert_eq!(Project::load(&path).unwrap(), saved);
    assert!(!h.state().history.is_dirty() && h.state().doc_path.as_deref() == Some(path.as_path()));
    // Edit, then open the saved file and discard the edit when asked: the saved keys are
    // back, and it loads.
    h.state_mut().command(&Command::AddKey { time: 20, source_frame: 4 });
    assert!(h.state().history.is_dirty());
    h.state_mut().act(chad::editor::Action::OpenPath(path));
    step_until(&mut h, "the unsaved-changes question", |app| matches!(app.ui.dialog, chad::editor::state::Dialog::Unsaved(_)));
    h.state_mut().act(chad::editor::Action::LeaveUnsaved { save: false });
    settle(&mut h);
    assert_eq!(h.state().doc, saved);
    assert!(h.state().ui.loaded.is_some());
}

#[test]
fn undo_after_save_as_to_another_folder_keeps_the_clip_and_model_found() {
    // A project folder with its clip and model inside, so the file stores them relative.
    let root = tempfile::tempdir().unwrap();
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    std::fs::create_dir_all(a.join("frames")).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let (frames, model) = fixture();
    for f in std::fs::read_dir(frames).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, a.join("frames").join(f.file_name().unwrap())).unwrap();
    }
    std::fs::copy(model, a.join("m.chad")).unwrap();
    let mut doc = project();
    doc.source = a.join("frames");
    doc.model = a.join("m.chad");
    doc.save(&a.join("p.chad")).unwrap();
    let mut h = Harness::builder().with_size(egui::vec2(1200.0, 780.0)).wgpu().build_eframe(|cc| {
        EditorApp::new(cc, EditorOptions { open: Some(a.join("p.chad")), config_dir: None, automation: None, gpu: None, no_vsync: false })
    });
    settle(&mut h);
    h.state_mut().command(&Command::AddKey { time: 20, source_frame: 4 });
    h.state_mut().act(chad::editor::Action::SaveAs(b.join("p.chad")));
    settle(&mut h);
    // Undo the edit made before Save As: the clip and the model are still where they are.
    h.state_mut().undo();
    let app = h.state();
    assert_eq!(app.doc_path.as_deref(), Some(b.join("p.chad").as_path()));
    for p in [&app.doc.source, &app.doc.model] {
        assert!(app.doc.resolve(app.doc_path.as_deref(), p).exists(), "{} is not found after Save As + Undo", p.display());
    }
    // The file in b points into a (absolute: a is not inside b), and loads to the same paths.
    let saved = Project::load(&b.join("p.chad")).unwrap();
    assert_eq!((saved.source, saved.model), (a.join("frames"), a.join("m.chad")));
}

#[test]
fn unsaved_edits_are_never_dropped_by_open_or_close_without_asking() {
    use chad::editor::state::{Dialog, Leave};
    use chad::editor::Action;
    let dir = tempfile::tempdir().unwrap();
    let other_path = dir.path().join("other.chad");
    let mut other = project();
    other.fps = 30.0;
    other.save(&other_path).unwrap();
    let mut h = harness(&project(), None);
    settle(&mut h);
    h.state_mut().command(&Command::AddKey { time: 20, source_frame: 4 });
    let edited = h.state().doc.clone();
    h.run_steps(1);
    assert!(h.state().title().starts_with('●'), "the title does not show unsaved edits: {}", h.state().title());
    // Opening another project asks first; Cancel keeps the edits.
    h.state_mut().act(Action::OpenPath(other_path.clone()));
    step_until(&mut h, "the unsaved-changes question", |app| matches!(app.ui.dialog, Dialog::Unsaved(Leave::Replace(_))));
    assert_eq!(h.state().doc, edited);
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert!(matches!(h.state().ui.dialog, Dialog::None));
    assert_eq!(h.state().doc, edited);
    // A close request is cancelled and asks.
    h.input_mut().viewports.entry(egui::ViewportId::ROOT).or_default().events.push(egui::ViewportEvent::Close);
    h.step();
    assert!(matches!(h.state().ui.dialog, Dialog::Unsaved(Leave::Close)));
    let commands = &h.output().viewport_output[&egui::ViewportId::ROOT].commands;
    assert!(commands.contains(&egui::ViewportCommand::CancelClose), "{commands:?}");
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert_eq!(h.state().doc, edited);
    // Save, then open: the edits are in the project's file, and the other project is open.
    let own_file = h.state().doc_path.clone().expect("the harness opened a project file");
    h.state_mut().act(Action::OpenPath(other_path.clone()));
    step_until(&mut h, "the unsaved-changes question", |app| matches!(app.ui.dialog, Dialog::Unsaved(Leave::Replace(_))));
    h.get_by_label("Save").click();
    // The other project opens once the own file is written.
    settle(&mut h);
    assert_eq!(h.state().doc, Project::load(&other_path).unwrap());
    assert_eq!(Project::load(&own_file).unwrap().keys, edited.keys);
}

#[test]
fn the_pose_tool_drags_a_point_in_one_undo_step_and_shows_the_solved_pose() {
    let mut h = harness(&project(), None);
    settle(&mut h);
    let start = h.state().doc.clone();
    h.state_mut().ui.playhead = 0;
    h.get_by_label("Pose tool").click();
    h.run_steps(2);
    // Drag the model-frame point (60, 60) of the key at frame 0 to (64, 57).
    drag_in_viewer(&mut h, (60.0, 60.0), (64.0, 57.0));
    let posed = h.state().doc.clone();
    let pose = &posed.keys[0].pose;
    assert_eq!(pose.len(), 1, "one handle: {pose:?}");
    let near = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 0.05 && (a[1] - b[1]).abs() < 0.05;
    assert!(near(pose[0].from, [60.0, 60.0]) && near(pose[0].to, [64.0, 57.0]) && !pose[0].pinned, "{pose:?}");
    // The worker solves it; the viewer shows exactly the pose the library solves.
    settle(&mut h);
    let r = posed.keys[0].key_ref();
    let (_, model_path) = fixture();
    let (model, _) = Model::load(model_path).unwrap();
    let clip = chad::worker::session::load_training_clip(&model, &posed.resolve(None, &posed.source), &mut |_, _| true).unwrap();
    let i = model.meta.kept_for_number(1).unwrap();
    let reference = Key::from_clip(&clip, i, model.code(i).to_vec());
    let poser = chad::pose::Poser::new(&model).unwrap();
    let (want, solution) = chad::keys::posed(&poser, &reference, pose, &chad::pose::SolveParams::default()).unwrap();
    let (shown_frame, _, error_px) = &h.state().ui.pose.solved[&r];
    assert_eq!(shown_frame.pixels, chad::pixels::Rgba::from_rgb(&want.pixels, 128, 128).pixels);
    assert!((error_px - solution.mean_after()).abs() < 1e-6);
    assert!(solution.mean_after() < solution.mean_before(), "the solve moved the point towards its target");
    assert_ne!(want.pixels, reference.pixels, "the posed key differs from its source frame");
    // The segment after the key is drawn from the posed key.
    let spec = chad::project::segment_specs(&h.state().doc)[0];
    assert_eq!(spec.key.from, r);
    assert!(h.state().ui.segments.contains_key(&spec.key));
    // The whole drag is one undo step.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(1);
    assert_eq!(h.state().doc, start);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Y);
    h.run_steps(1);
    assert_eq!(h.state().doc, posed);
    // Right-click pins the handle; Delete removes it (and not the keyframe).
    let handle = viewer_point(h.state().ui.output_rect, 64.0, 57.0);
    h.hover_at(handle);
    h.run_steps(1);
    h.state_mut().ui.pose.selected = None;
    h.event(egui::Event::PointerButton {
        pos: handle,
        button: egui::PointerButton::Secondary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(1);
    h.event(egui::Event::PointerButton {
        pos: handle,
        button: egui::PointerButton::Secondary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.run_steps(2);
    assert!(h.state().doc.keys[0].pose[0].pinned, "right-click pins: {:?}", h.state().doc.keys[0].pose);
    h.key_press(egui::Key::Delete);
    h.run_steps(2);
    assert_eq!(h.state().doc.keys.len(), 2, "Delete removed the handle, not the keyframe");
    assert!(h.state().doc.keys[0].pose.is_empty());
}

/// The colour at pixel `(x, y)` of the frame in the output viewer, as rendered on screen.
fn on_screen(h: &mut Harness<'_, EditorApp>, (x, y): (usize, usize)) -> [u8; 3] {
    let rect = h.state().ui.output_rect;
    let img = h.render().unwrap();
    let ppp = img.width() as f32 / 1200.0;
    let at = rect.min + rect.size() * egui::vec2((x as f32 + 0.5) / 128.0, (y as f32 + 0.5) / 128.0);
    let p = img.get_pixel((at.x * ppp) as u32, (at.y * ppp) as u32).0;
    [p[0], p[1], p[2]]
}

/// Deleting the first key leaves the playhead before the new first key, and deleting the last
/// one leaves it after the new last key: there the viewer shows that key held and says so, its
/// pixels on screen, waiting for nothing (no "computing…", nothing running).
#[test]
fn before_the_first_key_and_after_the_last_the_viewer_holds_the_end_key() {
    let mut doc = project();
    let b = chad::project::command::Bounds::default();
    chad::project::apply(&mut doc, &Command::AddKey { time: 4, source_frame: 5 }, &b).unwrap();
    let mut h = harness(&doc, None);
    settle(&mut h);
    // The frames as the clip holds them (not through the editor): the blob of frame 5 is at
    // (56, 62), where frames 1 and 10 show the background.
    let clip = chad::video::load_clip(&fixture().0, &Preprocess::default(), true, &mut |_, _| true).unwrap();
    let pixel = |number: u32, (x, y): (usize, usize)| {
        let f = clip.frame(clip.kept_for_number(number).unwrap());
        let i = (y * 128 + x) * 3;
        [f[i], f[i + 1], f[i + 2]]
    };
    let blob = (56, 62);
    // On screen the frame is resampled (linear filtering) and the blob is textured: a few grey
    // levels off, where the other keys' background is some sixty away.
    let close = |a: [u8; 3], b: [u8; 3]| a.iter().zip(&b).all(|(p, q)| p.abs_diff(*q) <= 16);
    assert!(!close(pixel(5, blob), pixel(1, blob)) && !close(pixel(5, blob), pixel(10, blob)), "the check can tell the keys apart");
    for (time, frame, playhead, edge) in [(0, 1, 0, "before the first key"), (8, 10, 8, "after the last key")] {
        h.get_by_label(&format!("Keyframe at frame {time} (source frame {frame})")).click();
        h.run_steps(2);
        assert_eq!(h.state().ui.playhead, playhead);
        assert!(close(on_screen(&mut h, blob), pixel(frame, blob)), "the key itself is shown first");
        h.key_press(egui::Key::Delete);
        settle(&mut h);
        let keys: Vec<u32> = h.state().doc.keys.iter().map(|k| k.time).collect();
        assert_eq!(keys.len(), 2, "{keys:?}");
        assert!(!keys.contains(&time));
        let n = h.state().doc.frame_count();
        // Past the last frame the heading says so, not "frame 8 of 5".
        let at =
            if playhead < n { format!("frame {playhead} of {n}") } else { format!("frame {playhead}, after the animation's {n} frames") };
        let heading = format!("Animation — {at} ({edge}: showing key at 4 held)");
        h.get_by_label(&heading);
        assert!(!h.state().ui.waiting, "{edge}: the viewer waits for a frame nobody computes");
        assert!(h.state().is_idle());
        let shown = on_screen(&mut h, blob);
        assert!(close(shown, pixel(5, blob)), "{edge}: screen {shown:?}, key at 4 {:?}", pixel(5, blob));
        // Back to three keys for the other end.
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
        settle(&mut h);
        assert_eq!(h.state().doc.keys.len(), 3);
    }
}

/// A model file without a checksum opens, and the status bar says it is unprotected and how to
/// give it one; the fixture's own model (with one) says nothing of the kind.
#[test]
fn an_unprotected_model_is_named_in_the_status_bar_with_its_fix() {
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old.model.chad");
    common::copy_without_checksum(&fixture().1, &old).unwrap();
    let mut doc = project();
    doc.model = old.clone();
    let mut h = harness(&doc, None);
    settle(&mut h);
    assert!(h.state().ui.loaded.as_ref().is_some_and(|l| l.unprotected));
    h.get_by_label("model unprotected (no checksum)");
    let notice = h.state().ui.notice.clone().expect("a notice");
    assert!(notice.text.contains("unprotected") && notice.text.contains(&format!("chad model rewrite {}", old.display())), "{notice:?}");
    let mut h = harness(&project(), None);
    settle(&mut h);
    assert!(h.state().ui.loaded.as_ref().is_some_and(|l| !l.unprotected));
    assert!(h.query_by_label("model unprotected (no checksum)").is_none());
}

#[test]
fn a_clip_of_two_takes_scrubs_take_to_take_and_names_its_frames_by_take() {
    use egui::accesskit::Role;
    let (list, model) = common::takes_fixture();
    let t2 = chad::video::TAKE_STRIDE;
    let mut doc = Project::new(list.clone(), model.clone(), Preprocess::default(), 12.0);
    let b = chad::project::command::Bounds::default();
    chad::project::apply(&mut doc, &Command::AddKey { time: 0, source_frame: 1 }, &b).unwrap();
    chad::project::apply(&mut doc, &Command::AddKey { time: 8, source_frame: t2 + 3 }, &b).unwrap();
    let mut h = harness(&doc, None);
    settle(&mut h);
    // Take 1 is frames 1–5, take 2 frames 2:1–2:5 (numbered a million on): the timeline
    // names the key's frame by its take.
    h.get_by_label("Keyframe at frame 8 (source frame 2:3)");
    // From take 1's last frame, one arrow press on the scrubber is take 2's first frame, and
    // the scrubber and the viewer say so.
    h.state_mut().ui.scrub = 5;
    h.run_steps(1);
    h.get_by_role_and_label(Role::Slider, "frame").focus();
    // (egui keeps the arrows for a focused slider from its second frame with the focus on.)
    h.run_steps(3);
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(2);
    assert_eq!(h.state().ui.scrub, t2 + 1, "one arrow press did not go from take 1's last frame to take 2's first");
    assert!(h.query_all_by_value("2:1").next().is_some(), "the scrubber does not show 2:1");
    h.get_by_label_contains("take 2 of 2 (frames), its frame 1");
    h.key_press(egui::Key::ArrowLeft);
    h.run_steps(2);
    assert_eq!(h.state().ui.scrub, 5);
    // The key's frame field shows `2:3`, and takes `2:2` typed.
    h.get_by_label("Keyframe at frame 8 (source frame 2:3)").click();
    h.run_steps(2);
    let field = h.get_by_role_and_label(Role::SpinButton, "Source frame");
    assert_eq!(field.value().as_deref(), Some("2:3"));
    field.focus();
    h.run_steps(1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.run_steps(1);
    h.get_by_role_and_label(Role::SpinButton, "Source frame").type_text("2:2");
    h.run_steps(1);
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    let frames: Vec<u32> = h.state().doc.keys.iter().map(|k| k.source_frame).collect();
    assert_eq!(frames, [1, t2 + 2], "the typed 2:2 is not the key's frame");
    h.get_by_label("Keyframe at frame 8 (source frame 2:2)");
}

/// The wording a press gets where it has nothing to add: *Make pose keyframe* on a key says
/// the key is there and turns the tool on; past the last key the heading says the frame lies
/// after the animation, not "frame 36 of 9".
#[test]
fn a_press_with_nothing_to_add_says_so_and_the_heading_names_a_frame_after_the_animation() {
    let mut h = harness(&project(), None);
    settle(&mut h);
    let keys = h.state().doc.keys.len();
    h.state_mut().ui.playhead = 8;
    h.run_steps(1);
    h.get_by_label("Make pose keyframe").click();
    h.run_steps(2);
    let app = h.state();
    assert_eq!(app.doc.keys.len(), keys, "a second key at the same frame");
    assert!(app.ui.pose.active);
    let notice = app.ui.notice.as_ref().map(|n| n.text.clone()).unwrap_or_default();
    assert!(notice.contains("frame 8 is a keyframe already"), "{notice}");
    h.state_mut().ui.playhead = 36;
    h.run_steps(2);
    h.get_by_label_contains("frame 36, after the animation's 9 frames");
    h.get_by_label("2 keyframes, 9 frames at 12 fps");
}

/// A segment's own choices: *Pass frame N* adds the source viewer's frame as a via
/// frame of the selected key's segment, the path then passes it (the route the worker sends
/// names it), the timeline writes the segment's choices under it, its own method overrides the
/// project's for that segment only, and undo takes each change back.
#[test]
fn a_segment_gets_its_own_method_and_a_via_frame_its_path_passes_and_undo_takes_them_back() {
    let mut h = harness(&project(), None);
    settle(&mut h);
    let original = h.state().doc.clone();
    let first = original.keys[0].id;
    h.state_mut().ui.selected = Some(first);
    h.state_mut().ui.scrub = 6;
    h.run_steps(2);
    h.get_by_label("Pass frame 6").click();
    h.run_steps(2);
    assert_eq!(h.state().doc.keys[0].segment.via, vec![6]);
    h.get_by_label("via frame 1: source frame 6");
    h.get_by_label("via 6");
    settle(&mut h);
    let spec = chad::project::segment_specs(&h.state().doc)[0];
    let route = h.state().ui.segments.get(&spec.key).and_then(|f| f.route.clone()).expect("the segment is drawn");
    assert_eq!((route.kind, route.reason), (chad::path::PathKind::Footage, chad::path::Reason::Via));
    assert!(route.passes.contains(&6), "the path passes frame 6: {:?}", route.passes);
    // The same frame again adds nothing, and says so.
    h.get_by_label("Pass frame 6").click();
    h.run_steps(2);
    assert_eq!(h.state().doc.keys[0].segment.via, vec![6]);
    assert!(h.state().ui.notice.as_ref().is_some_and(|n| n.text.contains("passes frame 6 already")));
    // Its own method: the project's stays the warp.
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "Its method").click();
    h.run_steps(3);
    h.get_by_label("cross-fade").click();
    h.run_steps(2);
    let doc = h.state().doc.clone();
    assert_eq!((doc.keys[0].segment.method, doc.synthesis.method), (Some(Method::Crossfade), Method::Warp));
    assert_eq!(chad::project::segment_specs(&doc)[0].key.method, Method::Crossfade);
    h.get_by_label("crossfade · via 6");
    for _ in 0..2 {
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
        h.run_steps(1);
    }
    assert_eq!(h.state().doc, original);
}
