//! Actions: what the artist asks for that is not a document edit — files, dialogs, playback,
//! jobs. Panels push them; [`EditorApp::act`] runs them, never anything slow: files are read
//! and written on the worker's `chad-files` thread ([`super::files`]), the rest are jobs.

use std::path::PathBuf;

use super::dialogs::Pick;
use super::state::{AddedTake, Dialog, Leave, NewModel, Playback, TakeProbe};
use super::EditorApp;
use crate::model::gan::train::GanConfig;
use crate::model::train::TrainConfig;
use crate::project::{Command, Project};
use crate::video::Preprocess;
use crate::worker::{ExportJob, FileJob, Job, Task, TrainRequest};

/// A request from the UI.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Opens a project, a model (new project around it) or a video (new model dialog).
    OpenPath(PathBuf),
    Pick(Pick),
    Save,
    SaveAs(PathBuf),
    /// The model or source file of the project was found elsewhere.
    Located {
        model: bool,
        path: PathBuf,
    },
    ExportTo(PathBuf),
    CancelTask(Task),
    StartTraining,
    PauseTraining(bool),
    CancelTraining,
    UseGpu(bool),
    PlayPause,
    Step(i64),
    Home,
    End,
    AddKey,
    /// Delete: the pose tool's selected handle, else the selected keyframe.
    DeleteSelected,
    /// The selected keyframe (the inspector's button).
    DeleteKeyframe,
    RecoverAutosave,
    OpenDemo,
    /// A file dialog was cancelled.
    PickCancelled(Pick),
    /// The desktop's file dialog could not be shown (why): the editor's own opens instead.
    PickFailed {
        pick: Pick,
        why: String,
    },
    /// The new model's file, chosen in a file dialog.
    ModelOut(PathBuf),
    /// Another take (video, GIF or folder) for the new model, chosen in a file dialog.
    AddTake(PathBuf),
    /// Takes the new-model dialog's added take `index` (0: take 2) off its list.
    RemoveTake(usize),
    /// The answer to "unsaved changes": save first (`true`) or discard them, then go on.
    LeaveUnsaved {
        save: bool,
    },
}

impl EditorApp {
    /// Runs an action.
    pub fn act(&mut self, action: Action) {
        match action {
            Action::OpenPath(path) => self.open_path(path),
            Action::Pick(p) => self.pick(p),
            Action::Save => match self.doc_path.clone() {
                Some(p) => self.save_to(p),
                None => self.pick(Pick::SaveProject),
            },
            Action::SaveAs(p) => self.save_to(p),
            Action::Located { model, path } => {
                self.command(&if model { Command::SetModel(path) } else { Command::SetSource(path) });
                self.reopen();
            }
            Action::ExportTo(folder) => self.start_export(folder),
            Action::CancelTask(task) => {
                for r in self.ui.running.iter().filter(|r| r.task == task) {
                    if let Some(c) = &r.cancel {
                        c.cancel();
                    }
                }
            }
            Action::StartTraining => self.start_training(),
            Action::PauseTraining(on) => {
                self.worker.train_control.pause(on);
                self.ui.train.paused = on;
            }
            Action::CancelTraining => self.worker.train_control.cancel(),
            Action::UseGpu(on) => {
                self.ui.use_gpu = on;
                self.ui.clear_segments();
                self.sent = None;
                self.worker.send(Job::UseGpu(on));
            }
            Action::PlayPause => {
                self.ui.playback = match self.ui.playback {
                    Playback::Playing { .. } => Playback::Stopped,
                    Playback::Stopped => self.playing_from_playhead(),
                }
            }
            Action::Step(d) => {
                self.ui.playback = Playback::Stopped;
                let last = i64::from(self.doc.frame_count().max(1) - 1);
                self.ui.playhead = (i64::from(self.ui.playhead) + d).clamp(0, last.max(0)) as u32;
            }
            Action::Home => {
                self.ui.playback = Playback::Stopped;
                self.ui.playhead = 0;
            }
            Action::End => {
                self.ui.playback = Playback::Stopped;
                self.ui.playhead = self.doc.frame_count() - 1;
            }
            Action::AddKey => self.command(&Command::AddKey { time: self.ui.playhead, source_frame: self.ui.scrub }),
            Action::DeleteSelected if super::pose_tool::delete_selected(self) => {}
            Action::DeleteSelected | Action::DeleteKeyframe => {
                if let Some(id) = self.ui.selected.take() {
                    self.command(&Command::DeleteKey { id });
                }
            }
            Action::RecoverAutosave => {
                if let Some(path) = self.config.autosave_path() {
                    self.file_job(FileJob::Recover { path }, "reading the autosave".into());
                }
            }
            a @ (Action::PickCancelled(_) | Action::PickFailed { .. } | Action::ModelOut(_)) => self.pick_answered(a),
            Action::AddTake(path) => self.add_take(path),
            Action::RemoveTake(index) => {
                if let Dialog::NewModel(nm) = &mut self.ui.dialog {
                    if index < nm.takes.len() {
                        nm.takes.remove(index);
                    }
                }
            }
            Action::LeaveUnsaved { save } => self.leave_unsaved(save),
            Action::OpenDemo => {
                self.replace_doc(super::demo_project(), None);
            }
        }
    }

    /// A file dialog's answer other than a path for a file action: a cancel, a failure (the
    /// editor's own dialog opens instead), the new model's file.
    fn pick_answered(&mut self, action: Action) {
        match action {
            Action::PickCancelled(pick) => {
                // "Save, then go on" waits for no save that was called off.
                if pick == Pick::SaveProject {
                    self.ui.after_save = None;
                }
                self.ui.tell("file dialog cancelled: nothing was chosen");
            }
            Action::PickFailed { pick, why } => {
                self.dialogs.open_in_app(pick, &self.pick_start(pick));
                self.ui.tell(format!("the desktop's file dialog could not be shown ({why}): CHAD Studio's own is open"));
            }
            Action::ModelOut(path) => self.set_model_out(path.display().to_string()),
            _ => {}
        }
    }

    /// Asks for a file for `pick` (the desktop's dialog, or the editor's own).
    fn pick(&mut self, pick: Pick) {
        let start = self.pick_start(pick);
        self.dialogs.pick(pick, &start);
    }

    /// Where a file dialog starts: the new model's file as the new-model dialog has it (another
    /// take: the first's folder), else
    /// the project's folder (a new file named in it), else the working folder.
    fn pick_start(&self, pick: Pick) -> PathBuf {
        match (pick, &self.ui.dialog) {
            (Pick::ModelOut, Dialog::NewModel(nm)) => return PathBuf::from(nm.out.trim()),
            // Another take is most likely beside the first.
            (Pick::AddTake, Dialog::NewModel(nm)) => return nm.video.parent().map_or_else(|| PathBuf::from("."), PathBuf::from),
            _ => {}
        }
        let folder = self.doc_path.as_deref().and_then(std::path::Path::parent).map_or_else(|| PathBuf::from("."), PathBuf::from);
        match pick {
            Pick::SaveProject => {
                folder.join(self.doc_path.as_deref().and_then(|p| p.file_name()).unwrap_or(std::ffi::OsStr::new("animation.chad")))
            }
            _ => folder,
        }
    }

    /// Playback from the playhead (from the start when it is on the last frame).
    fn playing_from_playhead(&self) -> Playback {
        let from = if self.ui.playhead + 1 >= self.doc.frame_count() { 0 } else { self.ui.playhead };
        Playback::Playing { since_secs: self.dialogs.ctx.input(|i| i.time), from_frame: from }
    }

    /// Makes `doc` the document; with unsaved edits it asks first (Save / Discard / Cancel).
    pub(super) fn replace_doc(&mut self, doc: Project, path: Option<PathBuf>) {
        if self.history.is_dirty() {
            self.ui.dialog = Dialog::Unsaved(Leave::Replace(Box::new((doc, path))));
            return;
        }
        self.doc = doc;
        self.doc_path = path;
        self.history = crate::project::History::default();
        self.ui.selected = None;
        self.ui.playhead = 0;
        self.ui.scrub = self.doc.keys.first().map_or(0, |k| k.source_frame);
        self.reopen();
    }

    /// A video (or a folder of frames) was opened: it starts a new, untitled project, once the
    /// one open is saved or its edits discarded (asked first, as on quit).
    pub(super) fn open_video(&mut self, video: PathBuf) {
        if self.history.is_dirty() {
            self.ui.dialog = Dialog::Unsaved(Leave::NewVideo(video));
            return;
        }
        self.start_from_video(video);
    }

    /// Starts a new, untitled project on `video` and opens the new-model dialog on it. Nothing
    /// of the project that was open stays: not its keys, messages, pictures or model (the
    /// worker forgets them too), nor a training run or a load of it still under way.
    pub(super) fn start_from_video(&mut self, video: PathBuf) {
        // The new model goes beside the project that was open, if it had a file.
        let beside = self.doc_path.clone();
        if self.ui.train.running {
            self.worker.train_control.cancel();
        }
        for r in self.ui.running.iter().filter(|r| r.task == Task::Open) {
            if let Some(c) = &r.cancel {
                c.cancel();
            }
        }
        self.ui.forget_project();
        self.sent = None;
        self.worker.send(Job::Close);
        self.doc = Project::new(video.clone(), PathBuf::new(), Preprocess::default(), 25.0);
        self.doc_path = None;
        self.history = crate::project::History::default();
        self.dirty_since = None;
        self.new_model_dialog(video, beside.as_deref());
    }

    /// The new-model dialog on a video or a folder of frames, its first frame probed, the
    /// model's file by default beside `project` (or in the data folder).
    pub(super) fn new_model_dialog(&mut self, video: PathBuf, project: Option<&std::path::Path>) {
        let out = super::config::default_model_path(&video, project);
        self.ui.dialog = Dialog::NewModel(Box::new(NewModel::new(video.clone(), String::new())));
        self.worker.send(Job::Probe { path: video });
        self.set_model_out(out.display().to_string());
    }

    /// Adds a take to the new-model dialog's list and probes it (a takes file is no take: the
    /// list says so).
    fn add_take(&mut self, path: PathBuf) {
        let Dialog::NewModel(nm) = &mut self.ui.dialog else { return };
        let is_takes = |p: &std::path::Path| p.extension().is_some_and(|e| e.eq_ignore_ascii_case(crate::video::TAKES_EXT));
        let probe = if is_takes(&path) {
            TakeProbe::Failed("it is a takes file itself: add its takes one by one".into())
        } else if is_takes(&nm.video) {
            TakeProbe::Failed("take 1 is a takes file already: list this take in that file".into())
        } else {
            TakeProbe::Probing
        };
        let probing = probe == TakeProbe::Probing;
        nm.takes.push(AddedTake { path: path.clone(), probe });
        if probing {
            self.worker.send(Job::Probe { path });
        }
    }

    /// The new model's file as typed or chosen; whether it can be written is found out on the
    /// files thread ([`EditorApp::model_out_checked`]).
    pub(super) fn set_model_out(&mut self, text: String) {
        let Dialog::NewModel(nm) = &mut self.ui.dialog else { return };
        nm.out = text;
        nm.out_check = None;
        let path = PathBuf::from(nm.out.trim());
        if !path.as_os_str().is_empty() {
            self.worker.send_file(FileJob::CheckWritable { path });
        }
    }

    /// Whether the new model's file `path` can be written, if the dialog still names it.
    pub(super) fn model_out_checked(&mut self, path: &std::path::Path, answer: Result<(), crate::worker::JobError>) {
        if let Dialog::NewModel(nm) = &mut self.ui.dialog {
            if std::path::Path::new(nm.out.trim()) == path {
                nm.out_check = Some((path.to_path_buf(), answer));
            }
        }
    }

    fn start_export(&mut self, folder: PathBuf) {
        let Some(first) = self.doc.keys.first().map(crate::project::KeyFrame::key_ref) else {
            self.ui.error("nothing to export: add keyframes first", None);
            return;
        };
        let cancel = self.ui.start(Task::Export, "exporting");
        let mut settings = self.doc.export.clone();
        settings.folder = Some(folder.clone());
        if settings != self.doc.export {
            self.command(&Command::SetExport(settings.clone()));
        }
        self.worker.send(Job::Export(ExportJob {
            specs: crate::project::segment_specs(&self.doc),
            synthesis: self.doc.synthesis,
            first,
            poses: crate::project::pose_table(&self.doc),
            folder,
            settings,
            fps: self.doc.fps,
            cancel,
        }));
        self.ui.dialog = Dialog::None;
    }

    /// Train in the new-model dialog: one video trains at once; several takes are listed in a
    /// takes file beside the model first (written on the files thread), and training starts on
    /// it once it is written ([`EditorApp::takes_written`]).
    fn start_training(&mut self) {
        let Dialog::NewModel(nm) = &self.ui.dialog else { return };
        let Some(list) = nm.takes_file() else {
            let video = nm.video.clone();
            self.train_on(video);
            return;
        };
        if let Some(why) = nm.takes_refused() {
            self.ui.error(why, None);
            return;
        }
        let takes = nm.take_paths();
        let message = format!("writing the takes file {}", list.display());
        self.file_job(FileJob::WriteTakes { path: list, takes }, message);
    }

    /// The takes file `list` is written: training starts on it, if the dialog still trains
    /// those takes into the model beside it.
    pub(super) fn takes_written(&mut self, list: &std::path::Path) {
        if matches!(&self.ui.dialog, Dialog::NewModel(nm) if nm.takes_file().as_deref() == Some(list) && nm.takes_refused().is_none()) {
            self.train_on(list.to_path_buf());
        }
    }

    /// Trains the dialog's model on `video`: its video, or the takes file listing its takes.
    /// The project's source becomes `video`, so it saves and opens again as it trained.
    fn train_on(&mut self, video: PathBuf) {
        let Dialog::NewModel(nm) = &self.ui.dialog else { return };
        let nm = nm.as_ref().clone();
        let preprocess = Preprocess { crop: nm.crop(), res: nm.res, range: None, stride: 1 };
        if let Err(e) = preprocess.validate() {
            self.ui.error(e.to_string(), None);
            return;
        }
        let out = PathBuf::from(nm.out.trim());
        if out.as_os_str().is_empty() {
            self.ui.error("say where the model is written first", None);
            return;
        }
        let mut config = TrainConfig::default();
        let gan = GanConfig::default();
        if nm.quick {
            config.final_epochs = 4;
            config.epochs_per_stage = 2;
            config.grow_frames = 200;
        }
        let fps = nm.fps.unwrap_or(25.0) as f32;
        // The new, untitled project the video started ([`EditorApp::start_from_video`]), now
        // with its crop and its model's file.
        self.doc = Project::new(video.clone(), out.clone(), preprocess.clone(), fps);
        self.history = crate::project::History::default();
        self.ui.notice = None;
        self.ui.train = super::state::TrainView { running: true, out: Some(out.clone()), ..Default::default() };
        // Resumes the checkpoint of an earlier run on this video, if the trainer finds one.
        self.worker.send(Job::Train(TrainRequest { video, preprocess, out, resume: true, config, gan: nm.gan.then_some(gan) }));
        self.ui.dialog = Dialog::None;
    }
}
