//! Scripted runs of the real window: `--screenshot PATH` (wait until the project is on screen,
//! save a screenshot, exit) and `--bench KIND` (drive the editor for a number of frames and print
//! the UI frame-time percentiles — the figures of the editor's issue).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::actions::Action;
use super::EditorApp;
use crate::inbetween::Method;
use crate::pixels::Rgba;
use crate::project::Command;
use crate::worker::FileJob;

/// What a benchmark run does while it measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchKind {
    /// Moves the source viewer one frame per UI frame.
    Scrub,
    /// Plays the animation.
    Play,
    /// Plays while a (quick) training job runs on the demo clip.
    Train,
    /// Switches to detail transfer and changes λ every few frames.
    Lambda,
    /// `chad edit VIDEO --bench first`: chooses the new-model dialog's crop as it opens, then
    /// places two keys a few frames apart and a third 200 frames beyond as soon as the clip
    /// is decoded, and prints the seconds from the crop being chosen to the first in-between on
    /// screen, and to the far segment's middle in-between on screen (both drawn before the
    /// model exists, the far one from the footage on the PCA's codes).
    First,
    /// Exports the project at its export size (the source's, for a new project) into the
    /// scratch folder while the animation plays, and prints the seconds, the files and their
    /// size once it is written.
    Export,
}

/// A scripted run.
#[derive(Debug, Clone)]
pub struct Automation {
    pub screenshot: Option<PathBuf>,
    pub bench: Option<BenchKind>,
    /// Frames to measure.
    pub frames: usize,
    /// Where a training bench writes its model.
    pub scratch: PathBuf,
    started: Instant,
    ready_frames: usize,
    measuring: Option<Measure>,
    shot: Shot,
    /// The `first` benchmark's run, from the moment the crop was chosen.
    first: Option<FirstRun>,
}

/// How far the `first` benchmark has come.
#[derive(Debug, Clone)]
struct FirstRun {
    chosen: Instant,
    /// Seconds from the crop to the decoded clip (the keys are placed then).
    decoded: Option<f64>,
    /// The output time of the in-between looked at.
    at: u32,
    /// Seconds from the crop to the near in-between on screen; the playhead then moves to
    /// `far`, the far segment's middle in-between (`None`: the clip is too short for one).
    near: Option<f64>,
    far: Option<u32>,
    /// Source frames between the second and third keys.
    far_frames: u32,
}

/// Source frames between the second and third keys of the `first` benchmark (fewer on a clip
/// too short for them, as long as the keys stay farther apart than `auto`'s reach).
pub const FAR: u32 = 200;

/// Where the screenshot is.
#[derive(Debug, Clone, Default)]
enum Shot {
    #[default]
    NotAsked,
    /// Asked of the renderer; the slot its callback fills.
    Asked(Arc<Mutex<Option<Arc<egui::ColorImage>>>>),
    /// Being written on the `chad-files` thread.
    Writing,
    /// Written (its path), or why not.
    Written(Result<PathBuf, crate::worker::JobError>),
}

#[derive(Debug, Clone)]
struct Measure {
    first_ui: usize,
    first_cpu: usize,
    first_lambda: usize,
    last_frame: Instant,
    intervals_ms: Vec<f64>,
    done: usize,
}

impl Automation {
    pub fn new(screenshot: Option<PathBuf>, bench: Option<BenchKind>, frames: usize, scratch: PathBuf) -> Self {
        Self {
            screenshot,
            bench,
            frames,
            scratch,
            started: Instant::now(),
            ready_frames: 0,
            measuring: None,
            shot: Shot::NotAsked,
            first: None,
        }
    }

    /// The answer of the screenshot's file job.
    pub fn screenshot_written(&mut self, result: Result<PathBuf, crate::worker::JobError>) {
        self.shot = Shot::Written(result);
    }
}

/// Nearest-rank percentile of `v` (sorted copy).
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * s.len() as f64).ceil().max(1.0) as usize;
    s[rank.min(s.len()) - 1]
}

const READY_TIMEOUT: Duration = Duration::from_secs(300);

/// Runs one frame of the script; returns the script to keep running (or `None` when done).
pub fn step(app: &mut EditorApp, mut a: Automation, ctx: &egui::Context) -> Option<Automation> {
    ctx.request_repaint();
    if a.bench == Some(BenchKind::First) {
        return first_inbetween(app, a, ctx);
    }
    let ready = app.ui.loaded.is_some() && app.is_idle();
    if !ready && a.measuring.is_none() && a.started.elapsed() < READY_TIMEOUT {
        return Some(a);
    }
    a.ready_frames += 1;
    if a.ready_frames < 3 {
        return Some(a);
    }
    if a.screenshot.is_some() {
        if !screenshot(app, &mut a, ctx) {
            return Some(a);
        }
        if a.bench.is_none() {
            close(app, ctx);
            return None;
        }
        a.screenshot = None;
    }
    let kind = a.bench?;
    if kind == BenchKind::Export && a.measuring.is_some() {
        return exported(app, a, ctx);
    }
    let Some(m) = a.measuring.as_mut() else {
        start(app, kind, &a);
        a.measuring = Some(Measure {
            first_ui: app.ui.timings.ui_ms.len(),
            first_cpu: app.ui.timings.frame_cpu_ms.len(),
            first_lambda: app.ui.timings.lambda_ms.len(),
            last_frame: Instant::now(),
            intervals_ms: Vec::new(),
            done: 0,
        });
        return Some(a);
    };
    if kind == BenchKind::Train && app.ui.train.step == 0 {
        // Measure while training steps run, not while the clip is decoded.
        m.first_ui = app.ui.timings.ui_ms.len();
        m.first_cpu = app.ui.timings.frame_cpu_ms.len();
        m.last_frame = Instant::now();
        return Some(a);
    }
    m.intervals_ms.push(m.last_frame.elapsed().as_secs_f64() * 1e3);
    m.last_frame = Instant::now();
    m.done += 1;
    match kind {
        BenchKind::Scrub => {
            // Frame after frame the clip has (take after take), and round again.
            if let Some(l) = app.ui.loaded.as_ref() {
                let next = l.step(app.ui.scrub, 1);
                app.ui.scrub = if next == app.ui.scrub { l.frame_at(0) } else { next };
            }
        }
        BenchKind::Lambda if m.done % 15 == 0 => {
            let mut s = app.doc.synthesis;
            s.lambda = if s.lambda > 0.5 { 0.1 } else { 1.0 };
            app.push(Command::SetSynthesis { synthesis: s, gesture: None });
        }
        _ => {}
    }
    if m.done < a.frames {
        return Some(a);
    }
    report(app, kind, m);
    app.worker.train_control.cancel();
    close(app, ctx);
    None
}

/// One frame of the `first` benchmark ([`BenchKind::First`]).
fn first_inbetween(app: &mut EditorApp, mut a: Automation, ctx: &egui::Context) -> Option<Automation> {
    let give_up = |why: String| -> Option<Automation> {
        eprintln!("error: --bench first: {why}");
        std::process::exit(1);
    };
    if a.started.elapsed() > READY_TIMEOUT {
        return give_up(format!("nothing on screen after {} s", READY_TIMEOUT.as_secs()));
    }
    let Some(run) = a.first.as_mut() else {
        // The crop is chosen (the dialog's default) once the dialog shows the video's first frame.
        match &app.ui.dialog {
            super::state::Dialog::NewModel(nm) if nm.first.is_some() => {
                app.act(Action::StartTraining);
                a.first = Some(FirstRun { chosen: Instant::now(), decoded: None, at: 4, near: None, far: None, far_frames: 0 });
            }
            super::state::Dialog::NewModel(_) => {}
            _ if app.ui.notice.as_ref().is_some_and(|n| n.error) => {
                return give_up(app.ui.notice.as_ref().map_or_else(String::new, |n| n.text.clone()));
            }
            _ => return give_up("open a video: chad edit VIDEO --bench first".into()),
        }
        return Some(a);
    };
    let Some(loaded) = app.ui.loaded.as_ref() else { return Some(a) };
    if run.decoded.is_none() {
        run.decoded = Some(run.chosen.elapsed().as_secs_f64());
        // Two keys a few frames apart, and the playhead on an in-between between them; a third
        // key FAR frames on, 24 output frames later (positions among the frames read, so that
        // they are frames of the clip, take after take).
        let first = loaded.frame_at(0);
        let second = loaded.frame_at(12);
        let third = loaded.frame_at(12 + FAR as usize);
        let apart = loaded.position(third) - loaded.position(second);
        app.push(Command::AddKey { time: 0, source_frame: first });
        app.push(Command::AddKey { time: 2 * run.at, source_frame: second });
        if apart > crate::path::footage::REACH {
            app.push(Command::AddKey { time: 2 * run.at + 24, source_frame: third });
            run.far = Some(2 * run.at + 12);
            run.far_frames = apart as u32;
        }
        app.ui.playhead = run.at;
        return Some(a);
    }
    let at = if run.near.is_none() { run.at } else { run.far.unwrap_or(run.at) };
    let spec = crate::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(at));
    match spec.map(|s| app.ui.status.get(&s.key).cloned()) {
        Some(Some(super::state::SegmentStatus::Failed(why))) => return give_up(format!("the in-between failed: {why}")),
        // The near one needs nothing but the keys; the far one waits seconds for the codes.
        Some(Some(super::state::SegmentStatus::Waiting(why))) if run.near.is_none() => {
            return give_up(format!("the in-between waits: {why}"));
        }
        _ => {}
    }
    if super::textures::output_texture(app, ctx, at).is_none() {
        return Some(a);
    }
    if run.near.is_none() {
        run.near = Some(run.chosen.elapsed().as_secs_f64());
        if let Some(far) = run.far {
            app.ui.playhead = far;
            return Some(a);
        }
    }
    let far = run.far.map_or_else(|| "null".to_string(), |_| format!("{:.3}", run.chosen.elapsed().as_secs_f64()));
    println!(
        "{{\"bench\": \"First\", \"decoded_s\": {:.3}, \"first_inbetween_s\": {:.3}, \"far_inbetween_s\": {far}, \"far_frames\": {}, \"model\": {}, \"checkpoints\": {}}}",
        run.decoded.unwrap_or_default(),
        run.near.unwrap_or_default(),
        run.far_frames,
        app.ui.loaded.as_ref().is_some_and(|l| l.model.is_some()),
        app.ui.train.checkpoints,
    );
    app.worker.train_control.cancel();
    close(app, ctx);
    None
}

/// One frame of the `export` benchmark once the export is asked for: when it is written, its
/// seconds, files and frame size as one JSON line (the files are left in the scratch folder).
fn exported(app: &mut EditorApp, a: Automation, ctx: &egui::Context) -> Option<Automation> {
    if app.ui.running.iter().any(|r| r.task == crate::worker::Task::Export) {
        return Some(a);
    }
    let started = a.measuring.as_ref().map_or(a.started, |m| m.last_frame);
    let files = &app.ui.last_export;
    let Some(first) = files.first() else {
        eprintln!("error: --bench export: {}", app.ui.notice.as_ref().map_or("no files were written", |n| n.text.as_str()));
        std::process::exit(1);
    };
    let (w, h) = image::image_dimensions(first).unwrap_or_default();
    println!(
        "{{\"bench\": \"Export\", \"seconds\": {:.2}, \"files\": {}, \"width\": {w}, \"height\": {h}, \"size\": \"{}\", \"folder\": \"{}\"}}",
        started.elapsed().as_secs_f64(),
        files.len(),
        app.doc.export.size,
        first.parent().map_or(String::new(), |p| p.display().to_string()),
    );
    close(app, ctx);
    None
}

/// Ends the scripted run: the window closes without asking about the edits the script made.
fn close(app: &mut EditorApp, ctx: &egui::Context) {
    app.close_now = true;
    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
}

/// Takes the screenshot: asks the renderer, hands the image to the `chad-files` thread, waits
/// for it to be written. Whether it is; a failure ends the process.
fn screenshot(app: &mut EditorApp, a: &mut Automation, ctx: &egui::Context) -> bool {
    let Some(path) = a.screenshot.clone() else { return true };
    match std::mem::take(&mut a.shot) {
        Shot::NotAsked => {
            let slot = Arc::new(Mutex::new(None));
            let s2 = slot.clone();
            let c2 = ctx.clone();
            ctx.request_screenshot(move |img| {
                if let Ok(mut g) = s2.lock() {
                    *g = Some(img);
                }
                c2.request_repaint();
            });
            a.shot = Shot::Asked(slot);
            false
        }
        Shot::Asked(slot) => {
            let img = slot.lock().ok().and_then(|mut g| g.take());
            a.shot = match img {
                Some(img) => {
                    let [w, h] = img.size;
                    let image = Rgba { width: w, height: h, pixels: img.pixels.iter().flat_map(|c| c.to_array()).collect() };
                    app.file_job(FileJob::Screenshot { path, image }, "writing the screenshot".into());
                    Shot::Writing
                }
                None => Shot::Asked(slot),
            };
            false
        }
        Shot::Writing => {
            a.shot = Shot::Writing;
            false
        }
        Shot::Written(Err(e)) => {
            eprintln!("error: screenshot: {e}");
            std::process::exit(1);
        }
        Shot::Written(Ok(path)) => {
            eprintln!("wrote {}", path.display());
            true
        }
    }
}

/// Prints a benchmark's percentiles as one JSON line.
fn report(app: &EditorApp, kind: BenchKind, m: &Measure) {
    let ui_ms = &app.ui.timings.ui_ms[m.first_ui..];
    let lambda_ms = &app.ui.timings.lambda_ms[m.first_lambda..];
    let cpu_ms = &app.ui.timings.frame_cpu_ms[m.first_cpu.min(app.ui.timings.frame_cpu_ms.len())..];
    println!(
        "{{\"bench\": \"{kind:?}\", \"frames\": {}, \"ui_ms_p50\": {:.3}, \"ui_ms_p95\": {:.3}, \"frame_cpu_ms_p50\": {:.3}, \"frame_cpu_ms_p95\": {:.3}, \"interval_ms_p50\": {:.3}, \"interval_ms_p95\": {:.3}, \"lambda_samples\": {}, \"lambda_ms_p50\": {:.3}, \"lambda_ms_p95\": {:.3}, \"backend\": \"{}\", \"training_running\": {}}}",
        ui_ms.len(),
        percentile(ui_ms, 50.0),
        percentile(ui_ms, 95.0),
        percentile(cpu_ms, 50.0),
        percentile(cpu_ms, 95.0),
        percentile(&m.intervals_ms, 50.0),
        percentile(&m.intervals_ms, 95.0),
        lambda_ms.len(),
        percentile(lambda_ms, 50.0),
        percentile(lambda_ms, 95.0),
        app.ui.backend,
        app.ui.train.running,
    );
}

fn start(app: &mut EditorApp, kind: BenchKind, a: &Automation) {
    match kind {
        BenchKind::Scrub | BenchKind::Lambda => {
            if kind == BenchKind::Lambda {
                let mut s = app.doc.synthesis;
                s.method = Method::Detail;
                app.push(Command::SetSynthesis { synthesis: s, gesture: None });
                // Look at an in-between: the middle of the first segment.
                if let [a, b, ..] = &app.doc.keys[..] {
                    app.ui.playhead = (a.time + b.time) / 2;
                }
            }
        }
        BenchKind::Play => app.act(Action::PlayPause),
        BenchKind::Export => {
            app.act(Action::PlayPause);
            app.act(Action::ExportTo(a.scratch.join("export")));
        }
        // Run by `first_inbetween` from the first frame.
        BenchKind::First => {}
        BenchKind::Train => {
            let video = app.doc.resolve(app.doc_path.as_deref(), &app.doc.source);
            // Its folder is made by the model's first (atomic) write, on the training thread.
            let out = a.scratch.join("bench.model.chad");
            let config = crate::model::train::TrainConfig { final_epochs: 50, ..Default::default() };
            app.worker.send(crate::worker::Job::Train(crate::worker::TrainRequest {
                video,
                preprocess: app.doc.preprocess.clone(),
                out: out.clone(),
                resume: false,
                config,
                gan: None,
            }));
            app.ui.train.running = true;
            app.ui.train.out = Some(out);
            app.act(Action::PlayPause);
        }
    }
}
