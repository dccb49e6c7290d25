//! Every edit of a [`Project`] is a [`Command`] value applied by [`apply`], the one place
//! that changes the document. The UI only emits commands; [`super::History`] wraps `apply`
//! with undo/redo.

use std::path::PathBuf;

use super::{ExportSettings, KeyFrame, KeyId, Project, SegmentChoice, Synthesis};
use crate::path::Ease;
use crate::video::Preprocess;

/// One document edit.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Puts `source_frame` at output frame `time`: a new key, or the existing key there now
    /// shows that frame.
    AddKey {
        time: u32,
        source_frame: u32,
    },
    /// Retimes a key.
    MoveKey {
        id: KeyId,
        time: u32,
    },
    DeleteKey {
        id: KeyId,
    },
    /// Changes the source frame a key shows.
    SetKeySource {
        id: KeyId,
        source_frame: u32,
    },
    /// The handles of key `id`'s pose (empty: the plain source frame). Commands with the same
    /// `gesture` (one drag of a handle) undo as one.
    SetPose {
        id: KeyId,
        handles: Vec<crate::pose::Handle>,
        gesture: Option<u64>,
    },
    /// Timing of the segment starting at key `id`.
    SetEase {
        id: KeyId,
        ease: Ease,
    },
    /// The path, method and via frames of the segment starting at key `id`.
    SetSegment {
        id: KeyId,
        segment: SegmentChoice,
    },
    /// Makes the segment starting at key `id` have `inbetweens` frames, shifting every later key.
    SetInbetweens {
        id: KeyId,
        inbetweens: u32,
    },
    /// Synthesis settings. Commands with the same `gesture` (one slider drag) undo as one.
    SetSynthesis {
        synthesis: Synthesis,
        gesture: Option<u64>,
    },
    SetFps {
        fps: f32,
    },
    SetExport(ExportSettings),
    /// Points the project at a (moved) source clip.
    SetSource(PathBuf),
    /// Points the project at a (moved or newly trained) model.
    SetModel(PathBuf),
    SetPreprocess(Preprocess),
}

/// What the document allows that it cannot know alone: the source frames the model knows.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Bounds {
    /// First and last source frame number a key may show (`None`: not known yet, accept any).
    pub source_frames: Option<(u32, u32)>,
}

/// Why a command was refused (the document is unchanged).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("source frame {} is out of range: the model knows frames {}..={}", crate::video::number_label(*frame), crate::video::number_label(*first), crate::video::number_label(*last))]
    FrameOutOfRange { frame: u32, first: u32, last: u32 },
    #[error("there is no keyframe with id {0}")]
    NoSuchKey(u64),
    #[error("output frame {0} already has a keyframe")]
    TimeTaken(u32),
    #[error("{0}")]
    Invalid(String),
}

/// What an applied command did, for the UI (e.g. select the key it made).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Outcome {
    /// The key the command created or changed.
    pub key: Option<KeyId>,
    /// Whether the document changed.
    pub changed: bool,
}

fn check_frame(bounds: &Bounds, frame: u32) -> Result<(), CommandError> {
    match bounds.source_frames {
        Some((first, last)) if frame < first || frame > last => Err(CommandError::FrameOutOfRange { frame, first, last }),
        _ => Ok(()),
    }
}

/// A pose's handles must be few enough and inside the model's frames (a handle just placed,
/// not yet dragged, is allowed: it is not part of the solve until it moves or is pinned).
fn check_pose(handles: &[crate::pose::Handle], res: u32) -> Result<(), CommandError> {
    if handles.len() > crate::pose::MAX_HANDLES {
        return Err(CommandError::Invalid(format!("a pose has at most {} handles", crate::pose::MAX_HANDLES)));
    }
    let max = res.saturating_sub(1) as f32;
    let inside = |v: [f32; 2]| v.iter().all(|c| c.is_finite() && (0.0..=max).contains(c));
    match handles.iter().position(|h| !inside(h.from) || !inside(h.to)) {
        Some(i) => Err(CommandError::Invalid(format!("pose handle {i} lies outside the {res}×{res} frame"))),
        None => Ok(()),
    }
}

fn index_of(doc: &Project, id: KeyId) -> Result<usize, CommandError> {
    doc.keys.iter().position(|k| k.id == id).ok_or(CommandError::NoSuchKey(id.0))
}

/// Puts `source_frame` at output frame `time`: the key already there shows it, or a new key
/// does. Returns that key.
fn add_key(doc: &mut Project, time: u32, source_frame: u32) -> KeyId {
    if let Some(k) = doc.keys.iter_mut().find(|k| k.time == time) {
        k.source_frame = source_frame;
        return k.id;
    }
    let id = KeyId(doc.next_key_id);
    doc.next_key_id += 1;
    let at = doc.keys.partition_point(|k| k.time < time);
    doc.keys.insert(at, KeyFrame { id, time, source_frame, ease: Ease::Linear, pose: Vec::new(), segment: SegmentChoice::default() });
    id
}

/// Retimes key `id` to `time`, keeping the keys in time order.
fn move_key(doc: &mut Project, id: KeyId, time: u32) -> Result<(), CommandError> {
    let i = index_of(doc, id)?;
    if doc.keys.iter().any(|k| k.time == time && k.id != id) {
        return Err(CommandError::TimeTaken(time));
    }
    let mut key = doc.keys.remove(i);
    key.time = time;
    let at = doc.keys.partition_point(|k| k.time < time);
    doc.keys.insert(at, key);
    Ok(())
}

/// Gives the segment starting at key `id` `inbetweens` frames by shifting every later key.
fn set_inbetweens(doc: &mut Project, id: KeyId, inbetweens: u32) -> Result<(), CommandError> {
    let i = index_of(doc, id)?;
    let Some(next) = doc.keys.get(i + 1).map(|k| k.time) else {
        return Err(CommandError::Invalid("the last keyframe starts no segment".into()));
    };
    let want = doc.keys[i].time.checked_add(inbetweens + 1).ok_or_else(|| CommandError::Invalid("too many in-betweens".into()))?;
    let shift = i64::from(want) - i64::from(next);
    for k in &mut doc.keys[i + 1..] {
        k.time = u32::try_from(i64::from(k.time) + shift).map_err(|_| CommandError::Invalid("too many in-betweens".into()))?;
    }
    Ok(())
}

/// Gives the segment starting at key `id` its own choices: a key that starts a segment, and
/// via frames the model knows, no more than a segment holds.
fn set_segment(doc: &mut Project, id: KeyId, segment: &SegmentChoice, bounds: &Bounds) -> Result<(), CommandError> {
    let i = index_of(doc, id)?;
    if i + 1 == doc.keys.len() && !segment.is_default() {
        return Err(CommandError::Invalid("the last keyframe starts no segment".into()));
    }
    crate::path::Via::new(&segment.via).map_err(|e| CommandError::Invalid(e.to_string()))?;
    if segment.directness > 100 {
        return Err(CommandError::Invalid(format!("directness is a percentage (0 to 100), got {}", segment.directness)));
    }
    for &frame in &segment.via {
        check_frame(bounds, frame)?;
    }
    doc.keys[i].segment.clone_from(segment);
    Ok(())
}

/// Synthesis settings a command may set: λ ≥ 0, α and β finite (k may be 0: the keys are
/// detail transfer's candidates on either structure).
fn check_synthesis(synthesis: &Synthesis) -> Result<(), CommandError> {
    if !(synthesis.lambda.is_finite() && synthesis.lambda >= 0.0) {
        return Err(CommandError::Invalid(format!("λ must be ≥ 0, got {}", synthesis.lambda)));
    }
    if !synthesis.alpha.is_finite() || !synthesis.beta.is_finite() {
        return Err(CommandError::Invalid("α and β must be finite".into()));
    }
    Ok(())
}

/// Applies `cmd` to `doc`. On error `doc` is unchanged.
pub fn apply(doc: &mut Project, cmd: &Command, bounds: &Bounds) -> Result<Outcome, CommandError> {
    let before = doc.clone();
    let key = apply_inner(doc, cmd, bounds)?;
    Ok(Outcome { key, changed: *doc != before })
}

fn apply_inner(doc: &mut Project, cmd: &Command, bounds: &Bounds) -> Result<Option<KeyId>, CommandError> {
    match cmd {
        Command::AddKey { time, source_frame } => {
            check_frame(bounds, *source_frame)?;
            Ok(Some(add_key(doc, *time, *source_frame)))
        }
        Command::MoveKey { id, time } => {
            move_key(doc, *id, *time)?;
            Ok(Some(*id))
        }
        Command::DeleteKey { id } => {
            let i = index_of(doc, *id)?;
            doc.keys.remove(i);
            Ok(None)
        }
        Command::SetKeySource { id, source_frame } => {
            check_frame(bounds, *source_frame)?;
            let i = index_of(doc, *id)?;
            doc.keys[i].source_frame = *source_frame;
            Ok(Some(*id))
        }
        Command::SetPose { id, handles, .. } => {
            let i = index_of(doc, *id)?;
            check_pose(handles, doc.preprocess.res)?;
            doc.keys[i].pose.clone_from(handles);
            Ok(Some(*id))
        }
        Command::SetEase { id, ease } => {
            let i = index_of(doc, *id)?;
            doc.keys[i].ease = *ease;
            Ok(Some(*id))
        }
        Command::SetSegment { id, segment } => {
            set_segment(doc, *id, segment, bounds)?;
            Ok(Some(*id))
        }
        Command::SetInbetweens { id, inbetweens } => {
            set_inbetweens(doc, *id, *inbetweens)?;
            Ok(Some(*id))
        }
        Command::SetSynthesis { synthesis, .. } => {
            check_synthesis(synthesis)?;
            doc.synthesis = *synthesis;
            Ok(None)
        }
        Command::SetFps { fps } => {
            if !(fps.is_finite() && *fps > 0.0 && *fps <= 240.0) {
                return Err(CommandError::Invalid(format!("frame rate must be in (0, 240], got {fps}")));
            }
            doc.fps = *fps;
            Ok(None)
        }
        Command::SetExport(e) => {
            if e.prefix.contains(['/', '\\']) || e.padding > 9 {
                return Err(CommandError::Invalid("the prefix must not contain a path separator, and padding is at most 9".into()));
            }
            doc.export = e.clone();
            Ok(None)
        }
        Command::SetSource(p) => {
            doc.source = p.clone();
            Ok(None)
        }
        Command::SetModel(p) => {
            doc.model = p.clone();
            Ok(None)
        }
        Command::SetPreprocess(p) => {
            p.validate().map_err(|e| CommandError::Invalid(e.to_string()))?;
            doc.preprocess = p.clone();
            Ok(None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::project::tests::sample;

    const B: Bounds = Bounds { source_frames: Some((0, 100)) };

    fn times(p: &Project) -> Vec<(u32, u32)> {
        p.keys.iter().map(|k| (k.time, k.source_frame)).collect()
    }

    #[test]
    fn add_inserts_in_time_order_or_replaces_the_frame_at_that_time() {
        let mut p = sample();
        let out = apply(&mut p, &Command::AddKey { time: 5, source_frame: 20 }, &B).unwrap();
        assert_eq!(times(&p), vec![(0, 10), (5, 20), (12, 40), (30, 90)]);
        assert_eq!(out.key, Some(KeyId(4)));
        let out = apply(&mut p, &Command::AddKey { time: 12, source_frame: 41 }, &B).unwrap();
        assert_eq!(out.key, Some(KeyId(2)));
        assert_eq!(times(&p), vec![(0, 10), (5, 20), (12, 41), (30, 90)]);
    }

    #[test]
    fn refused_commands_leave_the_document_alone() {
        let mut p = sample();
        let before = p.clone();
        assert_eq!(
            apply(&mut p, &Command::AddKey { time: 3, source_frame: 101 }, &B),
            Err(CommandError::FrameOutOfRange { frame: 101, first: 0, last: 100 })
        );
        assert_eq!(apply(&mut p, &Command::MoveKey { id: KeyId(1), time: 12 }, &B), Err(CommandError::TimeTaken(12)));
        assert_eq!(apply(&mut p, &Command::DeleteKey { id: KeyId(9) }, &B), Err(CommandError::NoSuchKey(9)));
        let mut s = p.synthesis;
        s.lambda = f32::NAN;
        assert!(apply(&mut p, &Command::SetSynthesis { synthesis: s, gesture: None }, &B).is_err());
        assert_eq!(p, before);
    }

    /// k = 0 (detail transfer from the keys alone, as the inspector's slider offers on either
    /// structure) is a setting, and the project it is in saves and reads back.
    #[test]
    fn detail_from_the_keys_alone_is_accepted_and_reads_back() {
        let mut p = sample();
        let s = Synthesis { k: 0, ..p.synthesis };
        apply(&mut p, &Command::SetSynthesis { synthesis: s, gesture: None }, &B).unwrap();
        assert_eq!(p.synthesis.k, 0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.chad");
        p.save(&path).unwrap();
        assert_eq!(Project::load(&path).unwrap().synthesis.k, 0);
    }

    #[test]
    fn a_segment_choice_stays_with_its_key_and_bad_ones_are_refused() {
        use crate::path::PathKind;
        let mut p = sample();
        let choice = SegmentChoice { path: Some(PathKind::Footage), method: None, via: vec![50, 20], directness: 40 };
        apply(&mut p, &Command::SetSegment { id: KeyId(2), segment: choice.clone() }, &B).unwrap();
        assert_eq!(p.key(KeyId(2)).unwrap().segment, choice);
        // Retimed, the key keeps its segment's choices.
        apply(&mut p, &Command::MoveKey { id: KeyId(2), time: 20 }, &B).unwrap();
        assert_eq!(p.key(KeyId(2)).unwrap().segment, choice);
        let before = p.clone();
        let far = SegmentChoice { via: vec![101], ..SegmentChoice::default() };
        assert_eq!(
            apply(&mut p, &Command::SetSegment { id: KeyId(2), segment: far }, &B),
            Err(CommandError::FrameOutOfRange { frame: 101, first: 0, last: 100 })
        );
        let many = SegmentChoice { via: vec![1; crate::path::MAX_VIA + 1], ..SegmentChoice::default() };
        assert!(apply(&mut p, &Command::SetSegment { id: KeyId(2), segment: many }, &B).is_err());
        let over = SegmentChoice { directness: 101, ..SegmentChoice::default() };
        assert!(apply(&mut p, &Command::SetSegment { id: KeyId(2), segment: over }, &B).is_err());
        assert!(apply(&mut p, &Command::SetSegment { id: KeyId(3), segment: choice }, &B).is_err());
        assert_eq!(p, before);
    }

    #[test]
    fn move_keeps_keys_sorted_and_set_inbetweens_shifts_later_keys() {
        let mut p = sample();
        apply(&mut p, &Command::MoveKey { id: KeyId(1), time: 20 }, &B).unwrap();
        assert_eq!(times(&p), vec![(12, 40), (20, 10), (30, 90)]);
        apply(&mut p, &Command::SetInbetweens { id: KeyId(2), inbetweens: 3 }, &B).unwrap();
        assert_eq!(times(&p), vec![(12, 40), (16, 10), (26, 90)]);
        assert!(apply(&mut p, &Command::SetInbetweens { id: KeyId(3), inbetweens: 3 }, &B).is_err());
    }
}
