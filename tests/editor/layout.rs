//! The window holds together, driven through egui_kittest: at its minimum size
//! every panel keeps its content in sight (the viewers left of the inspector, the pose tool's
//! hint and the solver's result inside the centre panel, the transport row inside the window,
//! titles not wrapped letter by letter, status texts apart), with snapshots of it; quick key
//! presses all count; the crop's corner takes a quick drag from its first frame; the timeline
//! keeps its zoom when a key drag is let go; the λ tooltip stays off the viewer; a file that
//! cannot be opened is not called a new model. (The project, `settle` and `step_until` are the
//! editor suite's; the window's size is each test's own.)

use std::path::PathBuf;

use chad::editor::state::{CropShape, Dialog};
use chad::editor::{EditorApp, EditorOptions, MIN_WINDOW};
use chad::project::Project;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;

use super::{common, drag, drag_in_viewer, project, settle, step_until};

/// The editor opening `path`, in a window of `size` points.
fn harness_opening(path: PathBuf, size: egui::Vec2) -> Harness<'static, EditorApp> {
    Harness::builder().with_size(size).wgpu().build_eframe(move |cc| {
        EditorApp::new(cc, EditorOptions { open: Some(path), config_dir: None, automation: None, gpu: None, no_vsync: false })
    })
}

/// The editor on `doc` (saved to a file of its own), in a window of `size` points.
fn harness(doc: &Project, size: egui::Vec2) -> Harness<'static, EditorApp> {
    let path = tempfile::tempdir().unwrap().keep().join("test.chad");
    doc.save(&path).unwrap();
    harness_opening(path, size)
}

fn min_size() -> egui::Vec2 {
    egui::Vec2::from(MIN_WINDOW)
}

fn rect_of(h: &Harness<'_, EditorApp>, label: &str) -> egui::Rect {
    h.get_by_label(label).rect()
}

/// `inner` lies inside `outer`, give or take half a point of rounding.
fn inside(inner: egui::Rect, outer: egui::Rect) -> bool {
    outer.expand(0.5).contains_rect(inner)
}

/// What must hold at any window size: the viewers left of the inspector and inside the centre
/// panel; the transport row, the source viewer's controls and the headings inside the centre
/// panel, the headings a line or two high (not a letter a line); the status bar's message
/// apart from its facts.
fn assert_holds_together(h: &Harness<'_, EditorApp>, size: egui::Vec2) {
    let app = h.state();
    let (centre, inspector, output) = (app.ui.centre_rect, app.ui.inspector_rect, app.ui.output_rect);
    let window = egui::Rect::from_min_size(egui::Pos2::ZERO, size);
    assert!(inside(centre, window) && inside(inspector, window), "panels: centre {centre:?}, inspector {inspector:?}");
    assert!(output.right() <= inspector.left() + 0.5, "the animation viewer {output:?} runs under the inspector {inspector:?}");
    assert!(inside(output, centre), "the animation viewer {output:?} is not inside the centre panel {centre:?}");
    let heading = format!("Animation — frame {} of {} (keyframe)", app.ui.playhead, app.doc.frame_count());
    for title in ["Source", heading.as_str()] {
        let r = rect_of(h, title);
        assert!(inside(r, centre), "the title {title:?} {r:?} is outside the centre panel {centre:?}");
        assert!(r.height() < 64.0 && r.width() > 40.0, "the title {title:?} is wrapped letter by letter: {r:?}");
    }
    for label in ["|<", "<", "Play", ">", ">|", "Loop", "Onion skin", "Add keyframe at playhead", "Pose tool", "Make pose keyframe"] {
        let r = rect_of(h, label);
        assert!(inside(r, centre), "{label:?} {r:?} is outside the centre panel {centre:?} (the window is {size:?})");
    }
    let facts = h.get_by_label_contains(" path · ").rect();
    assert!(inside(facts, window), "the status bar's facts {facts:?} are cut off");
    let notice = app.ui.notice.as_ref().map(|n| n.text.clone());
    let jobs = app.ui.running.iter().map(|r| h.get_by_label_contains(&r.message).rect());
    for r in notice.map(|n| h.get_by_label(&n).rect()).into_iter().chain(jobs) {
        assert!(r.right() <= facts.left() + 0.5, "the status text {r:?} runs under the facts {facts:?}");
    }
}

#[test]
fn at_its_minimum_size_the_window_keeps_every_panel_in_sight() {
    let mut h = harness(&project(), min_size());
    settle(&mut h);
    // On a keyframe (its pixels are the source frame's), with a message longer than the room.
    h.state_mut().ui.playhead = 0;
    h.state_mut().ui.selected = h.state().doc.keys.first().map(|k| k.id);
    h.state_mut().ui.tell("saved /a/folder/with/a/rather/long/name/for/the/status/bar/and/then/some/more/animation.chad");
    // Two jobs under way, as many as the status bar lists beside a message.
    use chad::editor::state::Running;
    use chad::worker::Task;
    for (task, message) in [(Task::Export, "writing frame 3 of 9"), (Task::Train, "manifold χ: step 120 of 4000")] {
        h.state_mut().ui.running.push(Running { task, done: 3, total: 9, message: message.into(), cancel: None });
    }
    h.run_steps(3);
    assert_holds_together(&h, min_size());
    h.snapshot("main_window_min_size");
}

#[test]
fn at_its_minimum_size_the_pose_tools_hint_and_result_stay_in_the_centre_panel() {
    let mut h = harness(&project(), min_size());
    settle(&mut h);
    h.state_mut().ui.playhead = 0;
    h.get_by_label("Pose tool").click();
    h.run_steps(3);
    let hint = "click the frame to add a handle, drag it to move, right-click to pin";
    let hint_in_centre = |h: &Harness<'_, EditorApp>, text: &str| {
        let r = h.get_by_label(text).rect();
        let (centre, output) = (h.state().ui.centre_rect, h.state().ui.output_rect);
        assert!(inside(r, centre), "the hint {r:?} is outside the centre panel {centre:?}");
        assert!(r.left() >= output.left() - 0.5 && r.right() <= output.right().max(centre.right()), "the hint {r:?} leaves its column");
    };
    hint_in_centre(&h, hint);
    assert_holds_together(&h, min_size());
    h.snapshot("pose_tool_min_size");
    // A handle dragged: the solver's result shows whole, inside the centre panel.
    drag_in_viewer(&mut h, (60.0, 60.0), (72.0, 51.0));
    assert_eq!(h.state().doc.keys[0].pose.len(), 1, "the drag made no handle");
    settle(&mut h);
    let r = h.state().doc.keys[0].key_ref();
    let error_px = h.state().ui.pose.solved.get(&r).map(|s| s.2).expect("a solved pose");
    hint_in_centre(&h, &format!("pose: handles {error_px:.1} px from their targets"));
    assert_holds_together(&h, min_size());
}

/// Five presses of → within one frame (a slow frame, or the key held and repeating) move the
/// playhead five frames, not one.
#[test]
fn quick_arrow_presses_within_one_frame_all_count() {
    let mut h = harness(&project(), egui::vec2(1200.0, 780.0));
    settle(&mut h);
    h.state_mut().ui.playhead = 0;
    h.run_steps(1);
    let key = |pressed: bool, repeat: bool| egui::Event::Key {
        key: egui::Key::ArrowRight,
        physical_key: None,
        pressed,
        repeat,
        modifiers: egui::Modifiers::NONE,
    };
    // Three quick presses, then one held: its press and a repeat.
    let mut events = Vec::new();
    for _ in 0..3 {
        events.extend([key(true, false), key(false, false)]);
    }
    events.extend([key(true, false), key(true, true), key(false, false)]);
    h.input_mut().events.extend(events);
    h.step();
    assert_eq!(h.state().ui.playhead, 5, "five presses in one frame");
    // And back, one press a frame as before.
    for _ in 0..2 {
        h.key_press(egui::Key::ArrowLeft);
        h.step();
    }
    assert_eq!(h.state().ui.playhead, 3);
}

/// A quick drag that starts on the crop rectangle's corner — on its part outside the picture —
/// resizes the rectangle, from the drag's first frame on, by the pointer's whole way.
#[test]
fn a_quick_drag_on_the_crop_corner_resizes_the_rectangle() {
    let (frames, _) = common::editor_fixture();
    let mut h = harness_opening(frames.clone(), egui::vec2(1200.0, 780.0));
    step_until(&mut h, "the clip's first frame", |app| matches!(&app.ui.dialog, Dialog::NewModel(nm) if nm.first.is_some()));
    h.get_by_label("rectangle (drag it; its corner resizes)").click();
    h.run_steps(2);
    let nm = |h: &Harness<'_, EditorApp>| match &h.state().ui.dialog {
        Dialog::NewModel(nm) => (**nm).clone(),
        _ => panic!("the new-model dialog closed"),
    };
    let start = nm(&h);
    assert!(start.shape == CropShape::Rect && (start.x, start.y, start.w, start.h) == (0, 0, start.width, start.height));
    let picture = rect_of(&h, chad::editor::train_panel::CROP_PREVIEW);
    let scale = picture.width() / start.width as f32;
    // The corner is drawn at the picture's bottom-right corner; press just outside the picture.
    let from = picture.max + egui::vec2(5.0, 5.0);
    let by = egui::vec2(-45.0, -30.0);
    h.drag_at(from);
    h.run_steps(1);
    h.hover_at(from + by * 0.5);
    h.run_steps(1);
    assert!(nm(&h).w < start.w, "the first frames of the drag did nothing: {:?}", (nm(&h).w, nm(&h).h));
    h.drop_at(from + by);
    h.run_steps(2);
    let end = nm(&h);
    let want = |side: u32, d: f32| (side as f32 + d / scale).round();
    assert!((end.w as f32 - want(start.w, by.x)).abs() <= 1.0, "w {} (want {})", end.w, want(start.w, by.x));
    assert!((end.h as f32 - want(start.h, by.y)).abs() <= 1.0, "h {} (want {})", end.h, want(start.h, by.y));
    assert_eq!((end.x, end.y), (0, 0), "the drag moved the rectangle instead of resizing it");
}

/// Dragging the last key far out (the animation grows past the 48 frames shown) and letting go:
/// the key stays where it was dropped, under the pointer, and the first key where it was.
#[test]
fn letting_go_of_a_key_drag_keeps_the_timelines_zoom() {
    let mut h = harness(&project(), egui::vec2(1200.0, 780.0));
    settle(&mut h);
    let key = |h: &Harness<'_, EditorApp>, time: u32, frame: u32| rect_of(h, &format!("Keyframe at frame {time} (source frame {frame})"));
    let (a, b) = (key(&h, 0, 1).center(), key(&h, 8, 10).center());
    let px_per_frame = (b.x - a.x) / 8.0;
    let to = egui::pos2(a.x + 44.0 * px_per_frame, b.y);
    drag(&mut h, b, to, 3);
    assert_eq!(h.state().doc.keys.iter().map(|k| k.time).collect::<Vec<_>>(), vec![0, 44]);
    let (a2, b2) = (key(&h, 0, 1).center(), key(&h, 44, 10).center());
    assert!((a2.x - a.x).abs() < 0.5, "the first key moved from {} to {}", a.x, a2.x);
    assert!((b2.x - to.x).abs() < 0.5 * px_per_frame, "the timeline re-zoomed: the key was dropped at {}, is at {}", to.x, b2.x);
}

/// The λ slider's hover text lies right of the slider's left edge, over the inspector, not over
/// the animation viewer.
#[test]
fn the_lambda_tooltip_stays_off_the_animation_viewer() {
    let mut doc = project();
    doc.synthesis.method = chad::inbetween::Method::Detail;
    doc.synthesis.structure = chad::inbetween::Structure::Gan;
    let mut h = harness(&doc, egui::vec2(1200.0, 780.0));
    settle(&mut h);
    let slider = h.get_by_role_and_label(egui::accesskit::Role::Slider, "λ").rect();
    h.hover_at(slider.center());
    h.run_steps(6);
    let tip = h.get_by_label(chad::editor::inspector::LAMBDA_TIP).rect();
    let (output, inspector) = (h.state().ui.output_rect, h.state().ui.inspector_rect);
    assert!(
        tip.left() >= output.right() && tip.left() >= inspector.left(),
        "the tooltip {tip:?} covers the viewer {output:?} (slider {slider:?}, inspector {inspector:?})"
    );
    assert!(tip.right() <= 1200.5, "the tooltip {tip:?} runs off the window");
}

/// On the warp in-between λ can change nothing visible: the inspector says so where the slider
/// was, with the figure measured on the segment at the playhead; a segment whose frames λ
/// does change (by a level or more) gets the slider back, and so does γ's frame; the line
/// under it says what λ trades.
#[test]
fn lambda_is_offered_only_where_it_changes_the_picture() {
    use chad::editor::inspector::{travel_line, LAMBDA_ON_WARP};
    let mut doc = project();
    doc.synthesis.method = chad::inbetween::Method::Detail;
    let mut h = harness(&doc, egui::vec2(1200.0, 780.0));
    settle(&mut h);
    assert!(h.query_by_role_and_label(egui::accesskit::Role::Slider, "λ").is_none(), "a dead λ slider on the warp's structure");
    let _ = h.get_by_label(LAMBDA_ON_WARP);
    // The playhead is on the first key: the segment from it, as drawn.
    let spec = chad::project::segment_specs(&h.state().doc).into_iter().find(|s| s.start_time == 0).unwrap();
    let measured = h.state().ui.segments[&spec.key].travel.expect("the segment's travel");
    assert!(measured * 255.0 < 1.0, "the fixture's warp moves λ by {} levels: this case shows nothing", measured * 255.0);
    let _ = h.get_by_label(&travel_line(measured));
    // Footage whose warp in-betweens differ from the real frames' detail by three levels.
    h.state_mut().ui.segments.get_mut(&spec.key).unwrap().travel = Some(3.0 / 255.0);
    h.run_steps(2);
    let _ = h.get_by_role_and_label(egui::accesskit::Role::Slider, "λ");
    let _ = h.get_by_label(&travel_line(3.0 / 255.0));
    assert!(h.query_by_label(LAMBDA_ON_WARP).is_none());
    doc.synthesis.structure = chad::inbetween::Structure::Gan;
    let mut h = harness(&doc, egui::vec2(1200.0, 780.0));
    settle(&mut h);
    let _ = h.get_by_role_and_label(egui::accesskit::Role::Slider, "λ");
    let _ = h.get_by_label(chad::editor::inspector::LAMBDA_TRADES);
    assert!(h.query_by_label(LAMBDA_ON_WARP).is_none());
}

/// A file dropped on the window, by its path.
#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }

    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

/// Opening a project that is not there says so in the status bar, titled as no new model, and
/// the project that was open stays, unchanged and saved.
#[test]
fn a_missing_project_is_reported_and_the_open_project_stays() {
    let mut h = harness(&project(), egui::vec2(1200.0, 780.0));
    settle(&mut h);
    let before = h.state().doc.clone();
    let gone = tempfile::tempdir().unwrap().path().join("gone.chad");
    h.input_mut().dropped_files.push(std::sync::Arc::new(Dropped(gone)));
    step_until(&mut h, "the open to fail", |app| app.ui.notice.as_ref().is_some_and(|n| n.error));
    h.run_steps(2);
    let notice = h.state().ui.notice.as_ref().map(|n| n.text.clone()).unwrap_or_default();
    assert!(notice.contains("gone.chad: no such file or folder"), "{notice}");
    assert!(h.query_by_label(chad::editor::train_panel::NEW_MODEL_TITLE).is_none(), "the failed open is titled as a new model");
    assert!(matches!(h.state().ui.dialog, Dialog::None), "no dialog opens for a missing file");
    assert_eq!(h.state().doc, before);
    assert!(!h.state().history.is_dirty(), "the open project is still saved");
}
