//! One pipeline: every method × path kind (linear, footage, manifold, spline, a posed key) ×
//! size (the model's, the viewer's, the source's) drawn through the command line, the editor's
//! preview (its worker) and its export gives the same bytes; where a size cannot draw a segment,
//! all three refuse it there by the same rule, in the same words.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use chad::inbetween::{Method, Structure};
use chad::path::sized::OutputSize;
use chad::path::PathKind;
use chad::project::{segment_specs, Command, ExportSettings, Project};
use chad::worker::{Cancel, Event, ExportJob, Job, Worker};

/// The source's frames: 192 × 128, wider than the model's 128² square.
const SOURCE: (u32, u32) = (192, 128);
/// The viewer's size on screen (another than the model's and the source's).
const VIEW: (u32, u32) = (96, 64);
/// The keys: source frames 2 and 8, five frames apart (four in-betweens).
const KEYS: [(u32, u32); 2] = [(0, 2), (5, 8)];
/// The posed key's handle, in the model's pixels.
const DRAG: ([f32; 2], [f32; 2]) = ([60.0, 64.0], [66.0, 60.0]);

/// Ten frames of a textured blob moving right and down across a 192 × 128 background.
fn wide_folder(dir: &Path) -> PathBuf {
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).expect("folder");
    for i in 0..10u32 {
        let (cx, cy) = (60.0 + 8.0 * f64::from(i), 50.0 + 3.0 * f64::from(i));
        let img = image::RgbImage::from_fn(SOURCE.0, SOURCE.1, |x, y| {
            let (dx, dy) = (f64::from(x) - cx, f64::from(y) - cy);
            let env = (-(dx * dx + dy * dy) / (2.0 * 14.0f64.powi(2))).exp();
            let px = |c: f64| {
                let tex = 0.5 + 0.5 * (0.4 * dx + 0.3 * dy + c).sin() * (0.35 * dy - 0.2 * dx).cos();
                ((0.25 + 0.1 * (f64::from(x) / 40.0).sin() + env * 0.6 * tex) * 255.0).round().clamp(0.0, 255.0) as u8
            };
            image::Rgb([px(0.0), px(1.0), px(2.0)])
        });
        img.save(frames.join(format!("f_{:03}.png", i + 1))).expect("frame");
    }
    frames
}

/// A tiny model of the whole wide frame (`--crop full`), with a generator.
fn trained(dir: &Path, frames: &Path) -> PathBuf {
    let model = dir.join("wide.chad");
    let (f, m) = (frames.to_str().expect("path"), model.to_str().expect("path"));
    let out = common::chad(&[
        "train",
        "--video",
        f,
        "--out",
        m,
        "--crop",
        "full",
        "--z",
        "6",
        "--batch",
        "8",
        "--start-frames",
        "10",
        "--final-epochs",
        "2",
        "--field-res",
        "8",
        "--gan",
        "--quiet",
    ]);
    assert!(out.status.success(), "train: {}", String::from_utf8_lossy(&out.stderr));
    model
}

/// What one channel gave: the in-betweens' RGBA bytes with their size, or why it refused.
type Drawn = Result<Vec<(u32, u32, Vec<u8>)>, String>;

/// The in-betweens written into `folder` (every frame but the first and last, the keys).
fn written(folder: &Path) -> Vec<(u32, u32, Vec<u8>)> {
    let pngs = common::pngs(folder);
    let inner = &pngs[1..pngs.len() - 1];
    inner
        .iter()
        .map(|p| {
            let img = image::open(folder.join(p)).expect("png").to_rgba8();
            (img.width(), img.height(), img.into_raw())
        })
        .collect()
}

/// One configuration: a method (with detail transfer's structure), a path, whether the second
/// key is posed.
#[derive(Debug, Clone, Copy)]
struct Case {
    method: Method,
    structure: Structure,
    path: PathKind,
    posed: bool,
}

/// The document of `case`: the two keys, the second posed where asked, the method and path.
fn project(frames: &Path, model: &Path, case: Case) -> Project {
    let mut doc = Project::new(frames.to_path_buf(), model.to_path_buf(), chad::video::Preprocess::default(), 12.0);
    for (time, source_frame) in KEYS {
        chad::project::apply(&mut doc, &Command::AddKey { time, source_frame }, &Default::default()).expect("key");
    }
    if case.posed {
        let id = doc.keys[1].id;
        let handles = vec![chad::pose::Handle::drag(DRAG.0, DRAG.1)];
        chad::project::apply(&mut doc, &Command::SetPose { id, handles, gesture: None }, &Default::default()).expect("pose");
    }
    doc.synthesis.method = case.method;
    doc.synthesis.structure = case.structure;
    doc.synthesis.path = case.path;
    doc
}

/// Receives events until `done` says so (panics after two minutes).
fn until(w: &Worker, mut done: impl FnMut(&Event) -> bool) -> Vec<Event> {
    let t0 = Instant::now();
    let mut seen = Vec::new();
    loop {
        let left = Duration::from_secs(120).checked_sub(t0.elapsed()).unwrap_or_else(|| panic!("timed out; events: {seen:?}"));
        let e = w.events.recv_timeout(left).unwrap_or_else(|_| panic!("timed out; events: {seen:?}"));
        let stop = done(&e);
        seen.push(e);
        if stop {
            return seen;
        }
    }
}

/// The editor's preview of `doc` with the viewer at `view`: the segment at the viewer's size,
/// or at the model's with why not (the model's size: the first frames sent).
fn preview(w: &Worker, doc: &Project, view: (u32, u32)) -> Drawn {
    let poses = chad::project::pose_table(doc);
    w.send(Job::Render { specs: segment_specs(doc), synthesis: doc.synthesis, focus: 2, poses, view: Some(view) });
    let at_view = |e: &Event| match e {
        Event::Segment { frames, .. } => frames.first().is_some_and(|f| (f.width as u32, f.height as u32) == view),
        Event::ViewRefused { .. } | Event::RenderFailed { .. } => true,
        _ => false,
    };
    let events = until(w, at_view);
    match events.last() {
        Some(Event::Segment { frames, .. }) => Ok(frames.iter().map(|f| (f.width as u32, f.height as u32, f.pixels.clone())).collect()),
        Some(Event::ViewRefused { why, .. }) => Err(why.clone()),
        other => panic!("the preview failed: {other:?}"),
    }
}

/// The editor's export of `doc` at `size` into `folder`.
fn export(w: &Worker, doc: &Project, size: OutputSize, folder: &Path) -> Drawn {
    let job = ExportJob {
        specs: segment_specs(doc),
        synthesis: doc.synthesis,
        first: doc.keys[0].key_ref(),
        poses: chad::project::pose_table(doc),
        folder: folder.to_path_buf(),
        settings: ExportSettings { size, ..ExportSettings::default() },
        fps: 12.0,
        cancel: Cancel::default(),
    };
    w.send(Job::Export(job));
    let events = until(w, |e| matches!(e, Event::Exported { .. } | Event::ExportFailed(_) | Event::Cancelled(_)));
    match events.last() {
        Some(Event::Exported { .. }) => Ok(written(folder)),
        Some(Event::ExportFailed(e)) => Err(e.to_string()),
        other => panic!("the export ended otherwise: {other:?}"),
    }
}

/// `chad interpolate` of `case` at `size` into `folder` (the posed key as the pose file `pose`).
fn command_line(model: &Path, pose: &Path, case: Case, size: &str, folder: &Path) -> Drawn {
    let second = if case.posed { format!("{}@{}", pose.display(), KEYS[1].0) } else { format!("{}@{}", KEYS[1].1, KEYS[1].0) };
    let keys = format!("{}@{},{second}", KEYS[0].1, KEYS[0].0);
    let (method, path) = (case.method.name(), case.path.to_string());
    let structure = if case.structure == Structure::Gan { "gan" } else { "warp" };
    let (m, out) = (model.to_str().expect("path"), folder.to_str().expect("path"));
    let args = [
        "interpolate",
        "--model",
        m,
        "--keys",
        &keys,
        "--method",
        method,
        "--structure",
        structure,
        "--path",
        &path,
        "--size",
        size,
        "--gpu",
        "off",
        "--out",
        out,
    ];
    let run = common::chad(&args);
    if run.status.success() {
        Ok(written(folder))
    } else {
        Err(String::from_utf8_lossy(&run.stderr).into_owned())
    }
}

#[test]
fn every_method_path_and_size_draws_the_same_bytes_on_the_command_line_the_preview_and_the_export() {
    let dir = tempfile::tempdir().expect("dir");
    let frames = wide_folder(dir.path());
    let model = trained(dir.path(), &frames);
    // The pose as a file for the command line: the same handle on the same frame.
    let pose = dir.path().join("pose.json");
    let (from, drag) = (KEYS[1].1.to_string(), format!("{},{}:{},{}", DRAG.0[0], DRAG.0[1], DRAG.1[0], DRAG.1[1]));
    let (m, p) = (model.to_str().expect("path"), pose.to_str().expect("path"));
    let png = dir.path().join("pose.png");
    let run = common::chad(&["pose", "--model", m, "--from", &from, "--drag", &drag, "--save", p, "--out", png.to_str().expect("path")]);
    assert!(run.status.success(), "pose: {}", String::from_utf8_lossy(&run.stderr));

    let w = Worker::spawn(None, false, Arc::new(|| {})).expect("worker");
    w.send(Job::Open { model: model.clone(), source: frames.clone(), cancel: Cancel::default() });
    until(&w, |e| matches!(e, Event::Opened { .. }));

    let sizes = [
        ("model", OutputSize::Model, (128, 128)),
        ("96x64", OutputSize::Size(VIEW.0, VIEW.1), VIEW),
        ("source", OutputSize::Source, SOURCE),
    ];
    let mut cases: Vec<Case> = Vec::new();
    let methods = Method::ALL.map(|m| (m, Structure::Warp));
    for (method, structure) in methods.into_iter().chain([(Method::Detail, Structure::Gan)]) {
        for path in [PathKind::Linear, PathKind::Footage, PathKind::Manifold, PathKind::Spline] {
            cases.push(Case { method, structure, path, posed: false });
        }
        cases.push(Case { method, structure, path: PathKind::Auto, posed: true });
    }
    let mut drawn_at_size = 0;
    for (c, case) in cases.iter().enumerate() {
        let doc = project(&frames, &model, *case);
        for (s, (name, size, view)) in sizes.iter().enumerate() {
            let what = format!("{case:?} at {name}");
            let folder = |channel: &str| dir.path().join(format!("{channel}-{c}-{s}"));
            // The preview first: the export at the model's size writes what it drew.
            let previewed = preview(&w, &doc, *view);
            let exported = export(&w, &doc, *size, &folder("export"));
            let cli = command_line(&model, &pose, *case, name, &folder("cli"));
            match (&cli, &exported, &previewed) {
                (Ok(cli), Ok(exported), Ok(previewed)) => {
                    assert_eq!(cli.len(), 4, "{what}: four in-betweens");
                    assert!(cli.iter().all(|f| (f.0, f.1) == *view), "{what}: drawn at {view:?}");
                    assert!(cli == exported, "{what}: the command line and the export differ");
                    assert!(cli == previewed, "{what}: the command line and the preview differ");
                    drawn_at_size += usize::from(s > 0);
                }
                (Err(cli), Err(exported), Err(why)) => {
                    assert!(s > 0, "{what}: refused at the model's size: {why}");
                    assert!(cli.contains(why.as_str()), "{what}: the command line refuses otherwise: {cli} (the preview: {why})");
                    assert!(exported.contains(why.as_str()), "{what}: the export refuses otherwise: {exported} (the preview: {why})");
                }
                _ => panic!(
                    "{what}: the three disagree: command line {:?}, export {:?}, preview {:?}",
                    cli.as_ref().err(),
                    exported.as_ref().err(),
                    previewed.as_ref().err()
                ),
            }
        }
    }
    // The warp, γ and detail transfer onto either, on a straight path, a footage path and into a
    // posed key, at the viewer's and the source's size.
    assert_eq!(drawn_at_size, 4 * 3 * 2, "what is drawn at a size");
}
