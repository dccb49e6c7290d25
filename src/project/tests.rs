//! The project document's tests: commands, undo, files, settings.

use super::*;

pub(crate) fn sample() -> Project {
    let mut p = Project::new("clip.mp4".into(), "clip.chad".into(), Preprocess::default(), 25.0);
    for (i, (t, f)) in [(0, 10), (12, 40), (30, 90)].into_iter().enumerate() {
        let segment = SegmentChoice::default();
        p.keys.push(KeyFrame { id: KeyId(i as u64 + 1), time: t, source_frame: f, ease: Ease::Linear, pose: Vec::new(), segment });
    }
    p.next_key_id = 4;
    p
}

#[test]
fn times_outside_the_keys_hold_the_nearest_end_key() {
    let p = sample();
    let held = |t| p.held_key(t).map(|(k, edge)| (k.time, edge));
    assert_eq!(held(0), None, "on the first key");
    assert_eq!(held(5), None, "between keys");
    assert_eq!(held(30), None, "on the last key");
    assert_eq!(held(31), Some((30, Edge::AfterLast)));
    let mut late = sample();
    late.keys.remove(0);
    assert_eq!(late.held_key(0).map(|(k, e)| (k.time, e)), Some((12, Edge::BeforeFirst)));
    assert_eq!(late.held_key(11).map(|(k, e)| (k.time, e)), Some((12, Edge::BeforeFirst)));
    assert_eq!(late.held_key(12).map(|(k, _)| k.time), None);
    assert_eq!(Edge::BeforeFirst.to_string(), "before the first key");
    late.keys.clear();
    assert!(late.held_key(0).is_none());
}

#[test]
fn save_load_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.chad");
    let mut p = sample();
    p.source = dir.path().join("clip.mp4");
    p.model = PathBuf::from("/elsewhere/clip.chad");
    p.save(&path).unwrap();
    assert_eq!(Project::load(&path).unwrap(), p);
    // In the file: the clip beside the project relative, the model elsewhere absolute.
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!((v["source"].as_str(), v["model"].as_str()), (Some("clip.mp4"), Some("/elsewhere/clip.chad")));
    assert_eq!(sniff(&path), FileKind::Project);
    assert!(std::fs::read_dir(dir.path()).unwrap().count() == 1, "no temporary file left behind");
}

#[test]
fn a_segments_own_choices_survive_save_and_reopen_and_undo() {
    use crate::project::command::{Bounds, Command};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.chad");
    let mut p = sample();
    let mut history = History::default();
    let choice = SegmentChoice { path: Some(PathKind::Footage), method: Some(Method::Crossfade), via: vec![60, 20], directness: 50 };
    history.apply(&mut p, &Command::SetSegment { id: KeyId(2), segment: choice.clone() }, &Bounds::default()).unwrap();
    p.save(&path).unwrap();
    let reopened = Project::load(&path).unwrap();
    assert_eq!(reopened.keys, p.keys);
    assert_eq!(reopened.key(KeyId(2)).unwrap().segment, choice);
    // In the file, under the key that starts the segment; keys without choices carry none.
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["keys"][1]["segment"]["via"], serde_json::json!([60, 20]));
    assert_eq!(v["keys"][1]["segment"]["path"], "footage");
    assert!(v["keys"][0].get("segment").is_none());
    assert!(history.undo(&mut p));
    assert!(p.key(KeyId(2)).unwrap().segment.is_default());
    assert!(history.redo(&mut p));
    assert_eq!(p.key(KeyId(2)).unwrap().segment, choice);
    // A file from before segment choices opens with none.
    let mut old: serde_json::Value = serde_json::to_value(sample()).unwrap();
    old["keys"][1].as_object_mut().unwrap().remove("segment");
    std::fs::write(&path, old.to_string()).unwrap();
    assert!(Project::load(&path).unwrap().keys.iter().all(|k| k.segment.is_default()));
}

#[test]
fn other_versions_and_files_are_refused_with_their_own_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.chad");
    let mut v: serde_json::Value = serde_json::to_value(sample()).unwrap();
    v["version"] = 7.into();
    std::fs::write(&path, v.to_string()).unwrap();
    assert!(matches!(Project::load(&path), Err(ProjectError::Version { found: 7, .. })));
    std::fs::write(&path, "{\"format\": \"something-else\"}").unwrap();
    assert!(matches!(Project::load(&path), Err(ProjectError::NotAProject { .. })));
    std::fs::write(&path, "not json").unwrap();
    assert!(matches!(Project::load(&path), Err(ProjectError::NotAProject { .. })));
    let mut bad = sample();
    bad.keys.swap(0, 1);
    std::fs::write(&path, serde_json::to_string(&bad).unwrap()).unwrap();
    let err = Project::load(&path).unwrap_err().to_string();
    assert!(err.contains("out of order"), "{err}");
}

/// What the editor's commands would never let in cannot come in through a file either: an
/// export prefix that climbs out of the export folder, a padding of a million digits, a
/// number too large for an f32 (read as an infinity).
#[test]
fn a_file_cannot_hold_what_the_commands_refuse() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.chad");
    let refused = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = serde_json::to_value(sample()).unwrap();
        edit(&mut v);
        std::fs::write(&path, v.to_string()).unwrap();
        Project::load(&path).unwrap_err().to_string()
    };
    assert!(refused(&|v| v["export"]["prefix"] = "../../elsewhere/f".into()).contains("path separator"));
    assert!(refused(&|v| v["export"]["padding"] = 1_000_000.into()).contains("padding is at most 9"));
    let infinite = refused(&|v| v["synthesis"]["alpha"] = serde_json::json!(1e39));
    assert!(infinite.contains("α and β finite"), "{infinite}");
    let handle = serde_json::json!([{ "from": [1e39, 2.0], "to": [3.0, 4.0] }]);
    assert!(refused(&|v| v["keys"][1]["pose"] = handle.clone()).contains("keyframe at time 12"));
    // The same file with sound values loads.
    let mut v = serde_json::to_value(sample()).unwrap();
    v["keys"][1]["pose"] = serde_json::json!([{ "from": [1.0, 2.0], "to": [3.0, 4.0] }]);
    std::fs::write(&path, v.to_string()).unwrap();
    assert_eq!(Project::load(&path).unwrap().keys[1].pose.len(), 1);
}

/// A file of the last build before settings versions (commit 13fdeff: no
/// `settings_version`, flat warp options, its own path) opens with the settings it was saved
/// with, in the current layout, and is saved again under the current settings version.
#[test]
fn a_project_without_a_settings_version_opens_as_it_was_saved() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.chad");
    let mut v: serde_json::Value = serde_json::to_value(sample()).unwrap();
    let fields = v.as_object_mut().unwrap();
    fields.remove("settings_version");
    fields["synthesis"] = serde_json::json!({
        "method": "warp", "path": "linear", "lambda": 0.2, "alpha": 1.0, "beta": 1.0, "k": 4, "align": "manifold",
        "structure": "warp",
        "warp": {
            "motion": "flow", "refine": true, "trusted": false, "sampling": "bspline", "visibility": false,
            "pixel_trust": false, "refiner": true, "keep_texture": true, "splat": false, "fallback": true,
            "key_flow": "fine", "tangents": true
        }
    });
    std::fs::write(&path, v.to_string()).unwrap();
    let p = Project::load(&path).unwrap();
    assert_eq!((p.settings_version, p.synthesis.path), (SETTINGS_VERSION, PathKind::Linear));
    let flow = crate::inbetween::warp::FlowMotion { key_flow: crate::inbetween::warp::KeyFlow::Fine, splat: false, ..Default::default() };
    assert_eq!(p.synthesis.warp, WarpOptions { motion: crate::inbetween::warp::Motion::Flow(flow), ..WarpOptions::default() });
    p.save(&path).unwrap();
    let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(saved["settings_version"], SETTINGS_VERSION);
    assert_eq!(saved["synthesis"]["warp"]["motion"]["flow"]["key_flow"], "fine");
    assert_eq!(Project::load(&path).unwrap(), p);
    // Settings of a later version than this build reads are refused, saying so.
    let mut newer = saved;
    newer["settings_version"] = (SETTINGS_VERSION + 1).into();
    std::fs::write(&path, newer.to_string()).unwrap();
    let err = Project::load(&path).unwrap_err();
    assert!(matches!(err, ProjectError::Settings { source: SettingsError::Newer(_), .. }), "{err}");
}

#[test]
fn a_project_moved_with_its_clip_still_finds_it() {
    let root = tempfile::tempdir().unwrap();
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    std::fs::create_dir_all(a.join("media")).unwrap();
    let mut p = sample();
    p.source = a.join("media/clip.mp4");
    p.model = a.join("media/clip.chad");
    p.save(&a.join("p.chad")).unwrap();
    std::fs::rename(&a, &b).unwrap();
    let moved = Project::load(&b.join("p.chad")).unwrap();
    assert_eq!((moved.source, moved.model), (b.join("media/clip.mp4"), b.join("media/clip.chad")));
}

#[test]
fn relative_paths_resolve_against_the_project_folder() {
    let p = sample();
    assert_eq!(p.resolve(Some(Path::new("/a/b/p.chad")), &p.source), PathBuf::from("/a/b/clip.mp4"));
    assert_eq!(p.resolve(None, &p.source), PathBuf::from("clip.mp4"));
    assert_eq!(p.resolve(Some(Path::new("/a/p.chad")), Path::new("/abs/m.chad")), PathBuf::from("/abs/m.chad"));
}

/// A new project exports at the source's size; one saved before export sizes existed keeps
/// exporting the model's squares, as the build that wrote it did; a size saved is read back.
#[test]
fn an_export_size_is_the_sources_for_a_new_project_and_the_models_for_an_old_file() {
    use crate::path::sized::OutputSize;
    assert_eq!(sample().export.size, OutputSize::Source);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.chad");
    let mut v: serde_json::Value = serde_json::to_value(sample()).unwrap();
    v["export"].as_object_mut().unwrap().remove("size");
    std::fs::write(&path, v.to_string()).unwrap();
    assert_eq!(Project::load(&path).unwrap().export.size, OutputSize::Model);
    let mut p = sample();
    p.export.size = OutputSize::Size(640, 360);
    p.save(&path).unwrap();
    assert_eq!(Project::load(&path).unwrap().export.size, OutputSize::Size(640, 360));
}
