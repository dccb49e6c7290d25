//! The worker's vocabulary: the [`Job`]s the UI sends, the [`Event`]s it answers with, and the
//! cancel flag a long job shares with the UI.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::session::LoadError;
use super::trainer::TrainRequest;
use crate::model::Model;
use crate::pixels::Rgba;
use crate::project::segments::{SegmentKey, SegmentSpec};
use crate::project::{ExportSettings, Synthesis};
use crate::video::Clip;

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

/// What an export writes: every frame of the animation from `first_frame` (a source frame
/// number, the first key) through `specs`, into `folder`.
#[derive(Debug, Clone)]
pub struct ExportJob {
    pub specs: Vec<SegmentSpec>,
    pub synthesis: Synthesis,
    pub first_frame: u32,
    pub folder: PathBuf,
    pub settings: ExportSettings,
    pub fps: f32,
    pub cancel: Cancel,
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
    Export(ExportJob),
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
    /// A model and its clip are loaded (`from_checkpoint`: a training checkpoint as preview).
    Opened {
        model: Arc<Model>,
        clip: Arc<Clip>,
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
        gpu_views: Vec<wgpu::TextureView>,
    },
    RenderFailed {
        key: SegmentKey,
        error: String,
    },
    /// The frame at `index` of segment `key` re-blended at `lambda`, sent before the rest of
    /// the segment so the visible frame changes first.
    Reblended {
        key: SegmentKey,
        index: usize,
        frame: Rgba,
        lambda: f32,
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

/// Called after every event (the UI passes `request_repaint`).
pub type Repaint = Arc<dyn Fn() + Send + Sync>;
