//! The editor and the artist's own files, driven through egui_kittest: a new video starts a
//! new, untitled project (the open one offered for saving first, nothing of it left on screen,
//! also after training is cancelled) and status texts never overlap; a recovered autosave is
//! unsaved until saved, and Save asks for a file for it; without the desktop's file dialog
//! the editor's own opens and saves, and a cancel is told from a failure; the new model's
//! file is beside the project or in the data folder, and one that cannot be written stops
//! Train with the reason; the new-model dialog adds takes, refuses one of another frame size,
//! and trains on a takes file of them beside the model.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]
// Helpers of the tests: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use chad::editor::desktop::Desktop;
use chad::editor::dialogs::Pick;
use chad::editor::state::{Dialog, Leave, TakeProbe};
use chad::editor::{Action, EditorApp, EditorOptions};
use chad::project::{Command, Project};
use chad::video::Preprocess;
use egui::accesskit::Role;
use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;

/// A project on the editor fixture with keys at times 0 and 8 showing source frames 1 and 10.
fn project() -> Project {
    let (frames, model) = common::editor_fixture();
    let mut p = Project::new(frames.clone(), model.clone(), Preprocess::default(), 12.0);
    let b = chad::project::command::Bounds::default();
    chad::project::apply(&mut p, &Command::AddKey { time: 0, source_frame: 1 }, &b).unwrap();
    chad::project::apply(&mut p, &Command::AddKey { time: 8, source_frame: 10 }, &b).unwrap();
    p
}

/// The editor on `doc`, saved in a folder of its own, with `config_dir` as its config folder.
fn harness(doc: &Project, config_dir: Option<PathBuf>) -> Harness<'static, EditorApp> {
    let dir = tempfile::tempdir().unwrap().keep();
    let path = dir.join("test.chad");
    doc.save(&path).unwrap();
    Harness::builder().with_size(egui::vec2(1200.0, 780.0)).wgpu().build_eframe(move |cc| {
        EditorApp::new(cc, EditorOptions { open: Some(path), config_dir, automation: None, gpu: None, no_vsync: false })
    })
}

/// Steps the UI until `done`, failing after `secs`.
fn step_until(h: &mut Harness<'_, EditorApp>, what: &str, secs: u64, done: impl Fn(&EditorApp) -> bool) {
    let t0 = Instant::now();
    while !done(h.state()) {
        h.step();
        assert!(t0.elapsed() < Duration::from_secs(secs), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
    h.run_steps(1);
}

/// Steps the UI until the project is loaded and every segment is on screen.
fn settle(h: &mut Harness<'_, EditorApp>) {
    step_until(h, "the editor to settle", 120, |app| {
        if let Some(n) = app.ui.notice.as_ref().filter(|n| n.error) {
            panic!("editor error: {}", n.text);
        }
        app.ui.loaded.is_some() && app.is_idle()
    });
    h.run_steps(2);
}

/// Six frames of a blob other than the fixture's, in `parent/frames`.
fn other_clip(parent: &Path) -> PathBuf {
    common::blob_folder(parent, 128, 6, (80.0, 40.0), (-3.0, 4.0)).unwrap()
}

/// Names the new model's file in the new-model dialog and waits until its folder is checked.
fn choose_model_out(h: &mut Harness<'_, EditorApp>, path: PathBuf) {
    h.state_mut().act(Action::ModelOut(path));
    step_until(h, "the model's folder checked", 30, |app| matches!(&app.ui.dialog, Dialog::NewModel(nm) if nm.out_check.is_some()));
}

/// The new-model dialog's model file and whether it can be written.
fn model_out(app: &EditorApp) -> (String, Option<Result<(), String>>) {
    let Dialog::NewModel(nm) = &app.ui.dialog else { panic!("no new-model dialog") };
    (nm.out.clone(), nm.out_check.clone().map(|(_, a)| a.map_err(|e| e.to_string())))
}

fn new_model_shown(app: &EditorApp) -> bool {
    matches!(&app.ui.dialog, Dialog::NewModel(nm) if nm.first.is_some())
}

/// Nothing of an earlier project on screen: no keys, no messages, no pictures, no model.
fn nothing_of_the_old_project(app: &EditorApp, clip_len: Option<usize>) {
    assert!(app.doc.keys.is_empty(), "keys of the old project: {:?}", app.doc.keys);
    assert!(app.ui.notice.as_ref().is_none_or(|n| !n.error), "an error of the old project: {:?}", app.ui.notice);
    assert!(app.ui.segments.is_empty() && app.ui.last_output.is_none(), "pictures of the old project");
    assert!(app.ui.status.values().all(|s| !matches!(s, chad::editor::state::SegmentStatus::Failed(_))));
    match clip_len {
        None => assert!(app.ui.loaded.is_none(), "the old project's model and clip are still loaded"),
        Some(n) => {
            let loaded = app.ui.loaded.as_ref().expect("the new clip");
            assert_eq!(loaded.clip.len(), n, "another clip than the new video's");
            assert!(loaded.model.is_none(), "a model before the new video's first checkpoint");
        }
    }
}

#[test]
fn a_new_video_starts_a_new_untitled_project_after_offering_to_save_the_open_one() {
    let dir = tempfile::tempdir().unwrap();
    let clip = other_clip(dir.path());
    let mut h = harness(&project(), None);
    settle(&mut h);
    assert!(!h.state().ui.segments.is_empty() && h.state().ui.last_output.is_some(), "the old project is on screen");
    h.state_mut().command(&Command::AddKey { time: 20, source_frame: 4 });
    let edited = h.state().doc.clone();
    let own_file = h.state().doc_path.clone().unwrap();
    h.state_mut().act(Action::OpenPath(clip.clone()));
    step_until(&mut h, "the unsaved-changes question", 30, |app| matches!(app.ui.dialog, Dialog::Unsaved(Leave::NewVideo(_))));
    assert_eq!(h.state().doc, edited, "the open project changed before the question was answered");
    h.get_by_label("Save").click();
    step_until(&mut h, "the new-model dialog", 30, new_model_shown);
    assert_eq!(Project::load(&own_file).unwrap().keys, edited.keys, "the open project was not saved first");
    let app = h.state();
    assert!(app.doc_path.is_none() && app.title().starts_with("Untitled"), "{}", app.title());
    assert_eq!(app.doc.source, clip);
    nothing_of_the_old_project(app, None);
    // Train (into this test's folder): the new clip comes, alone, and nothing of the old
    // project with it.
    choose_model_out(&mut h, dir.path().join("new.model.chad"));
    h.get_by_label("Train").click();
    step_until(&mut h, "the new clip", 60, |app| app.ui.loaded.is_some());
    h.run_steps(2);
    nothing_of_the_old_project(h.state(), Some(6));
    // A long message is cut short beside the status bar's facts, never drawn under them.
    h.state_mut().ui.error(format!("a long message {}", "that goes on and on ".repeat(30)), None);
    h.run_steps(2);
    let waiting = h.get_by_label("waiting for the model: far keys, poses, detail").rect();
    let message = h.get_by_label_contains("a long message").rect();
    assert!(!message.intersects(waiting), "the message {message:?} is drawn over {waiting:?}");
    h.state_mut().ui.notice = None;
    // Cancel training: still nothing of the old project.
    h.state_mut().act(Action::CancelTraining);
    step_until(&mut h, "training to stop", 120, |app| !app.ui.train.running);
    h.run_steps(3);
    nothing_of_the_old_project(h.state(), Some(6));
}

#[test]
fn a_recovered_autosave_is_unsaved_until_saved() {
    let config = tempfile::tempdir().unwrap();
    let mut autosaved = project();
    autosaved.fps = 30.0;
    autosaved.save(&config.path().join("autosave.chad")).unwrap();
    let mut h = harness(&project(), Some(config.path().to_path_buf()));
    settle(&mut h);
    assert!(!h.state().title().starts_with('●'));
    h.state_mut().act(Action::RecoverAutosave);
    step_until(&mut h, "the recovered project", 30, |app| app.doc.fps == 30.0);
    settle(&mut h);
    assert!(h.state().history.is_dirty() && h.state().title().starts_with('●'), "{}", h.state().title());
    // Quitting asks first.
    h.input_mut().viewports.entry(egui::ViewportId::ROOT).or_default().events.push(egui::ViewportEvent::Close);
    h.step();
    assert!(matches!(h.state().ui.dialog, Dialog::Unsaved(Leave::Close)));
    let commands = &h.output().viewport_output[&egui::ViewportId::ROOT].commands;
    assert!(commands.contains(&egui::ViewportCommand::CancelClose), "{commands:?}");
    // It has no file yet: Save asks for one (here in the editor's own dialog), writes it, and
    // then closes.
    h.state_mut().dialogs.desktop = Desktop::InApp;
    h.run_steps(1);
    h.get_by_label("Save").click();
    // (The closing modal fades for a few frames before the window under it is seen.)
    h.run_steps(6);
    let path = config.path().join("recovered.chad");
    type_path(&mut h, &path.display().to_string());
    h.get_by_role_and_label(Role::Button, "Save").click();
    step_until(&mut h, "the save", 30, |app| app.close_now || !app.history.is_dirty());
    assert_eq!(Project::load(&path).unwrap().fps, 30.0);
    h.run_steps(2);
    assert!(h.state().doc_path.as_deref() == Some(path.as_path()) && !h.state().title().starts_with('●'));
}

/// Types `text` into the in-app file dialog's path field, in place of what it holds.
fn type_path(h: &mut Harness<'_, EditorApp>, text: &str) {
    h.get_by_role_and_label(Role::TextInput, "Path").focus();
    h.run_steps(1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.run_steps(1);
    h.get_by_role_and_label(Role::TextInput, "Path").type_text(text);
    h.run_steps(2);
}

#[test]
fn without_a_desktop_dialog_the_editors_own_opens_and_saves_and_a_cancel_is_told_from_a_failure() {
    let dir = tempfile::tempdir().unwrap();
    let mut other = project();
    other.fps = 30.0;
    other.save(&dir.path().join("other.chad")).unwrap();
    let mut h = harness(&project(), None);
    settle(&mut h);
    // No native dialog pops up in a test: a pick opens the editor's own.
    h.state_mut().dialogs.desktop = Desktop::InApp;
    // The desktop's dialog could not be shown (what the dialog thread answers then): the
    // editor's own opens, and the status bar says so.
    h.state_mut().act(Action::PickFailed { pick: Pick::SaveProject, why: "no XDG desktop portal".into() });
    h.run_steps(2);
    let failed = h.state().ui.notice.clone().expect("a message").text;
    assert!(failed.contains("could not be shown") && failed.contains("no XDG desktop portal"), "{failed}");
    let saved = dir.path().join("saved.chad");
    type_path(&mut h, &saved.display().to_string());
    h.get_by_role_and_label(Role::Button, "Save").click();
    step_until(&mut h, "the save", 30, |app| app.doc_path.as_deref() == Some(saved.as_path()) && !app.history.is_dirty());
    assert_eq!(Project::load(&saved).unwrap(), h.state().doc);
    // Open: Tab completes the typed name from the folder's entries, Open opens it.
    h.state_mut().act(Action::Pick(Pick::Open));
    h.run_steps(2);
    type_path(&mut h, &format!("{}{}oth", dir.path().display(), std::path::MAIN_SEPARATOR));
    h.key_press(egui::Key::Tab);
    h.run_steps(2);
    let typed = h.state().dialogs.in_app.as_ref().expect("the dialog").path.clone();
    assert_eq!(PathBuf::from(&typed), dir.path().join("other.chad"));
    h.get_by_role_and_label(Role::Button, "Open").click();
    step_until(&mut h, "the other project", 30, |app| app.doc.fps == 30.0);
    settle(&mut h);
    // Cancel says it was cancelled, not that it failed.
    h.state_mut().act(Action::Pick(Pick::Open));
    h.run_steps(2);
    h.get_by_role_and_label(Role::Button, "Cancel").click();
    h.run_steps(2);
    assert!(h.state().dialogs.in_app.is_none());
    let cancelled = h.state().ui.notice.clone().expect("a message").text;
    assert!(cancelled.contains("cancelled") && !cancelled.contains("could not"), "{cancelled}");
}

#[test]
fn the_new_models_file_is_beside_the_project_or_in_the_data_folder_and_an_unwritable_one_stops_train() {
    let dir = tempfile::tempdir().unwrap();
    let clip = other_clip(dir.path());
    let mut h = harness(&project(), None);
    settle(&mut h);
    let project_dir = h.state().doc_path.as_deref().and_then(Path::parent).unwrap().to_path_buf();
    h.state_mut().act(Action::OpenPath(clip.clone()));
    step_until(&mut h, "the new-model dialog", 30, new_model_shown);
    step_until(&mut h, "the folder checked", 30, |app| model_out(app).1.is_some());
    assert_eq!(model_out(h.state()), (project_dir.join("frames.model.chad").display().to_string(), Some(Ok(()))));
    // The project is untitled now: a video opened from it trains into the data folder.
    h.state_mut().act(Action::OpenPath(clip));
    step_until(&mut h, "the new-model dialog", 30, |app| new_model_shown(app) && model_out(app).0.contains("models"));
    let data = chad::editor::config::data_dir().expect("a data folder").join("models").join("frames.model.chad");
    assert_eq!(PathBuf::from(model_out(h.state()).0), data);
    // A folder that takes no file is said before training, and Train waits for another.
    if cfg!(target_os = "linux") {
        choose_model_out(&mut h, PathBuf::from("/proc/chad-models/clip.model.chad"));
        let why = model_out(h.state()).1.expect("checked").expect_err("/proc takes no file");
        assert!(why.contains("/proc") && why.contains("choose another folder"), "{why}");
        h.run_steps(2);
        assert!(h.get_by_label("Train").accesskit_node().is_disabled(), "Train is possible into a folder that cannot be written");
        h.get_by_label_contains("cannot write in /proc");
        choose_model_out(&mut h, dir.path().join("m.model.chad"));
        h.run_steps(2);
        assert!(!h.get_by_label("Train").accesskit_node().is_disabled());
    }
}

#[test]
fn the_new_model_dialog_adds_takes_refuses_one_of_another_size_and_trains_on_a_takes_file_of_them() {
    let dir = tempfile::tempdir().unwrap();
    let folder = |name: &str, res: usize| {
        std::fs::create_dir_all(dir.path().join(name)).unwrap();
        common::blob_folder(&dir.path().join(name), res, 4, (20.0, 20.0), (2.0, 1.0)).unwrap()
    };
    let (first, second, other) = (folder("a", 64), folder("b", 64), folder("c", 48));
    let mut h = harness(&project(), None);
    settle(&mut h);
    h.state_mut().dialogs.desktop = Desktop::InApp;
    h.state_mut().act(Action::OpenPath(first.clone()));
    step_until(&mut h, "the new-model dialog", 30, new_model_shown);
    choose_model_out(&mut h, dir.path().join("actor.model.chad"));
    let takes = |app: &EditorApp| match &app.ui.dialog {
        Dialog::NewModel(nm) => nm.takes.len(),
        _ => 0,
    };
    let add_take = |h: &mut Harness<'_, EditorApp>, take: &Path| {
        let before = takes(h.state());
        h.get_by_label("Add a take…").click();
        h.run_steps(4);
        type_path(h, &take.display().to_string());
        h.get_by_role_and_label(Role::Button, "Open").click();
        // Listed, then probed: under load the take may reach the list some frames after the click.
        step_until(h, "the take probed", 30, |app| {
            takes(app) > before && matches!(&app.ui.dialog, Dialog::NewModel(nm) if nm.takes.iter().all(|t| t.probe != TakeProbe::Probing))
        });
        h.run_steps(2);
    };
    // A take of another frame size is listed, and refused by name before training.
    add_take(&mut h, &other);
    h.get_by_label("take 2");
    h.get_by_label_contains("48×48, 4 frames");
    h.get_by_label_contains("is 48×48, take 1 is 64×64: the takes of one model share a frame size");
    assert!(h.get_by_label("Train").accesskit_node().is_disabled(), "Train is possible with takes of two sizes");
    // Removed, the right one added: both listed, and Train trains on a takes file of them.
    h.get_by_label("Remove").click();
    h.run_steps(2);
    add_take(&mut h, &second);
    // Take 2 listed, probed at take 1's size (by the dialog's state: how many of the rows'
    // texts reach the accessibility tree depends on the room the dialog has).
    let listed = |app: &EditorApp| {
        matches!(&app.ui.dialog, Dialog::NewModel(nm) if nm.takes.len() == 1 && nm.takes[0].path == second
            && matches!(nm.takes[0].probe, TakeProbe::Probed { width: 64, height: 64, frames: Some(4), .. }))
    };
    assert!(listed(h.state()), "take 2 is not listed at take 1's size");
    h.get_by_label("take 2");
    h.get_by_label_contains("2 takes of one character, trained as one model, 8 frames in all");
    assert!(h.query_by_label_contains("share a frame size").is_none());
    h.get_by_label("Train").click();
    step_until(&mut h, "the clip of both takes", 60, |app| app.ui.loaded.is_some());
    let list = dir.path().join("actor.model.takes");
    assert_eq!(chad::video::read_takes(&list).unwrap(), [first, second], "the takes file beside the model");
    let app = h.state();
    assert_eq!(app.doc.source, list, "the project's source is not the takes file");
    let clip = &app.ui.loaded.as_ref().unwrap().clip;
    assert_eq!((clip.source.path.as_path(), clip.len(), clip.segment_ranges().len()), (list.as_path(), 8, 2));
    h.state_mut().act(Action::CancelTraining);
    step_until(&mut h, "training to stop", 120, |app| !app.ui.train.running);
}
