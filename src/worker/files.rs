//! The editor's file I/O on a thread of its own (`chad-files`): reading what a dropped or
//! picked file is (a project, a model's header of up to 100 MB, or neither), saving and
//! autosaving the project, encoding and writing the screenshot. The UI sends a [`FileJob`] and
//! hears [`Event::FileDone`] or [`Event::FileFailed`], so it never waits on a disk, and a save
//! never waits for a render or an export on the worker. Every file is written atomically.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender};

use super::types::WriteRefusal;
use super::{Event, JobError, Repaint};
use crate::model::ModelMeta;
use crate::pixels::Rgba;
use crate::project::command::Bounds;
use crate::project::{sniff, Command, FileKind, Project};

/// File work for the `chad-files` thread.
#[derive(Debug, Clone)]
pub enum FileJob {
    /// Reads what `path` is: a project, a model (its header: a new project around it) or
    /// neither (a video or a folder of frames, to train a model on).
    Open { path: PathBuf },
    /// Reads the autosaved project.
    Recover { path: PathBuf },
    /// Writes the document (paths inside the file's folder stored relative to it).
    Save { path: PathBuf, doc: Box<Project> },
    /// Writes the document as the autosave (paths as given: absolute).
    Autosave { path: PathBuf, doc: Box<Project> },
    /// Encodes an image as PNG and writes it.
    Screenshot { path: PathBuf, image: Rgba },
    /// Writes a small file of the editor's own (the recent-files list).
    Write { path: PathBuf, bytes: Vec<u8> },
    /// Finds out whether a file can be written at `path` (a new model's, before training):
    /// its folder, or the nearest one above it that exists, takes a new file.
    CheckWritable { path: PathBuf },
    /// Writes the takes file a model of several takes trains on ([`crate::video::write_takes`]).
    WriteTakes { path: PathBuf, takes: Vec<PathBuf> },
}

/// Which [`FileJob`] an event answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileTask {
    Open,
    Recover,
    Save,
    Autosave,
    Screenshot,
    Write,
    CheckWritable,
    WriteTakes,
}

/// What a [`FileJob`] did.
#[derive(Debug, Clone)]
pub enum FileDone {
    /// [`FileJob::Open`] read a project file.
    Project(Box<Project>),
    /// [`FileJob::Open`] read a model's header: a new project around it ([`project_around`]).
    Model(Box<Project>),
    /// [`FileJob::Open`] found neither: a video or a folder of frames.
    Video,
    Recovered(Box<Project>),
    /// The document as written: the editor's is saved if it still equals it.
    Saved(Box<Project>),
    Autosaved,
    Screenshot,
    Written,
    /// [`FileJob::CheckWritable`]: the file can be written.
    Writable,
    /// [`FileJob::WriteTakes`]: the takes file is written.
    TakesWritten,
}

impl FileJob {
    /// The file it reads or writes.
    pub fn path(&self) -> &Path {
        match self {
            Self::Open { path }
            | Self::Recover { path }
            | Self::Save { path, .. }
            | Self::Autosave { path, .. }
            | Self::Screenshot { path, .. }
            | Self::Write { path, .. }
            | Self::CheckWritable { path }
            | Self::WriteTakes { path, .. } => path,
        }
    }

    pub fn task(&self) -> FileTask {
        match self {
            Self::Open { .. } => FileTask::Open,
            Self::Recover { .. } => FileTask::Recover,
            Self::Save { .. } => FileTask::Save,
            Self::Autosave { .. } => FileTask::Autosave,
            Self::Screenshot { .. } => FileTask::Screenshot,
            Self::Write { .. } => FileTask::Write,
            Self::CheckWritable { .. } => FileTask::CheckWritable,
            Self::WriteTakes { .. } => FileTask::WriteTakes,
        }
    }
}

/// Starts the `chad-files` thread; it ends when `jobs` is closed and its queue is done.
pub(super) fn spawn(jobs: Receiver<FileJob>, events: Sender<Event>, repaint: Repaint) -> std::io::Result<()> {
    std::thread::Builder::new().name("chad-files".into()).spawn(move || {
        for job in jobs {
            let (path, task) = (job.path().to_path_buf(), job.task());
            let event = match run(job) {
                Ok(done) => Event::FileDone { path, done },
                Err(error) => Event::FileFailed { path, task, error },
            };
            let _ = events.send(event);
            repaint();
        }
    })?;
    Ok(())
}

fn run(job: FileJob) -> Result<FileDone, JobError> {
    match job {
        FileJob::Open { path } => open(&path),
        FileJob::Recover { path } => Ok(FileDone::Recovered(Box::new(Project::load(&path)?))),
        FileJob::Save { path, doc } => {
            doc.save(&path)?;
            Ok(FileDone::Saved(doc))
        }
        FileJob::Autosave { path, doc } => {
            doc.save(&path)?;
            Ok(FileDone::Autosaved)
        }
        FileJob::Screenshot { path, image } => {
            let (w, h) = (image.width as u32, image.height as u32);
            let png = crate::pixels::encode_png(&image.pixels, w, h, image::ExtendedColorType::Rgba8)?;
            crate::fs::write_atomic(&path, &png)?;
            Ok(FileDone::Screenshot)
        }
        FileJob::Write { path, bytes } => {
            crate::fs::write_atomic(&path, &bytes)?;
            Ok(FileDone::Written)
        }
        FileJob::CheckWritable { path } => writable(&path).map(|()| FileDone::Writable),
        FileJob::WriteTakes { path, takes } => {
            crate::video::write_takes(&path, &takes).map_err(|e| JobError::Video { path: path.clone(), source: std::sync::Arc::new(e) })?;
            Ok(FileDone::TakesWritten)
        }
    }
}

/// Whether a file can be made at `path`: its folder, or the nearest one above it that exists
/// (the rest is made by the first write), takes a new file. Found out by making one and
/// removing it, since permissions alone do not say (a read-only mount, a root user).
fn writable(path: &Path) -> Result<(), JobError> {
    let folder = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let unwritable = |why| JobError::Unwritable { folder: folder.to_path_buf(), why };
    let mut existing = folder;
    while !existing.exists() {
        existing = existing.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    }
    if !existing.is_dir() {
        return Err(unwritable(WriteRefusal::NotAFolder(existing.to_path_buf())));
    }
    let probe = existing.join(format!(".chad-write-test-{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(unwritable(WriteRefusal::CannotWrite { folder: existing.to_path_buf(), error: std::sync::Arc::new(e) })),
    }
}

/// What `path` is, read: a folder or a file that is neither a project nor a model is a video.
fn open(path: &Path) -> Result<FileDone, JobError> {
    // A path that is not there is no video to train on: said, with the open project kept.
    if !path.exists() {
        return Err(JobError::Missing { path: path.to_path_buf() });
    }
    if path.is_dir() {
        return Ok(FileDone::Video);
    }
    Ok(match sniff(path) {
        FileKind::Project => FileDone::Project(Box::new(Project::load(path)?)),
        FileKind::Model => FileDone::Model(Box::new(project_around(path, &ModelMeta::read(path)?))),
        FileKind::Other => FileDone::Video,
    })
}

/// A new project around the model at `path`: its training clip where the model says it is (a
/// clip not found is reported when the project opens, with a Locate button), at the clip's
/// frame rate, with two keys: the first source frame at time 0 and the training frame a quarter
/// into the clip at time 12 (counted in frames, not numbers: a clip of several takes numbers
/// them a million apart, [`crate::video::TAKE_STRIDE`]).
pub fn project_around(path: &Path, meta: &ModelMeta) -> Project {
    let source = crate::keys::source_path(path, meta, None).unwrap_or_else(|_| PathBuf::from(&meta.source.path));
    let fps = meta.source.fps.unwrap_or(25.0) as f32;
    let mut p = Project::new(source, path.to_path_buf(), meta.preprocess.clone(), fps);
    let (first, _) = meta.source_range();
    let quarter = meta.numbers.get(meta.numbers.len() / 4).copied().unwrap_or(first);
    let b = Bounds::default();
    let _ = crate::project::apply(&mut p, &Command::AddKey { time: 0, source_frame: first }, &b);
    let _ = crate::project::apply(&mut p, &Command::AddKey { time: 12, source_frame: quarter }, &b);
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answer(job: FileJob) -> Event {
        let (tx, rx) = std::sync::mpsc::channel();
        let (events, heard) = std::sync::mpsc::channel();
        spawn(rx, events, std::sync::Arc::new(|| {})).unwrap();
        tx.send(job).unwrap();
        heard.recv_timeout(std::time::Duration::from_secs(10)).unwrap()
    }

    #[test]
    fn a_project_saves_opens_and_a_bad_one_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.chad");
        let mut doc = Project::new("clip.mp4".into(), "clip.model.chad".into(), crate::video::Preprocess::default(), 12.0);
        crate::project::apply(&mut doc, &Command::AddKey { time: 3, source_frame: 7 }, &Bounds::default()).unwrap();
        let saved = answer(FileJob::Save { path: path.clone(), doc: Box::new(doc.clone()) });
        assert!(matches!(saved, Event::FileDone { done: FileDone::Saved(ref d), .. } if **d == doc), "{saved:?}");
        match answer(FileJob::Open { path: path.clone() }) {
            Event::FileDone { path: p, done: FileDone::Project(read) } => assert_eq!((p, &read.keys), (path, &doc.keys)),
            other => panic!("{other:?}"),
        }
        assert!(matches!(answer(FileJob::Open { path: dir.path().to_path_buf() }), Event::FileDone { done: FileDone::Video, .. }));
        match answer(FileJob::Open { path: dir.path().join("gone.chad") }) {
            Event::FileFailed { task: FileTask::Open, error, .. } => {
                assert!(error.to_string().contains("gone.chad: no such file or folder"), "{error}");
            }
            other => panic!("a missing file is no video: {other:?}"),
        }
        let bad = dir.path().join("bad.chad");
        std::fs::write(&bad, b"{\"format\": \"other\"}").unwrap();
        match answer(FileJob::Open { path: bad }) {
            Event::FileFailed { task: FileTask::Open, error, .. } => assert!(error.to_string().contains("bad.chad"), "{error}"),
            other => panic!("{other:?}"),
        }
        // A save into a folder that cannot be made fails by name and leaves nothing.
        let blocked = dir.path().join("file");
        std::fs::write(&blocked, b"x").unwrap();
        let into = blocked.join("p.chad");
        match answer(FileJob::Save { path: into, doc: Box::new(doc) }) {
            Event::FileFailed { task: FileTask::Save, error, .. } => assert!(error.to_string().contains("file"), "{error}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_folder_that_takes_a_new_file_is_writable_and_one_that_cannot_is_said() {
        let dir = tempfile::tempdir().unwrap();
        // A folder still to be made below a writable one is writable, and nothing is left.
        let deep = dir.path().join("a/b/m.model.chad");
        assert!(matches!(answer(FileJob::CheckWritable { path: deep }), Event::FileDone { done: FileDone::Writable, .. }));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let blocked = dir.path().join("file");
        std::fs::write(&blocked, b"x").unwrap();
        match answer(FileJob::CheckWritable { path: blocked.join("m.model.chad") }) {
            Event::FileFailed { task: FileTask::CheckWritable, error, .. } => {
                assert!(error.to_string().contains("not a folder"), "{error}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_screenshot_is_a_png_of_the_image() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("shot.png");
        let image = Rgba { width: 3, height: 2, pixels: (0..24).map(|v| v as u8 * 10).collect() };
        assert!(matches!(answer(FileJob::Screenshot { path: path.clone(), image: image.clone() }), Event::FileDone { .. }));
        let read = image::open(&path).unwrap().to_rgba8();
        assert_eq!((read.width(), read.height(), read.into_raw()), (3, 2, image.pixels));
    }
}
