//! The editor's document: a project (`.chad`, JSON) names a source clip and a model and holds
//! the animation — keyframes at output frame times, each showing one source frame — and the
//! synthesis and export settings. Plain serde data with no UI or job state; every edit goes
//! through [`command::apply`], which is what gives undo/redo ([`history`]) and headless tests.
//!
//! Keys are kept sorted by time with distinct times, so consecutive keys form the segments
//! whose in-betweens the worker computes ([`segments`]).

pub mod command;
pub mod history;
pub mod segments;
pub mod settings;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::inbetween::warp::WarpOptions;
use crate::inbetween::{Align, Method, Structure};
use crate::path::{Ease, PathKind};
use crate::pose::Handle;
use crate::video::Preprocess;

pub use command::{apply, Command, CommandError};
pub use history::History;
pub use segments::{pose_table, segment_specs, SegmentSpec};
pub use settings::{SettingsError, SETTINGS_VERSION};

/// The `format` field of every project file.
pub const PROJECT_FORMAT: &str = "chad-project";
/// Version of the project layout; files of other versions are refused with a clear error.
pub const PROJECT_VERSION: u32 = 1;

/// A keyframe's stable identity (survives retiming, so selection and undo follow it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct KeyId(pub u64);

/// One keyframe: the source frame `source_frame` shown at output frame `time`, posed by
/// `pose`'s handles when it has any (a pose key: the frame warped so the dragged points follow).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyFrame {
    pub id: KeyId,
    /// Output frame index (0-based).
    pub time: u32,
    /// Source frame number (0-based index for videos, file-name number for folders).
    pub source_frame: u32,
    /// Timing of the segment that starts at this key.
    #[serde(default)]
    pub ease: Ease,
    /// The pose's handles, in the model's frame pixels (empty: the source frame as it is). The
    /// solved code is not stored: the worker solves it again (and caches it) from these.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pose: Vec<Handle>,
    /// The segment that starts at this key: its own path and method, and its via frames.
    #[serde(default, skip_serializing_if = "SegmentChoice::is_default")]
    pub segment: SegmentChoice,
}

/// What the artist chose for one segment, over the project's settings: its own path and
/// method (`None`: the project's), and the source frames its path must pass, in order.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SegmentChoice {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// Source frame numbers, in the order the path passes them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub via: Vec<u32>,
    /// How direct a path through the footage is, in percent: 0 (the default) passes as many
    /// real frames as the project's hop cost asks, 100 the fewest ([`crate::path::Segment`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub directness: u8,
}

fn is_zero(v: &u8) -> bool {
    *v == 0
}

impl SegmentChoice {
    /// Whether the segment follows the project's settings and passes no chosen frame.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl KeyFrame {
    /// What this key shows, as the worker and its caches know it.
    pub fn key_ref(&self) -> KeyRef {
        KeyRef { frame: self.source_frame, pose: crate::pose::fingerprint(&self.pose) }
    }

    /// Whether the key is posed (has handles that take part in the solve).
    pub fn is_posed(&self) -> bool {
        self.key_ref().pose != 0
    }
}

/// Which end of the animation a time outside its keys lies beyond ([`Project::held_key`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// Before the first key.
    BeforeFirst,
    /// After the last key.
    AfterLast,
}

impl std::fmt::Display for Edge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::BeforeFirst => "before the first key",
            Self::AfterLast => "after the last key",
        })
    }
}

/// A key's content: its source frame and the fingerprint of its pose (0: none). Two keys with
/// the same `KeyRef` show the same picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct KeyRef {
    pub frame: u32,
    pub pose: u64,
}

/// How in-betweens are synthesised (see [`crate::inbetween`]). Stored with every field, under
/// [`SETTINGS_VERSION`]: a file renders what it rendered when it was saved, whatever the
/// defaults of the build that opens it ([`settings::migrate`] reads older layouts).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Synthesis {
    pub method: Method,
    pub path: PathKind,
    /// Detail transfer: screened-Poisson weight of the generated frame (0 = all detail).
    pub lambda: f32,
    pub alpha: f32,
    pub beta: f32,
    pub k: usize,
    pub align: Align,
    /// Detail transfer: what the detail goes onto.
    pub structure: Structure,
    /// The warp's motion, sampling and blend (the warp method, and detail transfer on the
    /// warp's structure).
    pub warp: WarpOptions,
    /// Detail transfer: fall back to the structure where a candidate's alignment is not trusted.
    pub trust: bool,
    /// Detail transfer: frames over which a change of the chosen candidate dissolves.
    pub dissolve: usize,
    /// Paths through the training frames (manifold and footage paths, and `auto` on far keys):
    /// the graph's neighbours, smoothing, hop cost and pace.
    pub paths: crate::path::ManifoldOptions,
}

impl Synthesis {
    /// The detail-transfer settings these give (the DIS flow's, which are no setting, as the
    /// library's).
    pub fn detail(&self) -> crate::inbetween::DetailParams {
        segments::DetailKey::of(self).params(self.lambda)
    }
}

impl Default for Synthesis {
    fn default() -> Self {
        let d = crate::inbetween::DetailParams::default();
        let (method, path, warp) = (Method::Warp, PathKind::Auto, WarpOptions::default());
        let (lambda, alpha, beta, k, align, structure) = (d.lambda, d.alpha, d.beta, d.k, d.align, d.structure);
        let paths = crate::path::ManifoldOptions::default();
        Self { method, path, lambda, alpha, beta, k, align, structure, warp, trust: d.trust, dissolve: d.dissolve, paths }
    }
}

/// What an export writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportSettings {
    /// Folder of the PNG sequence (`None`: ask).
    pub folder: Option<PathBuf>,
    pub prefix: String,
    /// Digits of the frame number (zero padded).
    pub padding: usize,
    /// Number of the first file.
    pub start_index: u32,
    /// Also write `<prefix>.gif` beside the PNGs.
    pub gif: bool,
    /// Also write `<prefix>.mp4` (H.264, yuv420p, the project's frame rate; needs ffmpeg).
    #[serde(default)]
    pub mp4: bool,
    /// The frames' size: the crop's own in the footage (the default), the model's square,
    /// or one of the crop's shape. A project written before sizes exported the model's.
    #[serde(default = "model_size")]
    pub size: crate::path::sized::OutputSize,
}

/// What an export without a size wrote: the model's square frames.
fn model_size() -> crate::path::sized::OutputSize {
    crate::path::sized::OutputSize::Model
}

impl Default for ExportSettings {
    fn default() -> Self {
        Self {
            folder: None,
            prefix: "frame_".into(),
            padding: 4,
            start_index: 1,
            gif: false,
            mp4: false,
            size: crate::path::sized::OutputSize::Source,
        }
    }
}

/// The document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Project {
    pub format: String,
    pub version: u32,
    /// The layout of `synthesis` ([`SETTINGS_VERSION`] in memory; older files are migrated on
    /// load). Files written before settings had versions have none: version 0.
    pub settings_version: u32,
    /// The source clip. In memory an absolute path (or relative to the working directory);
    /// in the file relative to the project file's folder when it lies inside it, so a project
    /// moved with its clip still finds it ([`Project::load`], [`Project::save`]).
    pub source: PathBuf,
    /// The trained model (same rule).
    pub model: PathBuf,
    /// Crop and resolution used when training a model from the source.
    pub preprocess: Preprocess,
    /// Playback rate of the animation.
    pub fps: f32,
    /// Sorted by time; times are distinct.
    pub keys: Vec<KeyFrame>,
    pub synthesis: Synthesis,
    pub export: ExportSettings,
    /// Next key id to hand out.
    pub next_key_id: u64,
}

/// Errors reading or writing a project.
#[derive(Debug, thiserror::Error)]
pub enum ProjectError {
    #[error("{path}: cannot read: {why}")]
    Read { path: PathBuf, why: String },
    #[error("{path}: cannot write: {why}")]
    Write { path: PathBuf, why: String },
    #[error("{path} is not a CHAD Studio project ({why})")]
    NotAProject { path: PathBuf, why: String },
    #[error("{path} is a project of version {found}; this CHAD Studio reads version {PROJECT_VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: {why}")]
    Invalid { path: PathBuf, why: String },
    #[error("{path}: {source}")]
    Settings { path: PathBuf, source: SettingsError },
}

/// What a `.chad` file on disk holds: a project (JSON) or a trained model (safetensors).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    Project,
    Model,
    Other,
}

/// Looks at the first bytes of `path`.
pub fn sniff(path: &Path) -> FileKind {
    use std::io::Read;
    let mut head = [0u8; 16];
    let n = std::fs::File::open(path).and_then(|mut f| f.read(&mut head)).unwrap_or(0);
    let text = String::from_utf8_lossy(&head[..n]);
    if text.trim_start().starts_with('{') {
        FileKind::Project
    } else if n >= 9 && head[8] == b'{' {
        // safetensors: an 8-byte little-endian header length, then the JSON header.
        FileKind::Model
    } else {
        FileKind::Other
    }
}

impl Project {
    /// An empty project on `source` with `model`.
    pub fn new(source: PathBuf, model: PathBuf, preprocess: Preprocess, fps: f32) -> Self {
        Self {
            format: PROJECT_FORMAT.into(),
            version: PROJECT_VERSION,
            settings_version: SETTINGS_VERSION,
            source,
            model,
            preprocess,
            fps: if fps.is_finite() && fps > 0.0 { fps } else { 25.0 },
            keys: Vec::new(),
            synthesis: Synthesis::default(),
            export: ExportSettings::default(),
            next_key_id: 1,
        }
    }

    /// The key at output frame `time`.
    pub fn key_at(&self, time: u32) -> Option<&KeyFrame> {
        self.keys.iter().find(|k| k.time == time)
    }

    /// The key that output frame `time` shows held, when `time` lies before the first key or
    /// after the last (no in-between is made there: the animation starts and ends on its keys).
    pub fn held_key(&self, time: u32) -> Option<(&KeyFrame, Edge)> {
        let (first, last) = (self.keys.first()?, self.keys.last()?);
        if time < first.time {
            Some((first, Edge::BeforeFirst))
        } else if time > last.time {
            Some((last, Edge::AfterLast))
        } else {
            None
        }
    }

    /// The key with `id`.
    pub fn key(&self, id: KeyId) -> Option<&KeyFrame> {
        self.keys.iter().find(|k| k.id == id)
    }

    /// Output frames from 0 to the last key (at least 1).
    pub fn frame_count(&self) -> u32 {
        self.keys.last().map_or(1, |k| k.time + 1)
    }

    /// `path` resolved against the folder of the project file at `project_path`.
    pub fn resolve(&self, project_path: Option<&Path>, path: &Path) -> PathBuf {
        match project_path.and_then(Path::parent) {
            Some(dir) if path.is_relative() && !dir.as_os_str().is_empty() => dir.join(path),
            _ => path.to_path_buf(),
        }
    }

    /// Checks what serde cannot: version, sorted distinct key times, unique ids, sane settings.
    pub fn validate(&self, path: &Path) -> Result<(), ProjectError> {
        let invalid = |why: String| ProjectError::Invalid { path: path.to_path_buf(), why };
        if self.format != PROJECT_FORMAT {
            return Err(ProjectError::NotAProject { path: path.to_path_buf(), why: format!("format `{}`", self.format) });
        }
        if self.version != PROJECT_VERSION {
            return Err(ProjectError::Version { path: path.to_path_buf(), found: self.version });
        }
        if self.settings_version != SETTINGS_VERSION {
            let source = SettingsError::Newer(self.settings_version.into());
            return Err(ProjectError::Settings { path: path.to_path_buf(), source });
        }
        if let Some(w) = self.keys.windows(2).find(|w| w[0].time >= w[1].time) {
            return Err(invalid(format!("keyframes at times {} and {} are out of order", w[0].time, w[1].time)));
        }
        let mut ids: Vec<u64> = self.keys.iter().map(|k| k.id.0).collect();
        ids.sort_unstable();
        if ids.windows(2).any(|w| w[0] == w[1]) || ids.last().is_some_and(|&m| m >= self.next_key_id) {
            return Err(invalid("keyframe ids are not unique".into()));
        }
        let s = &self.synthesis;
        let lambda_ok = s.lambda.is_finite() && s.lambda >= 0.0;
        let fps_ok = self.fps.is_finite() && self.fps > 0.0;
        if !lambda_ok || !fps_ok || !s.alpha.is_finite() || !s.beta.is_finite() {
            return Err(invalid("λ must be ≥ 0, fps > 0, and α and β finite".into()));
        }
        // JSON numbers past f32's range read as infinities.
        if let Some(k) = self.keys.iter().find(|k| k.pose.iter().any(|h| h.from.iter().chain(&h.to).any(|v| !v.is_finite()))) {
            return Err(invalid(format!("the pose of the keyframe at time {} has a handle off any frame (a number too large)", k.time)));
        }
        // The rule the export settings' command keeps: files land in the chosen folder only.
        let e = &self.export;
        if e.prefix.contains(['/', '\\']) || e.padding > 9 {
            return Err(invalid("the export prefix must not contain a path separator, and padding is at most 9".into()));
        }
        Ok(())
    }

    /// Reads and validates a project file.
    pub fn load(path: &Path) -> Result<Self, ProjectError> {
        let text = std::fs::read_to_string(path).map_err(|e| ProjectError::Read { path: path.to_path_buf(), why: e.to_string() })?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| ProjectError::NotAProject { path: path.to_path_buf(), why: e.to_string() })?;
        match value.get("format").and_then(|f| f.as_str()) {
            Some(PROJECT_FORMAT) => {}
            other => {
                let why = other.map_or("no `format` field".to_string(), |f| format!("format `{f}`"));
                return Err(ProjectError::NotAProject { path: path.to_path_buf(), why });
            }
        }
        if let Some(v) = value.get("version").and_then(serde_json::Value::as_u64) {
            if v != u64::from(PROJECT_VERSION) {
                return Err(ProjectError::Version { path: path.to_path_buf(), found: v as u32 });
            }
        }
        let mut value = value;
        migrate_settings(&mut value).map_err(|source| ProjectError::Settings { path: path.to_path_buf(), source })?;
        let mut project: Project =
            serde_json::from_value(value).map_err(|e| ProjectError::Invalid { path: path.to_path_buf(), why: e.to_string() })?;
        project.validate(path)?;
        // Paths in the file are relative to its folder; in memory they are absolute.
        let dir = absolute(path.parent().unwrap_or(Path::new("")));
        project.source = dir.join(&project.source);
        project.model = dir.join(&project.model);
        Ok(project)
    }

    /// Writes the project atomically (temporary file + rename), with the clip's and the
    /// model's paths relative to the project file's folder where they lie inside it.
    pub fn save(&self, path: &Path) -> Result<(), ProjectError> {
        let dir = absolute(path.parent().unwrap_or(Path::new("")));
        let mut file = self.clone();
        file.source = relative_inside(&absolute(&self.source), &dir);
        file.model = relative_inside(&absolute(&self.model), &dir);
        let text = serde_json::to_string_pretty(&file).map_err(|e| ProjectError::Write { path: path.to_path_buf(), why: e.to_string() })?;
        crate::fs::write_atomic(path, text.as_bytes()).map_err(|e| ProjectError::Write { path: path.to_path_buf(), why: format!("{e:#}") })
    }
}

/// A project file's `synthesis` rewritten in the current layout, and its `settings_version`
/// with it ([`settings::migrate`]); a file without settings is left for serde to refuse.
fn migrate_settings(file: &mut serde_json::Value) -> Result<(), SettingsError> {
    let version = file.get("settings_version").map_or(Some(0), serde_json::Value::as_u64);
    let (Some(version), Some(fields)) = (version, file.as_object_mut()) else { return Ok(()) };
    // The current layout is read as it is (and checked by `validate`), not written back.
    if version == u64::from(SETTINGS_VERSION) {
        return Ok(());
    }
    if let Some(stored) = fields.remove("synthesis") {
        let current = settings::migrate(stored, version)?;
        let value = serde_json::to_value(current).map_err(|source| SettingsError::Layout { version, source })?;
        fields.insert("synthesis".into(), value);
        fields.insert("settings_version".into(), SETTINGS_VERSION.into());
    }
    Ok(())
}

/// `path` made absolute against the working directory (not resolving links: a path that does
/// not exist yet stays as written).
fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

/// `path` relative to `dir` when it lies inside it (the project's own folder), else `path`.
fn relative_inside(path: &Path, dir: &Path) -> PathBuf {
    path.strip_prefix(dir).map_or_else(|_| path.to_path_buf(), Path::to_path_buf)
}

#[cfg(test)]
mod tests;
