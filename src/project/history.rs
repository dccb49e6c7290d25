//! Undo/redo over [`apply`]: each applied command that changed the document pushes the
//! document as it was before (documents are small: keys and settings, no pixels). Commands of
//! one gesture (a slider drag) collapse into one undo step.

use super::command::{apply, Bounds, Command, CommandError, Outcome};
use super::Project;

/// Undo and redo stacks.
#[derive(Debug, Clone, Default)]
pub struct History {
    undo: Vec<(Project, Option<u64>)>,
    redo: Vec<Project>,
    /// Set by every change; cleared by [`History::mark_saved`].
    dirty: bool,
}

/// Most undo steps kept.
const LIMIT: usize = 500;

impl History {
    /// Applies `cmd` to `doc`, recording the change.
    pub fn apply(&mut self, doc: &mut Project, cmd: &Command, bounds: &Bounds) -> Result<Outcome, CommandError> {
        self.apply_in(doc, cmd, bounds, None)
    }

    /// [`History::apply`] as part of a gesture: consecutive changes with the same gesture id
    /// (one drag of a value, one spell of typing in a field) undo as one step. A
    /// [`Command::SetSynthesis`] may carry its gesture itself.
    pub fn apply_in(&mut self, doc: &mut Project, cmd: &Command, bounds: &Bounds, gesture: Option<u64>) -> Result<Outcome, CommandError> {
        let before = doc.clone();
        let out = apply(doc, cmd, bounds)?;
        if out.changed {
            let gesture = match cmd {
                Command::SetSynthesis { gesture: Some(g), .. } | Command::SetPose { gesture: Some(g), .. } => Some(*g),
                _ => gesture,
            };
            let same_gesture = gesture.is_some() && self.undo.last().is_some_and(|(_, g)| *g == gesture);
            if !same_gesture {
                self.undo.push((before, gesture));
                if self.undo.len() > LIMIT {
                    self.undo.remove(0);
                }
            }
            self.redo.clear();
            self.dirty = true;
        }
        Ok(out)
    }

    /// Restores the document before the last change. Returns whether there was one.
    pub fn undo(&mut self, doc: &mut Project) -> bool {
        match self.undo.pop() {
            Some((before, _)) => {
                self.redo.push(std::mem::replace(doc, before));
                self.dirty = true;
                true
            }
            None => false,
        }
    }

    /// Re-applies the last undone change. Returns whether there was one.
    pub fn redo(&mut self, doc: &mut Project) -> bool {
        match self.redo.pop() {
            Some(after) => {
                self.undo.push((std::mem::replace(doc, after), None));
                self.dirty = true;
                true
            }
            None => false,
        }
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Whether the document changed since the last [`History::mark_saved`].
    pub fn is_dirty(&self) -> bool {
        self.dirty
    }

    pub fn mark_saved(&mut self) {
        self.dirty = false;
    }

    /// A history without steps whose document is saved nowhere yet (a recovered autosave):
    /// it is unsaved until it is saved.
    pub fn unsaved() -> Self {
        Self { dirty: true, ..Self::default() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::project::tests::sample;
    use crate::project::KeyId;

    #[test]
    fn undo_and_redo_restore_every_state_exactly() {
        let mut doc = sample();
        let mut h = History::default();
        let b = Bounds::default();
        let mut states = vec![doc.clone()];
        for cmd in [
            Command::AddKey { time: 4, source_frame: 7 },
            Command::MoveKey { id: KeyId(2), time: 20 },
            Command::DeleteKey { id: KeyId(1) },
            Command::SetFps { fps: 12.0 },
        ] {
            h.apply(&mut doc, &cmd, &b).unwrap();
            states.push(doc.clone());
        }
        for want in states.iter().rev().skip(1) {
            assert!(h.undo(&mut doc));
            assert_eq!(&doc, want);
        }
        assert!(!h.undo(&mut doc));
        for want in states.iter().skip(1) {
            assert!(h.redo(&mut doc));
            assert_eq!(&doc, want);
        }
        assert!(!h.redo(&mut doc));
    }

    #[test]
    fn one_slider_gesture_is_one_undo_step_and_no_op_commands_are_not_recorded() {
        let mut doc = sample();
        let original = doc.clone();
        let mut h = History::default();
        let b = Bounds::default();
        for (i, l) in [0.1f32, 0.3, 0.7].into_iter().enumerate() {
            let mut s = doc.synthesis;
            s.lambda = l;
            h.apply(&mut doc, &Command::SetSynthesis { synthesis: s, gesture: Some(1) }, &b).unwrap();
            assert_eq!(doc.synthesis.lambda, l, "step {i}");
        }
        let fps = doc.fps;
        h.apply(&mut doc, &Command::SetFps { fps }, &b).unwrap();
        assert!(h.undo(&mut doc));
        assert_eq!(doc, original);
        assert!(!h.can_undo());
        // A new edit after undo drops the redo stack.
        h.apply(&mut doc, &Command::SetFps { fps: 10.0 }, &b).unwrap();
        assert!(!h.can_redo());
    }

    #[test]
    fn any_command_in_one_gesture_is_one_step_and_the_next_gesture_another() {
        let mut doc = sample();
        let original = doc.clone();
        let mut h = History::default();
        let b = Bounds::default();
        for fps in [13.0, 14.0, 15.0] {
            h.apply_in(&mut doc, &Command::SetFps { fps }, &b, Some(7)).unwrap();
        }
        let after_first = doc.clone();
        for fps in [20.0, 21.0] {
            h.apply_in(&mut doc, &Command::SetFps { fps }, &b, Some(8)).unwrap();
        }
        // Without a gesture every change is its own step.
        h.apply_in(&mut doc, &Command::SetFps { fps: 30.0 }, &b, None).unwrap();
        h.apply_in(&mut doc, &Command::SetFps { fps: 31.0 }, &b, None).unwrap();
        assert!(h.undo(&mut doc) && h.undo(&mut doc));
        assert_eq!(doc.fps, 21.0);
        assert!(h.undo(&mut doc));
        assert_eq!(doc, after_first);
        assert!(h.undo(&mut doc));
        assert_eq!(doc, original);
        assert!(!h.can_undo());
    }
}
