//! The editor's worker: one named thread that owns the model, the synthesis and the file
//! writing. The UI sends typed [`Job`]s and reads typed [`Event`]s; after each event the
//! worker calls the repaint callback it was given. Nothing here knows about egui.
//!
//! - [`types`]: the jobs, events and the cancel flag;
//! - this file: the thread, its loop and the dispatch of each job;
//! - [`render`]: which segment to compute next and the λ re-blend scheduling;
//! - [`export`]: an export's frames and files; [`probe`]: a video's first frame;
//! - [`session`]: what an open project holds; [`trainer`]: training on its own thread.
//!
//! Between units of work (one segment, one exported file) the worker drains its queue, and a
//! newer [`Job::Render`] replaces the wanted set, so a stale request never delays a fresh one.
//! Training runs on a second thread (`chad-train`, [`trainer`]) so that previews keep coming
//! while it runs; each new checkpoint becomes the preview model.

pub mod export;
pub mod probe;
mod render;
pub mod session;
pub mod trainer;
pub mod types;

use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::thread::JoinHandle;
use std::time::Instant;

use crate::gpu::{Backend, GpuContext};
use crate::project::segments::SegmentSpec;
use crate::project::Synthesis;

pub use session::LoadError;
pub use trainer::{TrainControl, TrainRequest};
pub use types::{Cancel, Event, ExportJob, Job, Repaint, Task};

/// The UI's end of the worker.
pub struct Worker {
    jobs: Sender<Job>,
    pub events: Receiver<Event>,
    thread: Option<JoinHandle<()>>,
    pub train_control: TrainControl,
}

impl Worker {
    /// Starts the `chad-worker` thread. `gpu` is a context on the renderer's device, if any.
    pub fn spawn(gpu: Option<GpuContext>, use_gpu: bool, repaint: Repaint) -> std::io::Result<Self> {
        let (jobs, job_rx) = mpsc::channel();
        let (event_tx, events) = mpsc::channel();
        let control = TrainControl::default();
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
            control: control.clone(),
        };
        let thread = std::thread::Builder::new().name("chad-worker".into()).spawn(move || state.run())?;
        Ok(Self { jobs, events, thread: Some(thread), train_control: control })
    }

    /// Queues a job (a worker that has stopped ignores it).
    pub fn send(&self, job: Job) {
        let _ = self.jobs.send(job);
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.train_control.cancel();
        let _ = self.jobs.send(Job::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The latest render request: the segments, their synthesis settings, the playhead.
#[derive(Clone)]
struct Wanted {
    specs: Vec<SegmentSpec>,
    synthesis: Synthesis,
    focus: u32,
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
    control: TrainControl,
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
            // Block only when there is nothing left to render.
            let job = if let Some(j) = self.deferred.take() {
                Some(j)
            } else if self.pending().is_some() {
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
                Some(Job::Shutdown) => return,
                Some(job) => self.handle(job),
                None => self.render_next(),
            }
        }
    }

    fn handle(&mut self, job: Job) {
        match job {
            Job::Open { model, source, cancel } => self.open(&model, &source, &cancel),
            Job::Render { specs, synthesis, focus } => self.wanted = Some(Wanted { specs, synthesis, focus }),
            Job::Export(job) => match self.export(&job) {
                Ok(files) => self.emit(Event::Exported { files }),
                Err(_) if job.cancel.is_cancelled() => self.emit(Event::Cancelled(Task::Export)),
                Err(e) => self.emit(Event::ExportFailed(e)),
            },
            Job::Probe { path } => match probe::probe(&path) {
                Ok(p) => self.emit(Event::Probed { path, first: p.first, width: p.width, height: p.height, frames: p.frames, fps: p.fps }),
                Err(error) => self.emit(Event::ProbeFailed { path, error }),
            },
            Job::Train(req) => {
                if let Err(e) = trainer::spawn(req, self.control.clone(), self.events.clone(), self.self_jobs.clone(), self.repaint.clone())
                {
                    self.emit(Event::TrainFailed(format!("cannot start the training thread: {e}")));
                }
            }
            Job::Checkpoint { model, clip } => {
                self.emit(Event::Opened { model: model.clone(), clip: clip.clone(), from_checkpoint: true });
                self.session = Some(session::Session::new(model, clip));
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
            Job::Shutdown => {}
        }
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
                self.emit(Event::Opened { model: s.model.clone(), clip: s.clip.clone(), from_checkpoint: false });
                self.session = Some(s);
            }
            Err(LoadError::Cancelled) => self.emit(Event::Cancelled(Task::Open)),
            Err(e) => self.emit(Event::OpenFailed(e)),
        }
    }
}
