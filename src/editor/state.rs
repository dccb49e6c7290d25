//! Transient editor state — what is on screen and what is running — kept apart from the
//! document ([`crate::project::Project`]), which only commands change.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use crate::model::Model;
use crate::pixels::Rgba;
use crate::project::segments::SegmentKey;
use crate::video::Clip;
use crate::worker::{Cancel, Task};

pub use super::new_model::{AddedTake, CropDrag, CropShape, NewModel, TakeProbe};
pub use super::pose_tool::PoseTool;

/// Playback of the animation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Playback {
    Stopped,
    /// Playing since input time `since_secs`, when the playhead was at `from_frame`.
    Playing {
        since_secs: f64,
        from_frame: u32,
    },
}

/// The model and clip the worker has loaded; a new video's clip alone (`model` `None`) until
/// training's first checkpoint.
#[derive(Clone)]
pub struct Loaded {
    pub model: Option<Arc<Model>>,
    pub clip: Arc<Clip>,
    /// Loaded from a training checkpoint (training still running).
    pub from_checkpoint: bool,
    /// The model file has no checksum (written before they existed): the status bar says so.
    pub unprotected: bool,
}

impl Loaded {
    /// First and last source frame number keys may show. Not every number between is a frame:
    /// a clip of several takes numbers them [`crate::video::TAKE_STRIDE`] apart, so what moves
    /// over the clip moves over its positions ([`Loaded::position`], [`Loaded::frame_at`]).
    pub fn frame_range(&self) -> (u32, u32) {
        self.clip.source_range()
    }

    /// How many source frames the clip read (held repeats included): the positions a scrubber
    /// moves over, take after take.
    pub fn frame_count(&self) -> usize {
        self.clip.held_to_kept.len()
    }

    /// The source frame number at position `pos` (the last frame's past the end; 0 in an
    /// empty clip).
    pub fn frame_at(&self, pos: usize) -> u32 {
        let read = &self.clip.held_to_kept;
        read.get(pos.min(read.len().saturating_sub(1))).map_or(0, |p| p.0)
    }

    /// The position of source frame `number`, or of the frame read nearest to it (the earlier
    /// of two as near).
    pub fn position(&self, number: u32) -> usize {
        let read = &self.clip.held_to_kept;
        match read.binary_search_by_key(&number, |&(n, _)| n) {
            Ok(i) | Err(i @ 0) => i,
            Err(i) if i >= read.len() => read.len().saturating_sub(1),
            Err(i) if number - read[i - 1].0 <= read[i].0 - number => i - 1,
            Err(i) => i,
        }
    }

    /// The source frame `by` frames after `number` (before it where negative), the clip's first
    /// or last where that runs past its ends: from a take's last frame, one step is the next
    /// take's first.
    pub fn step(&self, number: u32, by: i64) -> u32 {
        let pos = i64::try_from(self.position(number)).unwrap_or(i64::MAX).saturating_add(by);
        self.frame_at(usize::try_from(pos.max(0)).unwrap_or(usize::MAX))
    }

    /// Which take source frame `number` is of, as the artist reads it (`take 2 of 3 (b.mp4),
    /// its frame 120`); `None` in a clip of one take.
    pub fn take_label(&self, number: u32) -> Option<String> {
        let takes = &self.clip.source.takes;
        let count = if takes.is_empty() { crate::video::split_number(self.frame_range().1).0 as usize } else { takes.len() };
        if count < 2 {
            return None;
        }
        let (take, frame) = crate::video::split_number(number);
        let name =
            takes.get(take as usize - 1).and_then(|t| t.path.file_name()).map_or(String::new(), |n| format!(" ({})", n.to_string_lossy()));
        Some(format!("take {take} of {count}{name}, its frame {frame}"))
    }

    pub fn has_generator(&self) -> bool {
        self.model.as_ref().is_some_and(|m| m.gan.is_some())
    }

    /// Width over height of the crop in the footage: the frames are shown in that shape (the
    /// model's square frames are the crop resampled).
    pub fn aspect(&self) -> f32 {
        let (w, h) = self.clip.crop_size();
        if w == 0 || h == 0 {
            1.0
        } else {
            w as f32 / h as f32
        }
    }

    /// The frames' side in pixels.
    pub fn res(&self) -> usize {
        self.clip.res as usize
    }
}

/// A computed segment as the UI holds it: the worker's images, uploaded lazily.
pub struct SegmentFrames {
    pub frames: Arc<Vec<Rgba>>,
    pub textures: Vec<Option<egui::TextureHandle>>,
    pub lambda: f32,
    /// What drew it: the path kind taken, why, and the source frames it passes.
    pub route: Option<crate::worker::Route>,
    /// Why it is shown at the model's size on the viewer (it cannot be drawn at the viewer's).
    pub view_refused: Option<String>,
    /// How much λ's whole travel changes its frames, on average (detail transfer only; 0–1).
    pub travel: Option<f32>,
}

/// The state of a segment on the timeline.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SegmentStatus {
    Ready,
    Computing,
    Failed(String),
    /// It needs the model a new video is still training (why, for the viewer).
    Waiting(String),
}

/// A long job shown in the status bar.
#[derive(Debug, Clone)]
pub struct Running {
    pub task: Task,
    pub done: u64,
    pub total: u64,
    pub message: String,
    pub cancel: Option<Cancel>,
}

/// A problem the artist can fix by pointing at a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fix {
    LocateModel,
    LocateSource,
}

/// The status bar's message.
#[derive(Debug, Clone)]
pub struct Notice {
    pub text: String,
    pub error: bool,
    pub fix: Option<Fix>,
}

/// Training from the editor.
#[derive(Debug, Clone, Default)]
pub struct TrainView {
    pub running: bool,
    pub paused: bool,
    /// (step, loss) of χ and of γ's L1.
    pub manifold_loss: Vec<[f64; 2]>,
    pub generator_loss: Vec<[f64; 2]>,
    pub step: u64,
    pub total: u64,
    pub generator: bool,
    pub out: Option<PathBuf>,
    pub checkpoints: u32,
}

/// Source frames at the viewer's size by number, each with its texture once uploaded.
pub type ViewKeys = std::collections::HashMap<u32, (crate::pixels::Rgba, Option<egui::TextureHandle>)>;

/// Which modal window is open.
#[derive(Debug, Clone, Default)]
pub enum Dialog {
    #[default]
    None,
    Export,
    NewModel(Box<NewModel>),
    About,
    /// The document has unsaved edits and is about to be left: Save / Discard / Cancel.
    Unsaved(Leave),
}

/// What waits on the answer to "unsaved changes".
#[derive(Debug, Clone)]
pub enum Leave {
    /// Closing the window.
    Close,
    /// Opening another document (and the path it was opened from).
    Replace(Box<(crate::project::Project, Option<std::path::PathBuf>)>),
    /// Starting a new, untitled project on a video (or a folder of frames).
    NewVideo(PathBuf),
    /// Opening the recovered autosave (unsaved until it is saved).
    Recover(Box<crate::project::Project>),
}

/// Timings the editor keeps for its figures (see `chad edit --bench`).
#[derive(Debug, Clone, Default)]
pub struct Timings {
    /// Time spent in each `ui()` call, milliseconds.
    pub ui_ms: Vec<f64>,
    /// λ change in the UI → re-blended frame uploaded, milliseconds.
    pub lambda_ms: Vec<f64>,
    /// eframe's CPU time per frame (update, tessellation, paint), milliseconds.
    pub frame_cpu_ms: Vec<f64>,
    pub lambda_changed_at: Option<(f32, Instant)>,
}

/// Key drag on the timeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyDrag {
    pub id: crate::project::KeyId,
    pub time: u32,
}

/// Everything transient.
pub struct UiState {
    pub loaded: Option<Loaded>,
    pub playhead: u32,
    /// The source frame being scrubbed (a source frame number).
    pub scrub: u32,
    pub playback: Playback,
    pub looping: bool,
    pub onion: bool,
    pub selected: Option<crate::project::KeyId>,
    pub drag: Option<KeyDrag>,
    pub segments: HashMap<SegmentKey, SegmentFrames>,
    pub status: HashMap<SegmentKey, SegmentStatus>,
    pub source_textures: HashMap<usize, egui::TextureHandle>,
    /// The last output frame shown (stays while the next one is computed).
    pub last_output: Option<super::textures::Shown>,
    pub running: Vec<Running>,
    pub notice: Option<Notice>,
    pub train: TrainView,
    pub dialog: Dialog,
    pub timings: Timings,
    pub backend: String,
    pub gpu_available: bool,
    pub use_gpu: bool,
    pub last_export: Vec<PathBuf>,
    /// GPU-blended frames registered with the renderer, per segment (shown without a copy).
    pub native: HashMap<SegmentKey, Vec<egui::TextureId>>,
    /// GPU textures to register, and registrations to free, at the end of the frame.
    pub native_pending: Vec<(SegmentKey, Vec<wgpu::TextureView>)>,
    pub native_free: Vec<egui::TextureId>,
    /// Where the output viewer drew its frame last (points).
    pub output_rect: egui::Rect,
    /// Where the centre panel (the two viewers) and the inspector were laid out last (points).
    pub centre_rect: egui::Rect,
    pub inspector_rect: egui::Rect,
    /// The size in-betweens are drawn at for the viewer ([`super::output_view::view_size`]),
    /// where it is larger than the model's frames.
    pub view: Option<(u32, u32)>,
    /// Source frames at that size, by number (the keys' own frames as the viewer shows them).
    pub view_keys: Option<((u32, u32), ViewKeys)>,
    /// Whether the viewer waits for the worker's frame at the playhead (it says "computing…").
    pub waiting: bool,
    /// The new-model dialog's preview, uploaded once.
    pub probe_texture: Option<(PathBuf, egui::TextureHandle)>,
    /// Gesture id of the slider being dragged (one undo step per drag).
    pub gesture: Option<u64>,
    pub next_gesture: u64,
    /// The pose tool (drag points of the key at the playhead).
    pub pose: PoseTool,
    /// File jobs sent and not answered yet (the status bar shows "Files" while any is).
    pub file_jobs: usize,
    /// What waits for the save under way ("save, then close or open another").
    pub after_save: Option<Leave>,
}

impl UiState {
    pub fn new(use_gpu: bool, gpu_available: bool) -> Self {
        Self {
            loaded: None,
            playhead: 0,
            scrub: 0,
            playback: Playback::Stopped,
            looping: true,
            onion: false,
            selected: None,
            drag: None,
            segments: HashMap::new(),
            status: HashMap::new(),
            source_textures: HashMap::new(),
            last_output: None,
            running: Vec::new(),
            notice: None,
            train: TrainView::default(),
            dialog: Dialog::None,
            timings: Timings::default(),
            backend: String::new(),
            gpu_available,
            use_gpu,
            last_export: Vec::new(),
            probe_texture: None,
            native: HashMap::new(),
            native_pending: Vec::new(),
            native_free: Vec::new(),
            output_rect: egui::Rect::NOTHING,
            centre_rect: egui::Rect::NOTHING,
            inspector_rect: egui::Rect::NOTHING,
            view: None,
            view_keys: None,
            waiting: false,
            gesture: None,
            next_gesture: 1,
            pose: PoseTool::default(),
            file_jobs: 0,
            after_save: None,
        }
    }

    /// Forgets every computed segment (their GPU registrations are freed at the end of the frame).
    pub fn clear_segments(&mut self) {
        self.view_keys = None;
        self.pose.solved.clear();
        self.pose.failed.clear();
        self.segments.clear();
        self.status.clear();
        self.native_free.extend(self.native.drain().flat_map(|(_, ids)| ids));
        self.native_pending.clear();
        if matches!(self.last_output, Some(super::textures::Shown::Native(_))) {
            self.last_output = None;
        }
    }

    /// Forgets everything shown of the project that was open — its model and clip, pictures,
    /// segments, poses, messages, selection and training view — for a new one that has none.
    pub fn forget_project(&mut self) {
        self.clear_segments();
        self.loaded = None;
        self.last_output = None;
        self.source_textures.clear();
        self.notice = None;
        self.selected = None;
        self.drag = None;
        self.playhead = 0;
        self.scrub = 0;
        self.playback = Playback::Stopped;
        self.pose = PoseTool::default();
        self.waiting = false;
        self.train = TrainView::default();
        self.after_save = None;
        self.finish(Task::Open);
    }

    /// Sets the message of the status bar.
    pub fn tell(&mut self, text: impl Into<String>) {
        self.notice = Some(Notice { text: text.into(), error: false, fix: None });
    }

    /// Sets an error in the status bar.
    pub fn error(&mut self, text: impl Into<String>, fix: Option<Fix>) {
        self.notice = Some(Notice { text: text.into(), error: true, fix });
    }

    /// Starts or updates the status of a long job.
    pub fn progress(&mut self, task: Task, done: u64, total: u64, message: String) {
        match self.running.iter_mut().find(|r| r.task == task) {
            Some(r) => {
                r.done = done;
                r.total = total;
                r.message = message;
            }
            None => self.running.push(Running { task, done, total, message, cancel: None }),
        }
    }

    /// Shows a job that has just been sent, cancellable through `cancel`; returns its flag.
    pub fn start(&mut self, task: Task, message: &str) -> Cancel {
        let cancel = Cancel::default();
        self.finish(task);
        self.running.push(Running { task, done: 0, total: 0, message: message.into(), cancel: Some(cancel.clone()) });
        cancel
    }

    pub fn finish(&mut self, task: Task) {
        self.running.retain(|r| r.task != task);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::video::TAKE_STRIDE;

    /// A clip of two takes: frames 0, 1 and 2 (a held repeat of 1) of take 1, 2:1 and 2:2.
    fn two_takes() -> Loaded {
        let mut clip = Clip::in_memory(2, vec![0; 4 * 12], "two takes");
        let t2 = TAKE_STRIDE;
        clip.numbers = vec![0, 1, t2 + 1, t2 + 2];
        clip.segments = vec![0, 0, 1, 1];
        clip.held_to_kept = vec![(0, 0), (1, 1), (2, 1), (t2 + 1, 2), (t2 + 2, 3)];
        Loaded { model: None, clip: Arc::new(clip), from_checkpoint: false, unprotected: false }
    }

    #[test]
    fn positions_step_over_the_frames_read_take_after_take() {
        let l = two_takes();
        let t2 = TAKE_STRIDE;
        assert_eq!(l.frame_count(), 5);
        assert_eq!((0..6).map(|p| l.frame_at(p)).collect::<Vec<_>>(), [0, 1, 2, t2 + 1, t2 + 2, t2 + 2]);
        // Take 1's last frame to take 2's first in one step, and back.
        assert_eq!((l.step(2, 1), l.step(t2 + 1, -1)), (t2 + 1, 2));
        assert_eq!((l.step(0, -3), l.step(t2 + 2, 9)), (0, t2 + 2));
        // A number between the takes is at the nearest frame read (the earlier of two as near).
        assert_eq!((l.position(3), l.position(t2), l.position(u32::MAX)), (2, 3, 4));
        assert_eq!(l.take_label(t2 + 2).as_deref(), Some("take 2 of 2, its frame 2"));
        let one = Loaded { clip: Arc::new(Clip::in_memory(2, vec![0; 3 * 12], "one")), ..l };
        assert_eq!((one.take_label(1), one.step(1, 1)), (None, 2));
    }

    #[test]
    fn takes_of_another_size_or_cut_short_are_refused_by_name() {
        let mut nm = NewModel { width: 64, height: 48, frames: Some(10), ..NewModel::new("a.mp4".into(), "m/actor.model.chad".into()) };
        assert_eq!((nm.takes_file(), nm.takes_refused()), (None, None));
        let probed = |width, height, truncation| TakeProbe::Probed { width, height, frames: Some(5), truncation };
        nm.takes.push(AddedTake { path: "b.mp4".into(), probe: probed(64, 48, None) });
        assert_eq!((nm.takes_file(), nm.takes_refused(), nm.total_frames()), (Some("m/actor.model.takes".into()), None, Some(15)));
        assert_eq!(nm.take_paths(), [PathBuf::from("a.mp4"), PathBuf::from("b.mp4")]);
        nm.takes.push(AddedTake { path: "c.mp4".into(), probe: probed(32, 48, None) });
        let why = nm.takes_refused().unwrap_or_default();
        assert!(why.contains("take 3 (c.mp4) is 32×48, take 1 is 64×48"), "{why}");
        nm.takes[1].probe = probed(64, 48, Some(crate::video::Truncation { readable: 2, promised: Some(5) }));
        assert!(nm.takes_refused().unwrap_or_default().contains("cut short"));
        nm.takes[1].probe = TakeProbe::Probing;
        assert!(nm.takes_refused().unwrap_or_default().starts_with("reading take 3"));
    }
}
