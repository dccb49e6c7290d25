//! The editor's files: opening, saving, autosaving, the recent list and the screenshot are
//! [`FileJob`]s for the worker's `chad-files` thread, and what comes back is handled here, so
//! the UI never waits on a disk. While any is under way the status bar says so ("Files");
//! errors land in it as before. A save marks the document saved only if it is still the one
//! written, and "save, then close or open another" goes on only once the file is written.

use super::state::{Dialog, Leave};
use super::EditorApp;
use crate::worker::{FileDone, FileJob, FileTask, JobError, Task};
use std::path::{Path, PathBuf};

/// Seconds after the first unsaved edit before the autosave.
const AUTOSAVE_SECS: u64 = 20;

/// A file's name for the status bar.
fn name(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

impl EditorApp {
    /// Sends file work, shown in the status bar until it is answered.
    pub(super) fn file_job(&mut self, job: FileJob, message: String) {
        self.ui.file_jobs += 1;
        self.ui.progress(Task::File, 0, 0, message);
        self.worker.send_file(job);
    }

    /// Reads what `path` is (a project, a model or a video); [`file_done`] goes on from there.
    pub(super) fn open_path(&mut self, path: PathBuf) {
        let message = format!("reading {}", name(&path));
        self.file_job(FileJob::Open { path }, message);
    }

    /// Writes the document to `path` (`.chad` added when it has no extension).
    pub(super) fn save_to(&mut self, path: PathBuf) {
        let path = if path.extension().is_none() { path.with_extension("chad") } else { path };
        // The document keeps absolute paths; the file stores them relative to its folder where
        // they lie inside it, so neither undo after Save As nor moving the folder breaks them.
        let message = format!("saving {}", name(&path));
        self.file_job(FileJob::Save { path, doc: Box::new(self.doc.clone()) }, message);
    }

    /// Puts `path` first in the recent list, written in the background (failures ignored).
    pub(super) fn add_recent(&mut self, path: &Path) {
        if let Some((path, bytes)) = self.config.add_recent(path) {
            self.worker.send_file(FileJob::Write { path, bytes });
        }
    }

    /// Writes an autosave once the document has had unsaved edits for a while.
    pub(super) fn autosave(&mut self) {
        let Some(since) = self.dirty_since else { return };
        if since.elapsed().as_secs() < AUTOSAVE_SECS {
            return;
        }
        self.dirty_since = None;
        let Some(path) = self.config.autosave_path() else { return };
        if self.history.is_dirty() {
            // Absolute paths: the autosave lives elsewhere than the project.
            let mut doc = self.doc.clone();
            doc.source = self.doc.resolve(self.doc_path.as_deref(), &self.doc.source);
            doc.model = self.doc.resolve(self.doc_path.as_deref(), &self.doc.model);
            self.file_job(FileJob::Autosave { path, doc: Box::new(doc) }, "autosaving".into());
        }
    }

    /// The answer to "unsaved changes": save first (to a file chosen first when the project has
    /// none; going on once the file is written; a failed save says why and leaves nothing) or
    /// discard them, then go on.
    pub(super) fn leave_unsaved(&mut self, save: bool) {
        let Dialog::Unsaved(leave) = std::mem::take(&mut self.ui.dialog) else { return };
        if !save {
            self.leave(leave);
            return;
        }
        self.ui.after_save = Some(leave);
        match self.doc_path.clone() {
            Some(p) => self.save_to(p),
            // No file yet: Save As, going on once the file chosen is written (a cancelled
            // dialog goes nowhere).
            None => self.act(super::Action::Pick(super::dialogs::Pick::SaveProject)),
        }
    }

    /// Goes on with what waited on the "unsaved changes" question.
    pub(super) fn leave(&mut self, leave: Leave) {
        match leave {
            Leave::Close => self.close_now = true,
            Leave::Replace(b) => {
                let (doc, path) = *b;
                self.history.mark_saved();
                self.replace_doc(doc, path);
            }
            Leave::NewVideo(video) => {
                self.history.mark_saved();
                self.start_from_video(video);
            }
            Leave::Recover(doc) => {
                self.history.mark_saved();
                self.recover(*doc);
            }
        }
    }

    /// Makes the recovered autosave the document: untitled, and unsaved until it is saved (the
    /// title shows `●`, and leaving it asks first).
    fn recover(&mut self, doc: crate::project::Project) {
        self.replace_doc(doc, None);
        self.history = crate::project::History::unsaved();
        self.ui.tell("recovered the autosaved project: it is not saved until you save it");
    }

    /// One file job fewer under way.
    fn file_answered(&mut self, task: FileTask) {
        if matches!(task, FileTask::Write | FileTask::CheckWritable) {
            return;
        }
        self.ui.file_jobs = self.ui.file_jobs.saturating_sub(1);
        if self.ui.file_jobs == 0 {
            self.ui.finish(Task::File);
        }
    }
}

/// A [`FileJob`] is done.
pub fn file_done(app: &mut EditorApp, path: PathBuf, done: FileDone) {
    let task = match &done {
        FileDone::Project(_) | FileDone::Model(_) | FileDone::Video => FileTask::Open,
        FileDone::Recovered(_) => FileTask::Recover,
        FileDone::Saved(_) => FileTask::Save,
        FileDone::Autosaved => FileTask::Autosave,
        FileDone::Screenshot => FileTask::Screenshot,
        FileDone::Written => FileTask::Write,
        FileDone::Writable => FileTask::CheckWritable,
        FileDone::TakesWritten => FileTask::WriteTakes,
    };
    app.file_answered(task);
    match done {
        FileDone::Project(doc) => {
            app.add_recent(&path);
            app.replace_doc(*doc, Some(path));
        }
        FileDone::Model(doc) => app.replace_doc(*doc, None),
        FileDone::Video => app.open_video(path),
        FileDone::Recovered(doc) => {
            if app.history.is_dirty() {
                app.ui.dialog = Dialog::Unsaved(Leave::Recover(doc));
            } else {
                app.recover(*doc);
            }
        }
        FileDone::Saved(written) => {
            app.doc_path = Some(path.clone());
            if *written == app.doc {
                app.history.mark_saved();
            }
            app.add_recent(&path);
            app.ui.tell(format!("saved {}", path.display()));
            if let Some(leave) = app.ui.after_save.take() {
                // Edited while the file was written: ask again rather than drop the edit.
                if app.history.is_dirty() {
                    app.ui.dialog = Dialog::Unsaved(leave);
                } else {
                    app.leave(leave);
                }
            }
        }
        FileDone::Autosaved => {
            app.config.has_autosave = true;
        }
        FileDone::Screenshot => {
            if let Some(a) = app.automation.as_mut() {
                a.screenshot_written(Ok(path));
            }
        }
        FileDone::Written => {}
        FileDone::Writable => app.model_out_checked(&path, Ok(())),
        FileDone::TakesWritten => app.takes_written(&path),
    }
}

/// A [`FileJob`] failed: said in the status bar (the screenshot's to the automation, a folder
/// the new model cannot be written in to the new-model dialog).
pub fn file_failed(app: &mut EditorApp, path: &Path, task: FileTask, error: &JobError) {
    app.file_answered(task);
    match task {
        FileTask::Open | FileTask::Recover => app.ui.error(error.to_string(), None),
        FileTask::Save => {
            // Nothing waits on a save that failed: what it would have left stays.
            app.ui.after_save = None;
            app.ui.error(error.to_string(), None);
        }
        FileTask::Autosave => app.ui.error(format!("autosave failed: {error}"), None),
        FileTask::Screenshot => {
            if let Some(a) = app.automation.as_mut() {
                a.screenshot_written(Err(error.clone()));
            }
        }
        FileTask::Write => {}
        FileTask::CheckWritable => app.model_out_checked(path, Err(error.clone())),
        FileTask::WriteTakes => app.ui.error(format!("the takes file could not be written, so training did not start: {error}"), None),
    }
}
