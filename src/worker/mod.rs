//! The editor's worker: one named thread that owns the model, the synthesis and the file
//! writing. The UI sends typed [`Job`]s and reads typed [`Event`]s; after each event the
//! worker calls the repaint callback it was given. Nothing here knows about egui.
//!
//! Between units of work (one segment, one exported file) the worker drains its queue, and a
//! newer [`Job::Render`] replaces the wanted set, so a stale request never delays a fresh one.
//! Training runs on a second thread (`chad-train`, [`trainer`]) so that previews keep coming
//! while it runs; each new checkpoint becomes the preview model.

pub mod export;
pub mod session;
pub mod trainer;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

use crate::gpu::{Backend, GpuContext};
use crate::inbetween::Method;
use crate::model::Model;
use crate::project::segments::{SegmentKey, SegmentSpec};
use crate::project::{ExportSettings, Synthesis};
use crate::video::Clip;

pub use session::LoadError;
pub use trainer::{TrainControl, TrainRequest};

/// An RGBA8 image (straight alpha, sRGB), what the UI uploads as a texture.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgba {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

impl Rgba {
    /// From planar f32 RGB in [0, 1] (clamped).
    pub fn from_planar(planar: &[f32], res: usize) -> Self {
        let hw = res * res;
        let mut pixels = Vec::with_capacity(hw * 4);
        for p in 0..hw {
            for c in 0..3 {
                pixels.push((planar[c * hw + p].clamp(0.0, 1.0) * 255.0).round() as u8);
            }
            pixels.push(255);
        }
        Self { width: res, height: res, pixels }
    }

    /// From interleaved u8 RGB.
    pub fn from_rgb(rgb: &[u8], width: usize, height: usize) -> Self {
        Self { width, height, pixels: rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect() }
    }
}

/// A cancel flag shared between the UI and one job.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Work for the worker.
#[derive(Debug, Clone)]
pub enum Job {
    /// Loads a model and its training clip (paths already resolved).
    Open {
        model: PathBuf,
        source: PathBuf,
        cancel: Cancel,
    },
    /// The segments the animation needs now; computes the missing ones, nearest `focus` first.
    Render {
        specs: Vec<SegmentSpec>,
        synthesis: Synthesis,
        focus: u32,
    },
    /// Writes every frame of the animation.
    Export {
        specs: Vec<SegmentSpec>,
        synthesis: Synthesis,
        first_frame: u32,
        folder: PathBuf,
        settings: ExportSettings,
        fps: f32,
        cancel: Cancel,
    },
    /// Reads a video's first frame and facts, for the crop preview of a new model.
    Probe {
        path: PathBuf,
    },
    /// Trains a model (on the `chad-train` thread).
    Train(TrainRequest),
    /// A training checkpoint to use as the preview model (sent by the trainer).
    Checkpoint {
        model: Arc<Model>,
        clip: Arc<Clip>,
    },
    /// Runs warps and blends on the GPU (when there is one) or on the CPU.
    UseGpu(bool),
    Shutdown,
}

/// What a long job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    Open,
    Render,
    Export,
    Train,
}

/// Answers from the worker.
#[derive(Debug, Clone)]
pub enum Event {
    Progress {
        task: Task,
        done: u64,
        total: u64,
        message: String,
    },
    /// A model and clip are loaded; `first_frame..=last_frame` are the source frames keys may show.
    Opened {
        model: Arc<Model>,
        clip: Arc<Clip>,
        model_path: PathBuf,
        from_checkpoint: bool,
    },
    OpenFailed(LoadError),
    /// A segment's in-betweens (in time order), blended at `lambda` (detail). When the blends
    /// live on the GPU, `gpu_views` are their `Rgba8Unorm` textures, one per frame, which every
    /// later re-blend rewrites in place (register them with the renderer to show them).
    Segment {
        key: SegmentKey,
        frames: Arc<Vec<Rgba>>,
        lambda: f32,
        millis: f64,
        gpu_views: Vec<wgpu::TextureView>,
    },
    RenderFailed {
        key: SegmentKey,
        error: String,
    },
    /// The frame at `index` of segment `key` re-blended at `lambda`, sent before the rest of
    /// the segment so the visible frame changes first; `latency_ms` is from the job's arrival.
    Reblended {
        key: SegmentKey,
        index: usize,
        frame: Rgba,
        lambda: f32,
        latency_ms: f64,
    },
    Exported {
        files: Vec<PathBuf>,
    },
    ExportFailed(String),
    Probed {
        path: PathBuf,
        first: Rgba,
        width: u32,
        height: u32,
        frames: Option<usize>,
        fps: Option<f64>,
    },
    ProbeFailed {
        path: PathBuf,
        error: String,
    },
    TrainLoss {
        generator: bool,
        step: u64,
        total: u64,
        loss: f32,
    },
    TrainFinished {
        model: PathBuf,
    },
    TrainFailed(String),
    Cancelled(Task),
    /// Which backend the worker uses now.
    Backend {
        gpu: bool,
        info: String,
    },
}

/// The UI's end of the worker.
pub struct Worker {
    jobs: Sender<Job>,
    pub events: Receiver<Event>,
    thread: Option<JoinHandle<()>>,
    pub train_control: TrainControl,
}

/// Called after every event (the UI passes `request_repaint`).
pub type Repaint = Arc<dyn Fn() + Send + Sync>;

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
            reblend_from: None,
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

struct State {
    jobs: Receiver<Job>,
    self_jobs: Sender<Job>,
    events: Sender<Event>,
    repaint: Repaint,
    session: Option<session::Session>,
    gpu: Option<Backend>,
    use_gpu: bool,
    /// The latest render request.
    wanted: Option<(Vec<SegmentSpec>, Synthesis, u32)>,
    /// When the request that changed λ arrived (for the latency figure).
    reblend_from: Option<Instant>,
    /// A job that arrived while a re-blend was under way, handled next.
    deferred: Option<Job>,
    control: TrainControl,
}

const CPU: Backend = Backend::Cpu;

/// Where warps and blends run: the GPU when there is one and it is wanted, else the CPU.
fn active(gpu: &Option<Backend>, use_gpu: bool) -> &Backend {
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
        let (gpu, info) = match active(&self.gpu, self.use_gpu) {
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
            Job::Open { model, source, cancel } => {
                self.session = None;
                let tx = self.events.clone();
                let repaint = self.repaint.clone();
                let mut last = Instant::now();
                let result = session::load(&model, &source, &mut |done, total| {
                    if last.elapsed().as_millis() > 100 {
                        last = Instant::now();
                        let _ = tx.send(Event::Progress {
                            task: Task::Open,
                            done: done as u64,
                            total: total.unwrap_or(0) as u64,
                            message: "decoding the clip".into(),
                        });
                        repaint();
                    }
                    !cancel.is_cancelled()
                });
                match result {
                    Ok(s) => {
                        self.emit(Event::Opened {
                            model: s.model.clone(),
                            clip: s.clip.clone(),
                            model_path: model,
                            from_checkpoint: false,
                        });
                        self.session = Some(s);
                    }
                    Err(LoadError::Cancelled) => self.emit(Event::Cancelled(Task::Open)),
                    Err(e) => self.emit(Event::OpenFailed(e)),
                }
            }
            Job::Render { specs, synthesis, focus } => {
                let lambda_changed = self.wanted.as_ref().is_some_and(|(_, s, _)| s.lambda != synthesis.lambda);
                if lambda_changed && synthesis.method == Method::Detail {
                    self.reblend_from = Some(Instant::now());
                }
                self.wanted = Some((specs, synthesis, focus));
            }
            Job::Export { specs, synthesis, first_frame, folder, settings, fps, cancel } => {
                let result = self.export(&specs, &synthesis, first_frame, &folder, &settings, fps, &cancel);
                match result {
                    Ok(files) => self.emit(Event::Exported { files }),
                    Err(e) if cancel.is_cancelled() => {
                        let _ = e;
                        self.emit(Event::Cancelled(Task::Export));
                    }
                    Err(e) => self.emit(Event::ExportFailed(e)),
                }
            }
            Job::Probe { path } => match export::probe(&path) {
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
                self.emit(Event::Opened { model: model.clone(), clip: clip.clone(), model_path: PathBuf::new(), from_checkpoint: true });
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

    /// The next wanted segment that is missing or blended at another λ: nearest the focus first.
    fn pending(&self) -> Option<SegmentSpec> {
        let (specs, synthesis, focus) = self.wanted.as_ref()?;
        let session = self.session.as_ref()?;
        let distance = |s: &SegmentSpec| {
            if s.contains(*focus) {
                0
            } else {
                1 + s.start_time.abs_diff(*focus).min(s.end_time().abs_diff(*focus))
            }
        };
        specs
            .iter()
            .filter(|s| s.key.inbetweens > 0)
            .filter(|s| match session.cache.get(&s.key) {
                None => true,
                Some(r) => !r.blends.is_empty() && r.lambda != synthesis.lambda,
            })
            .min_by_key(|s| distance(s))
            .copied()
    }

    fn render_next(&mut self) {
        let Some(spec) = self.pending() else { return };
        let Some((_, synthesis, focus)) = self.wanted.clone() else { return };
        let backend = active(&self.gpu, self.use_gpu);
        let Some(session) = self.session.as_mut() else { return };
        let res = session.model.meta.res();
        let t0 = Instant::now();
        let key = spec.key;
        if let Some(cached) = session.cache.get_mut(&key) {
            // Only λ changed: re-blend, the visible frame first.
            let first = if spec.contains(focus) { (focus - spec.start_time - 1) as usize } else { 0 };
            let order = std::iter::once(first).chain((0..cached.blends.len()).filter(|&i| i != first));
            let mut frames = vec![Vec::new(); cached.blends.len()];
            for i in order {
                match backend.reblend(&cached.blends[i], synthesis.lambda) {
                    Ok(f) => frames[i] = f,
                    Err(e) => {
                        let error = format!("re-blend: {e:#}");
                        let _ = self.events.send(Event::RenderFailed { key, error });
                        (self.repaint)();
                        return;
                    }
                }
                if i == first {
                    let since = self.reblend_from.take().unwrap_or(t0);
                    let frame = Rgba::from_planar(&frames[i], res);
                    let latency_ms = since.elapsed().as_secs_f64() * 1e3;
                    let _ = self.events.send(Event::Reblended { key, index: i, frame, lambda: synthesis.lambda, latency_ms });
                    (self.repaint)();
                }
                // A newer request (λ still moving) goes first; this segment is re-blended again
                // afterwards because its λ stays the old one.
                if let Ok(job) = self.jobs.try_recv() {
                    self.deferred = Some(job);
                    return;
                }
            }
            cached.frames = frames;
            cached.lambda = synthesis.lambda;
            let images = Arc::new(cached.frames.iter().map(|f| Rgba::from_planar(f, res)).collect());
            let gpu_views = gpu_views(&cached.blends);
            self.emit(Event::Segment {
                key,
                frames: images,
                lambda: synthesis.lambda,
                millis: t0.elapsed().as_secs_f64() * 1e3,
                gpu_views,
            });
            return;
        }
        self.emit(Event::Progress {
            task: Task::Render,
            done: 0,
            total: u64::from(key.inbetweens),
            message: "computing in-betweens".into(),
        });
        let Some(session) = self.session.as_mut() else { return };
        match session.render(&key, &synthesis, backend) {
            Ok(result) => {
                let images = Arc::new(result.frames.iter().map(|f| Rgba::from_planar(f, res)).collect());
                let lambda = result.lambda;
                let gpu_views = gpu_views(&result.blends);
                session.cache.insert(key, result);
                self.emit(Event::Segment { key, frames: images, lambda, millis: t0.elapsed().as_secs_f64() * 1e3, gpu_views });
            }
            Err(error) => {
                // Remember the failure so it is not retried in a loop.
                session.cache.insert(key, session::SegmentResult { frames: Vec::new(), blends: Vec::new(), lambda: synthesis.lambda });
                self.emit(Event::RenderFailed { key, error });
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn export(
        &mut self,
        specs: &[SegmentSpec],
        synthesis: &Synthesis,
        first_frame: u32,
        folder: &std::path::Path,
        settings: &ExportSettings,
        fps: f32,
        cancel: &Cancel,
    ) -> Result<Vec<PathBuf>, String> {
        let backend = active(&self.gpu, self.use_gpu);
        let session = self.session.as_mut().ok_or("no model is loaded")?;
        let res = session.model.meta.res();
        let mut frames: Vec<Vec<f32>> = Vec::new();
        let total = specs.iter().map(|s| u64::from(s.key.inbetweens) + 1).sum::<u64>() + 1;
        let first = session.key(first_frame)?;
        frames.push(crate::interp::planar(&first.pixels, res));
        for spec in specs {
            if cancel.is_cancelled() {
                return Err("cancelled".into());
            }
            let fresh = match session.cache.get(&spec.key) {
                Some(r) if r.frames.len() == spec.key.inbetweens as usize && (r.blends.is_empty() || r.lambda == synthesis.lambda) => None,
                _ => Some(session.render(&spec.key, synthesis, backend)?),
            };
            if let Some(r) = fresh {
                session.cache.insert(spec.key, r);
            }
            if let Some(r) = session.cache.get(&spec.key) {
                frames.extend(r.frames.iter().cloned());
            }
            frames.push(crate::interp::planar(&session.key(spec.key.to_frame)?.pixels, res));
            let _ = self.events.send(Event::Progress {
                task: Task::Export,
                done: frames.len() as u64,
                total: total * 2,
                message: "rendering".into(),
            });
            (self.repaint)();
        }
        let events = self.events.clone();
        let repaint = self.repaint.clone();
        export::write_sequence(&frames, res, folder, settings, fps, cancel, &mut |done| {
            let _ = events.send(Event::Progress {
                task: Task::Export,
                done: total + done as u64,
                total: total * 2,
                message: "writing files".into(),
            });
            repaint();
        })
    }
}

/// The textures of blends that live on the GPU (all or none).
fn gpu_views(blends: &[crate::gpu::BlendFrame]) -> Vec<wgpu::TextureView> {
    let views: Vec<wgpu::TextureView> = blends
        .iter()
        .filter_map(|b| match b {
            crate::gpu::BlendFrame::Gpu(g) => Some(g.texture_view().clone()),
            crate::gpu::BlendFrame::Cpu { .. } => None,
        })
        .collect();
    if views.len() == blends.len() {
        views
    } else {
        Vec::new()
    }
}
