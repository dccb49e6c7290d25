//! The worker's vocabulary: the [`Job`]s the UI sends, the [`Event`]s it answers with, and the
//! cancel flag a long job shares with the UI.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::files::{FileDone, FileTask};
use super::session::LoadError;
use super::trainer::TrainRequest;
use crate::model::{Model, ModelError};
use crate::pixels::{PixelsError, Rgba};
use crate::project::segments::{SegmentKey, SegmentSpec};
use crate::project::{ExportSettings, KeyRef, Synthesis};
use crate::video::{Clip, Mp4Error};

/// Why a job did not finish, as the editor reports it. Events are cloned, so the library's
/// errors travel behind an `Arc`; a cancel is its own variant, never a message to compare.
#[derive(Debug, Clone, thiserror::Error)]
pub enum JobError {
    #[error("cancelled")]
    Cancelled,
    #[error("no model is loaded: open a project or a model first")]
    NotLoaded,
    #[error("source frame {} is out of range: the model knows frames {}..={}; choose a frame in that range", crate::video::number_label(*number), crate::video::number_label(*first), crate::video::number_label(*last))]
    FrameOutOfRange { number: u32, first: u32, last: u32 },
    /// Needs the model a new video is still training: it switches on at training's first
    /// checkpoint.
    #[error("{0}: waits for the model (training is under way; it switches on at the first checkpoint)")]
    Untrained(&'static str),
    #[error("the {kind} path waits for the model ({}); training is under way, and it switches on at the first checkpoint (or choose the linear path)", reason.describe())]
    UntrainedPath { kind: crate::path::PathKind, reason: crate::path::Reason },
    #[error("planning the path: {0}")]
    Path(Arc<crate::path::PathError>),
    #[error(transparent)]
    Synth(Arc<crate::inbetween::SynthError>),
    #[error("GPU: {0}; {hint}", hint = crate::gpu::CPU_HINT)]
    Gpu(Arc<crate::gpu::GpuError>),
    #[error(transparent)]
    Write(Arc<PixelsError>),
    #[error("encoding the GIF: {0}")]
    Gif(Arc<image::ImageError>),
    /// The video layer's messages name the file themselves.
    #[error("{source}")]
    Video { path: PathBuf, source: Arc<crate::video::VideoError> },
    #[error("{}: the clip has no frames", path.display())]
    NoFrames { path: PathBuf },
    #[error("{}: no such file or folder (moved, renamed or deleted?)", path.display())]
    Missing { path: PathBuf },
    #[error(transparent)]
    Model(Arc<ModelError>),
    #[error("cannot start the training thread: {0}")]
    Thread(Arc<std::io::Error>),
    #[error("a training job is already running: wait for it, or cancel it first")]
    AlreadyTraining,
    #[error(transparent)]
    Mp4(Arc<Mp4Error>),
    #[error(transparent)]
    Project(Arc<crate::project::ProjectError>),
    #[error("another project was opened before the export was done: export again")]
    Closed,
    #[error("posing: {0}")]
    Pose(Arc<crate::pose::PoseError>),
    /// An export at the source's size (or another) that cannot be drawn at it yet.
    #[error("exporting at size {size}: {why}; choose “Size: model” in the export window")]
    Unsized { size: crate::path::sized::OutputSize, why: SizeRefusal },
    #[error("the pose of the key on source frame {} was not sent to the worker", crate::video::number_label(*.0))]
    UnknownPose(u32),
    #[error("cannot write in {}: {why}; choose another folder", folder.display())]
    Unwritable { folder: PathBuf, why: WriteRefusal },
}

/// Why an export cannot be drawn at its size.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SizeRefusal {
    /// The size is not one of the crop's shape, or the crop is too small.
    #[error(transparent)]
    Size(crate::path::sized::SizeError),
    /// A segment (1-based) is drawn at the model's size only.
    #[error("segment {segment}: {why}")]
    Segment { segment: usize, why: crate::path::sized::Unsized },
}

/// Why a folder cannot take a new file.
#[derive(Debug, Clone, thiserror::Error)]
pub enum WriteRefusal {
    #[error("{} is a file, not a folder", .0.display())]
    NotAFolder(PathBuf),
    #[error("{} cannot be written: {error}", folder.display())]
    CannotWrite { folder: PathBuf, error: Arc<std::io::Error> },
}

impl From<crate::fs::FsError> for JobError {
    fn from(e: crate::fs::FsError) -> Self {
        Self::Write(Arc::new(e.into()))
    }
}

/// `From` for the library errors the job reports as they are, behind an `Arc` in `variant`.
macro_rules! from_arc {
    ($($error:path => $variant:ident),* $(,)?) => {$(
        impl From<$error> for JobError {
            fn from(e: $error) -> Self {
                Self::$variant(Arc::new(e))
            }
        }
    )*};
}

from_arc!(
    crate::path::PathError => Path,
    crate::inbetween::SynthError => Synth,
    crate::gpu::GpuError => Gpu,
    crate::project::ProjectError => Project,
);

/// `From` for the library errors that have a `Cancelled` of their own: it is the job's
/// [`JobError::Cancelled`], every other error travels behind an `Arc` in `variant`.
macro_rules! from_cancellable {
    ($($error:ident => $variant:ident),* $(,)?) => {$(
        impl From<$error> for JobError {
            fn from(e: $error) -> Self {
                match e {
                    $error::Cancelled => Self::Cancelled,
                    e => Self::$variant(Arc::new(e)),
                }
            }
        }
    )*};
}

from_cancellable!(PixelsError => Write, Mp4Error => Mp4, ModelError => Model);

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

/// What an export writes: every frame of the animation from `first` (the first key) through
/// `specs`, into `folder`. Its segments are rendered between the previews' (a preview never
/// waits for an export), its files written on a thread of its own.
#[derive(Debug, Clone)]
pub struct ExportJob {
    pub specs: Vec<SegmentSpec>,
    pub synthesis: Synthesis,
    pub first: KeyRef,
    /// The handles of the posed keys ([`crate::project::pose_table`]).
    pub poses: Vec<(KeyRef, Vec<crate::pose::Handle>)>,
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
        /// The handles of the posed keys ([`crate::project::pose_table`]): each is solved
        /// once and its frame sent as [`Event::Posed`].
        poses: Vec<(KeyRef, Vec<crate::pose::Handle>)>,
        /// The viewer's size on screen in pixels (width, height), where it is larger than the
        /// model's frames: segments the default warp draws are drawn again at that size, the
        /// keys taken from the source at it ([`Event::ViewKeys`]), after the model's size has
        /// been shown. `None`: the model's size.
        view: Option<(u32, u32)>,
    },
    /// Writes every frame of the animation.
    Export(ExportJob),
    /// Reads a video's first frame and facts, for the crop preview of a new model.
    Probe {
        path: PathBuf,
    },
    /// Trains a model (on the `chad-train` thread).
    Train(TrainRequest),
    /// The clip a training run has decoded, to draw the in-betweens that need no model while
    /// it trains (sent by the trainer, before its first checkpoint).
    Decoded {
        clip: Arc<Clip>,
    },
    /// A new model's training codes, its PCA fitted and its decoder not trained yet (sent by
    /// the trainer seconds after [`Job::Decoded`]): footage paths are planned on them and drawn
    /// before the first checkpoint.
    Fitted {
        codes: Arc<crate::path::Codes>,
        clip: Arc<Clip>,
    },
    /// A training checkpoint to use as the preview model (sent by the trainer).
    Checkpoint {
        model: Arc<Model>,
        clip: Arc<Clip>,
    },
    /// Training's final model, written to `out`, to swap into the session in place of the
    /// last checkpoint (sent by the trainer; the worker then says training finished).
    Trained {
        model: Arc<Model>,
        clip: Arc<Clip>,
        out: PathBuf,
    },
    /// Runs warps and blends on the GPU (when there is one) or on the CPU.
    UseGpu(bool),
    /// Forgets the loaded model and clip (a new, untitled project has neither yet); exports
    /// under way end as if another project was opened.
    Close,
    Shutdown,
}

/// What a long job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    Open,
    Render,
    Export,
    Train,
    /// File work on the `chad-files` thread (reading, saving, autosaving, the screenshot).
    File,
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
    /// A model and its clip are loaded (`from_checkpoint`: a training checkpoint as preview),
    /// or a new video's clip alone (`model` `None`) while its model trains.
    Opened {
        model: Option<Arc<Model>>,
        clip: Arc<Clip>,
        from_checkpoint: bool,
        /// Whether the model file carries no checksum (a damaged copy would load unnoticed).
        unprotected: bool,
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
        /// What drew the segment: its path kind (`auto` resolved), why, and the source frame
        /// numbers its path passes (keys excluded; empty off the graph's paths).
        route: Option<Route>,
        /// How much λ's whole travel changes its frames, on average (detail transfer only; 0–1).
        travel: Option<f32>,
    },
    /// Source frames at the viewer's size (`(width, height)`), cut from the source as the
    /// in-betweens drawn at that size are: what the viewer shows on a key's own frame.
    ViewKeys {
        size: (u32, u32),
        keys: Arc<Vec<(u32, Rgba)>>,
    },
    RenderFailed {
        key: SegmentKey,
        error: JobError,
    },
    /// A segment that stays at the model's size on the viewer: why it cannot be drawn at the
    /// viewer's size (the rule an export at a size refuses it by).
    ViewRefused {
        key: SegmentKey,
        why: String,
    },
    /// The frame at `index` of segment `key` re-blended at `lambda`, sent before the rest of
    /// the segment so the visible frame changes first.
    /// A posed key's frame (solved), with the mean distance of its handles' points from their
    /// targets in pixels; or why the solve failed (the editor keeps showing the last good one).
    Posed {
        key: KeyRef,
        frame: Rgba,
        error_px: f32,
    },
    PoseFailed {
        key: KeyRef,
        error: JobError,
    },
    Reblended {
        key: SegmentKey,
        index: usize,
        frame: Rgba,
        lambda: f32,
    },
    Exported {
        files: Vec<PathBuf>,
    },
    ExportFailed(JobError),
    Probed {
        path: PathBuf,
        first: Rgba,
        width: u32,
        height: u32,
        frames: Option<usize>,
        fps: Option<f64>,
        /// Set when the video was cut short.
        truncation: Option<crate::video::Truncation>,
    },
    ProbeFailed {
        path: PathBuf,
        error: JobError,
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
    TrainFailed(JobError),
    /// A [`FileJob`](super::FileJob) is done (on the `chad-files` thread).
    FileDone {
        path: PathBuf,
        done: FileDone,
    },
    FileFailed {
        path: PathBuf,
        task: FileTask,
        error: JobError,
    },
    Cancelled(Task),
    /// Which backend the worker uses now.
    Backend {
        gpu: bool,
        info: String,
    },
}

/// Called after every event (the UI passes `request_repaint`).
pub type Repaint = Arc<dyn Fn() + Send + Sync>;

/// What drew a segment: the path kind it took (`auto` resolved), why, and the source frame
/// numbers its path passes (keys excluded).
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    pub kind: crate::path::PathKind,
    pub reason: crate::path::Reason,
    pub passes: Vec<u32>,
}
