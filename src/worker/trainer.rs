//! Training from the editor, on its own thread (`chad-train`) so previews keep coming while it
//! runs: decode the clip, train χ then γ through [`crate::model::pipeline`], report every
//! step's loss, pause/resume/cancel through a shared [`TrainControl`], and hand each new
//! checkpoint to the worker as the preview model.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use super::{Event, Job, JobError, Repaint, Task};
use crate::model::gan::train::GanConfig;
use crate::model::pipeline::{stored_source_path, train_model, Phase};
use crate::model::train::{checkpoint_config, checkpoint_path, TrainConfig};
use crate::model::Model;
use crate::video::{self, Preprocess};

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainRequest {
    pub video: PathBuf,
    pub preprocess: Preprocess,
    pub out: PathBuf,
    /// Continue from the checkpoint beside `out` when there is one (looked for on the training
    /// thread, not the UI's); without one, training starts afresh.
    pub resume: bool,
    pub config: TrainConfig,
    /// `None`: manifold only.
    pub gan: Option<GanConfig>,
}

/// Pause/cancel flags shared by the UI and the training thread.
#[derive(Debug, Clone, Default)]
pub struct TrainControl {
    paused: Arc<AtomicBool>,
    cancelled: Arc<AtomicBool>,
    running: Arc<AtomicBool>,
}

impl TrainControl {
    pub fn pause(&self, on: bool) {
        self.paused.store(on, Ordering::Relaxed);
    }
    pub fn is_paused(&self) -> bool {
        self.paused.load(Ordering::Relaxed)
    }
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }
    pub fn is_running(&self) -> bool {
        self.running.load(Ordering::Relaxed)
    }
}

/// Starts the training thread.
pub fn spawn(req: TrainRequest, control: TrainControl, events: Sender<Event>, jobs: Sender<Job>, repaint: Repaint) -> std::io::Result<()> {
    if control.running.swap(true, Ordering::SeqCst) {
        let _ = events.send(Event::TrainFailed(JobError::AlreadyTraining));
        repaint();
        return Ok(());
    }
    control.cancelled.store(false, Ordering::SeqCst);
    control.paused.store(false, Ordering::SeqCst);
    std::thread::Builder::new().name("chad-train".into()).spawn(move || {
        let emit = |e: Event| {
            let _ = events.send(e);
            repaint();
        };
        // Training's parallel work runs on a thread pool of its own: on the shared one, a
        // preview's in-betweens would queue behind training's long tasks (the flow targets of
        // a long clip take tens of seconds) instead of sharing the cores with them.
        let train = || run(&req, &control, &emit, &jobs).and_then(|clip| Ok((Arc::new(Model::load(&req.out)?.0), clip)));
        let pool =
            rayon::ThreadPoolBuilder::new().num_threads(rayon::current_num_threads()).thread_name(|i| format!("chad-train-{i}")).build();
        let trained = match pool {
            Ok(pool) => pool.install(train),
            // Without a pool of its own (threads refused), on the shared one.
            Err(_) => train(),
        };
        // Free before telling: whoever hears the news may start the next run at once.
        control.running.store(false, Ordering::SeqCst);
        match trained {
            // The worker swaps the final model into the session it has (the clip stays
            // loaded, nothing is read again), then says training finished.
            Ok((model, clip)) => {
                let _ = jobs.send(Job::Trained { model, clip, out: req.out.clone() });
            }
            Err(JobError::Cancelled) => emit(Event::Cancelled(Task::Train)),
            Err(e) => emit(Event::TrainFailed(e)),
        }
    })?;
    Ok(())
}

/// Decodes and trains; the decoded clip, once the model is written.
fn run(req: &TrainRequest, control: &TrainControl, emit: &dyn Fn(Event), jobs: &Sender<Job>) -> Result<Arc<video::Clip>, JobError> {
    let clip = video::load_clip(&req.video, &req.preprocess, true, &mut |done, total| {
        if done % 25 == 0 {
            emit(Event::Progress {
                task: Task::Train,
                done: done as u64,
                total: total.unwrap_or(0) as u64,
                message: "decoding the clip".into(),
            });
        }
        !control.cancelled.load(Ordering::Relaxed)
    })
    .map_err(|e| match e {
        video::VideoError::Cancelled => JobError::Cancelled,
        e => JobError::Video { path: req.video.clone(), source: Arc::new(e) },
    })?;
    let clip = Arc::new(clip);
    // What needs no model is drawn from the clip while the manifold trains.
    let _ = jobs.send(Job::Decoded { clip: clip.clone() });
    let source = stored_source_path(&req.video, &req.out);
    let ckpt = checkpoint_path(&req.out);
    let mtime = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let mut seen: Option<SystemTime> = mtime(&ckpt);
    emit(Event::Progress { task: Task::Train, done: 0, total: 0, message: "fitting the PCA".into() });
    // The latest measurement on the validation split (how well the field explains frames it
    // never trained on: below 1 is better than no motion at all).
    let mut validation: Option<f32> = None;
    // Resuming continues the checkpoint with the settings it was made with: the editor's are
    // only its defaults (which a newer build may have changed) and quick or full.
    let resume = req.resume && seen.is_some();
    let config = if resume { checkpoint_config(&ckpt).unwrap_or_else(|_| req.config.clone()) } else { req.config.clone() };
    let result = train_model(&clip, &source, &config, req.gan.as_ref(), &req.out, resume, &mut |phase| {
        let (generator, step, total, loss, message) = match phase {
            // Far keys are drawn from the footage on these codes while the decoder trains.
            Phase::Fitted(model) => {
                let _ = jobs.send(Job::Fitted { codes: Arc::new(crate::path::Codes::of(model)), clip: clip.clone() });
                return !control.cancelled.load(Ordering::Relaxed);
            }
            Phase::Manifold(p) => {
                validation = p.validation.or(validation);
                let unseen = validation.map_or(String::new(), |r| format!(", unseen frames {r:.3} of no-motion error"));
                (false, p.step, p.total_steps, p.loss, format!("manifold: loss {:.5}{unseen}", p.loss))
            }
            Phase::Generator(p) => (true, p.step, p.total_steps, p.l1, format!("generator γ: fitting, L1 {:.4}", p.l1)),
        };
        emit(Event::TrainLoss { generator, step, total, loss });
        emit(Event::Progress { task: Task::Train, done: step, total, message });
        // A checkpoint written since the last step becomes the preview model.
        let now = mtime(&ckpt);
        if now.is_some() && now != seen {
            seen = now;
            if let Ok((model, _)) = Model::load(&ckpt) {
                let _ = jobs.send(Job::Checkpoint { model: Arc::new(model), clip: clip.clone() });
            }
        }
        while control.is_paused() && !control.cancelled.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(50));
        }
        !control.cancelled.load(Ordering::Relaxed)
    });
    result.map(|_| clip).map_err(JobError::from)
}
