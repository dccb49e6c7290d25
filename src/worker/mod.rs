//! The editor's worker: one named thread that owns the model, the synthesis and the file
//! writing. The UI sends typed [`Job`]s and reads typed [`Event`]s; after each event the
//! worker calls the repaint callback it was given. Nothing here knows about egui.
//!
//! - [`types`]: the jobs, events and the cancel flag;
//! - this file: the thread, its loop and the dispatch of each job;
//! - `render`: which segment to compute next and the λ re-blend scheduling;
//! - [`export`]: an export's frames and files; [`probe`]: a video's first frame;
//! - [`session`]: what an open project holds; [`trainer`]: training on its own thread;
//! - [`files`]: opening, saving, autosave and the screenshot on the `chad-files` thread.
//!
//! Between units of work (one segment, one exported segment) the worker drains its queue, and
//! a newer [`Job::Render`] replaces the wanted set, so a stale request never delays a fresh one.
//! Previews go first: an export renders its next segment only when no preview is pending, and
//! writes its files on a thread of its own (`chad-export`). Training runs on another
//! (`chad-train`, [`trainer`]) so that previews keep coming while it runs; each new checkpoint
//! becomes the preview model (after the exports under way, which keep the model they began
//! with).

pub mod export;
pub mod files;
pub mod probe;
mod render;
pub mod session;
mod sink;
pub mod trainer;
pub mod types;
mod view;

use std::collections::VecDeque;
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::gpu::{Backend, GpuContext};
use crate::project::segments::SegmentSpec;
use crate::project::Synthesis;

pub use files::{FileDone, FileJob, FileTask};
pub use session::LoadError;
pub use trainer::{TrainControl, TrainRequest};
pub use types::{Cancel, Event, ExportJob, Job, JobError, Repaint, Route, SizeRefusal, Task, WriteRefusal};

/// The UI's end of the worker.
pub struct Worker {
    jobs: Sender<Job>,
    /// The `chad-files` thread's queue (it ends when this is dropped).
    files: Sender<FileJob>,
    pub events: Receiver<Event>,
    thread: Option<JoinHandle<()>>,
    /// Hears when the worker thread has returned.
    stopped: Receiver<()>,
    /// Set when the worker is dropped: a segment render stops at its next batch of frames.
    stop: Cancel,
    pub train_control: TrainControl,
}

/// How long closing waits for the worker and the training thread before it leaves them to the
/// process's exit: a segment in the middle of its render is not worth keeping the window, and
/// every file they (and the file and export threads) write is atomic, so nothing half-written
/// is left either way.
pub const SHUTDOWN_WAIT: Duration = Duration::from_millis(800);

impl Worker {
    /// Starts the `chad-worker` and `chad-files` threads. `gpu` is a context on the renderer's
    /// device, if any.
    pub fn spawn(gpu: Option<GpuContext>, use_gpu: bool, repaint: Repaint) -> std::io::Result<Self> {
        let (jobs, job_rx) = mpsc::channel();
        let (event_tx, events) = mpsc::channel();
        let (files, file_rx) = mpsc::channel();
        files::spawn(file_rx, event_tx.clone(), repaint.clone())?;
        let control = TrainControl::default();
        let stop = Cancel::default();
        let state = State {
            jobs: job_rx,
            self_jobs: jobs.clone(),
            events: event_tx,
            repaint,
            session: None,
            gpu: gpu.map(|g| Backend::Gpu(Box::new(g))),
            use_gpu,
            wanted: None,
            deferred: None,
            exports: VecDeque::new(),
            checkpoint: None,
            control: control.clone(),
            stop: stop.clone(),
        };
        let (stopped_tx, stopped) = mpsc::sync_channel(1);
        let thread = std::thread::Builder::new().name("chad-worker".into()).spawn(move || {
            state.run();
            let _ = stopped_tx.send(());
        })?;
        Ok(Self { jobs, files, events, thread: Some(thread), stopped, stop, train_control: control })
    }

    /// Queues a job (a worker that has stopped ignores it).
    pub fn send(&self, job: Job) {
        let _ = self.jobs.send(job);
    }

    /// Queues file work on the `chad-files` thread (answered in order, whatever the worker does).
    pub fn send_file(&self, job: FileJob) {
        let _ = self.files.send(job);
    }
}

impl Drop for Worker {
    /// Stops the worker (and a training run, which saves its checkpoint at the step in flight),
    /// waiting at most [`SHUTDOWN_WAIT`]: the window closes promptly whatever is running.
    fn drop(&mut self) {
        let t0 = Instant::now();
        self.stop.cancel();
        self.train_control.cancel();
        let _ = self.jobs.send(Job::Shutdown);
        if self.stopped.recv_timeout(SHUTDOWN_WAIT).is_ok() {
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
        while self.train_control.is_running() && t0.elapsed() < SHUTDOWN_WAIT {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// The latest render request: the segments, their synthesis settings, the playhead.
#[derive(Clone)]
struct Wanted {
    specs: Vec<SegmentSpec>,
    synthesis: Synthesis,
    focus: u32,
    /// The viewer's size, where in-betweens are drawn at it too (`Job::Render`'s `view`).
    view: Option<(u32, u32)>,
}

/// The worker thread's state.
struct State {
    jobs: Receiver<Job>,
    self_jobs: Sender<Job>,
    events: Sender<Event>,
    repaint: Repaint,
    session: Option<session::Session>,
    gpu: Option<Backend>,
    use_gpu: bool,
    wanted: Option<Wanted>,
    /// A job that arrived while a re-blend was under way, handled next.
    deferred: Option<Job>,
    /// Exports under way, the first one advancing a segment at a time between previews.
    exports: VecDeque<export::ExportRun>,
    /// The latest training checkpoint (or, before one, the decoded clip alone) that arrived
    /// during an export, used once it is done.
    checkpoint: Option<(Option<Arc<crate::model::Model>>, Arc<crate::video::Clip>)>,
    control: TrainControl,
    /// The worker is shutting down.
    stop: Cancel,
}

const CPU: Backend = Backend::Cpu;

/// Where warps and blends run: the GPU when there is one and it is wanted, else the CPU.
fn active(gpu: Option<&Backend>, use_gpu: bool) -> &Backend {
    match (gpu, use_gpu) {
        (Some(g), true) => g,
        _ => &CPU,
    }
}

impl State {
    fn emit(&self, e: Event) {
        let _ = self.events.send(e);
        (self.repaint)();
    }

    /// Tells the UI which backend is in use.
    fn emit_backend(&self) {
        let (gpu, info) = match active(self.gpu.as_ref(), self.use_gpu) {
            Backend::Gpu(g) => (true, g.info().to_string()),
            Backend::Cpu => (false, "CPU".to_string()),
        };
        self.emit(Event::Backend { gpu, info });
    }

    fn run(mut self) {
        self.emit_backend();
        loop {
            // Block only when there is nothing left to render or export.
            let job = if let Some(j) = self.deferred.take() {
                Some(j)
            } else if self.pending().is_some()
                || self.unsolved_pose().is_some()
                || !self.exports.is_empty()
                || self.pending_view().is_some()
            {
                match self.jobs.try_recv() {
                    Ok(j) => Some(j),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            } else {
                match self.jobs.recv() {
                    Ok(j) => Some(j),
                    Err(_) => return,
                }
            };
            match job {
                Some(Job::Shutdown) => {
                    // An export cut off by closing removes what it wrote.
                    self.end_exports(&JobError::Closed);
                    return;
                }
                Some(job) => self.handle(job),
                None if self.unsolved_pose().is_some() => self.pose_next(),
                None if self.pending().is_some() => self.render_next(),
                None if !self.exports.is_empty() => self.export_step(),
                // Last: what is on screen at the model's size, drawn again at the viewer's.
                None => {
                    if let Some(spec) = self.pending_view() {
                        self.render_view(spec);
                    }
                }
            }
        }
    }

    fn handle(&mut self, job: Job) {
        match job {
            Job::Open { model, source, cancel } => {
                self.end_exports(&JobError::Closed);
                self.open(&model, &source, &cancel);
            }
            Job::Render { specs, synthesis, focus, poses, view } => {
                if let Some(session) = self.session.as_mut() {
                    session.set_poses(&poses);
                    session.prune(&specs);
                }
                self.wanted = Some(Wanted { specs, synthesis, focus, view });
            }
            Job::Export(job) => self.exports.push_back(export::ExportRun::new(job)),
            Job::Probe { path } => match probe::probe(&path) {
                Ok(p) => self.emit(Event::Probed {
                    path,
                    first: p.first,
                    width: p.width,
                    height: p.height,
                    frames: p.frames,
                    fps: p.fps,
                    truncation: p.truncation,
                }),
                Err(error) => self.emit(Event::ProbeFailed { path, error }),
            },
            Job::Train(req) => {
                if let Err(e) = trainer::spawn(req, self.control.clone(), self.events.clone(), self.self_jobs.clone(), self.repaint.clone())
                {
                    self.emit(Event::TrainFailed(JobError::Thread(Arc::new(e))));
                }
            }
            // The clip is no news to a session whose model was trained on these very frames (a
            // run resumed on the project's own model, a training bench on its own clip).
            Job::Decoded { clip } if self.session.as_ref().is_some_and(|s| s.knows(&clip)) => {}
            // Exports under way keep the session they began with; the clip waits for them,
            // unless a checkpoint comes first.
            Job::Decoded { clip } if !self.exports.is_empty() => {
                if self.checkpoint.as_ref().is_none_or(|(model, _)| model.is_none()) {
                    self.checkpoint = Some((None, clip));
                }
            }
            Job::Decoded { clip } => self.use_decoded(clip),
            // The codes of the clip the session holds without a model: its far segments are
            // drawn again on them. (Exports under way keep their session as it is.)
            Job::Fitted { codes, clip } => {
                if let Some(session) = self.session.as_mut().filter(|s| self.exports.is_empty() && Arc::ptr_eq(&s.clip, &clip)) {
                    session.fitted(codes);
                }
            }
            Job::Checkpoint { model, clip } if !self.exports.is_empty() => self.checkpoint = Some((Some(model), clip)),
            Job::Checkpoint { model, clip } => self.use_checkpoint(model, clip),
            Job::Trained { model, clip, out } => {
                if self.exports.is_empty() {
                    self.use_trained(model, clip);
                } else {
                    self.checkpoint = Some((Some(model), clip));
                }
                self.emit(Event::TrainFinished { model: out });
            }
            Job::UseGpu(on) => {
                if self.use_gpu != on {
                    self.use_gpu = on;
                    // Blend frames belong to the backend that made them.
                    if let Some(s) = self.session.as_mut() {
                        s.cache.clear();
                    }
                }
                self.emit_backend();
            }
            Job::Close => {
                self.end_exports(&JobError::Closed);
                self.session = None;
                self.wanted = None;
            }
            Job::Shutdown => {}
        }
    }

    /// Makes a training run's decoded clip the session, without a model until its first
    /// checkpoint.
    fn use_decoded(&mut self, clip: Arc<crate::video::Clip>) {
        self.emit(Event::Opened { model: None, clip: clip.clone(), from_checkpoint: true, unprotected: false });
        self.session = Some(session::Session::untrained(clip));
    }

    /// Makes a training checkpoint the preview model.
    fn use_checkpoint(&mut self, model: Arc<crate::model::Model>, clip: Arc<crate::video::Clip>) {
        // Checkpoints are written by this build, with a checksum.
        self.emit(Event::Opened { model: Some(model.clone()), clip: clip.clone(), from_checkpoint: true, unprotected: false });
        self.session = Some(session::Session::new(model, clip));
    }

    /// Makes training's final model the session's, on the clip already decoded.
    fn use_trained(&mut self, model: Arc<crate::model::Model>, clip: Arc<crate::video::Clip>) {
        self.emit(Event::Opened { model: Some(model.clone()), clip: clip.clone(), from_checkpoint: false, unprotected: false });
        self.session = Some(session::Session::new(model, clip));
    }

    /// Loads a model and its clip, with progress every 100 ms.
    fn open(&mut self, model: &std::path::Path, source: &std::path::Path, cancel: &Cancel) {
        self.session = None;
        let tx = self.events.clone();
        let repaint = self.repaint.clone();
        let mut last = Instant::now();
        let result = session::load(model, source, &mut |done, total| {
            if last.elapsed().as_millis() > 100 {
                last = Instant::now();
                let message = "decoding the clip".into();
                let _ = tx.send(Event::Progress { task: Task::Open, done: done as u64, total: total.unwrap_or(0) as u64, message });
                repaint();
            }
            !cancel.is_cancelled()
        });
        match result {
            Ok(s) => {
                let unprotected = matches!(crate::model::protection(model), Ok(crate::model::Protection::Unprotected));
                self.emit(Event::Opened { model: s.model.clone(), clip: s.clip.clone(), from_checkpoint: false, unprotected });
                self.session = Some(s);
            }
            Err(LoadError::Cancelled) => self.emit(Event::Cancelled(Task::Open)),
            Err(e) => self.emit(Event::OpenFailed(e)),
        }
    }
}
