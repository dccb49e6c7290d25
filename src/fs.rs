//! File writing every layer shares: a file is written to a temporary name beside it, synced
//! and renamed over the target, so a reader never sees half a file and an interrupted write
//! leaves the old one in place; [`TempPath`] does the same for a writer that needs a path, and
//! [`Staged`] for a set of files (a frame sequence) that replaces an earlier set only when
//! whole. Its own error type, so that no layer imports another's errors to write a file.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot write: {source}", path.display())]
pub struct FsError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl FsError {
    /// The error for `path`.
    pub fn new(path: &Path, source: std::io::Error) -> Self {
        Self { path: path.to_path_buf(), source }
    }
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder + rename), creating
/// the folder if needed. On failure the temporary file is removed and `path` is untouched.
///
/// # Errors
/// [`FsError`] naming the file (or folder) that could not be written.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FsError> {
    let tmp = TempPath::beside(path)?;
    std::fs::write(tmp.path(), bytes).map_err(|e| FsError::new(path, e))?;
    tmp.persist()
}

/// A temporary file's name beside a target, for a writer that needs a path rather than bytes
/// (an encoder in a child process): whatever is written there replaces the target only on
/// [`TempPath::persist`]; dropped without it (an error, a cancel, a panic), the temporary file
/// is removed and the target is untouched.
#[derive(Debug)]
pub struct TempPath {
    tmp: PathBuf,
    target: PathBuf,
}

/// Tells apart the temporary files of one process (several threads may write beside one target).
static NEXT_TEMP: AtomicU64 = AtomicU64::new(0);

impl TempPath {
    /// A fresh temporary name in `target`'s folder (`.<name>.<pid>-<n>.tmp`, hidden), creating
    /// the folder if needed. Nothing is created at the name itself.
    ///
    /// # Errors
    /// [`FsError`] naming the folder that could not be created.
    pub fn beside(target: &Path) -> Result<Self, FsError> {
        let dir = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| FsError::new(dir, e))?;
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let n = NEXT_TEMP.fetch_add(1, Ordering::Relaxed);
        Ok(Self { tmp: dir.join(format!(".{name}.{}-{n}.tmp", std::process::id())), target: target.to_path_buf() })
    }

    /// Where to write.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Syncs what was written to disk and renames it over the target.
    ///
    /// # Errors
    /// [`FsError`] naming the target; the temporary file is removed and the target untouched.
    pub fn persist(self) -> Result<(), FsError> {
        let synced = std::fs::OpenOptions::new().write(true).open(&self.tmp).and_then(|f| f.sync_all());
        synced.and_then(|()| std::fs::rename(&self.tmp, &self.target)).map_err(|e| FsError::new(&self.target, e))
    }
}

impl Drop for TempPath {
    /// Removes the temporary file unless it was renamed into place (then there is none).
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Files written into a hidden staging folder inside `folder` and moved into it together, only
/// when the whole set is written ([`Staged::publish`]): a run that fails, is cancelled, or is
/// dropped before it publishes removes what it staged and leaves an earlier run's files of the
/// same names as they were (and a folder it made, empty, is removed too).
#[derive(Debug)]
pub struct Staged {
    folder: PathBuf,
    staging: PathBuf,
    written: Vec<PathBuf>,
    /// `folder` did not exist before this set made it.
    made_folder: bool,
}

impl Staged {
    /// A set to be published into `folder`; nothing is created until the first file.
    pub fn new(folder: &Path) -> Self {
        let n = NEXT_TEMP.fetch_add(1, Ordering::Relaxed);
        let staging = folder.join(format!(".chad-staged-{}-{n}", std::process::id()));
        Self { folder: folder.to_path_buf(), staging, written: Vec::new(), made_folder: false }
    }

    /// Where a file of the set named `name` is staged, for a writer that needs a path (an
    /// encoder); [`Staged::add`] it once written there.
    ///
    /// # Errors
    /// The staging folder cannot be made.
    pub fn path(&mut self, name: &str) -> Result<PathBuf, FsError> {
        if !self.staging.exists() {
            self.made_folder |= !self.folder.exists();
            std::fs::create_dir_all(&self.staging).map_err(|e| FsError::new(&self.folder, e))?;
        }
        Ok(self.staging.join(name))
    }

    /// A file written at [`Staged::path`] joins the set.
    pub fn add(&mut self, staged: PathBuf) {
        self.written.push(staged);
    }

    /// Writes `bytes` as the set's file `name` (atomically, in the staging folder).
    ///
    /// # Errors
    /// [`FsError`] naming the file or folder that could not be written.
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), FsError> {
        let path = self.path(name)?;
        write_atomic(&path, bytes)?;
        self.add(path);
        Ok(())
    }

    /// The files staged so far, in the staging folder.
    pub fn written(&self) -> &[PathBuf] {
        &self.written
    }

    /// Moves every staged file into the folder (over earlier files of the same names): their
    /// paths there. Every name is checked first, so that a folder in the way of one file stops
    /// the set before any earlier file is replaced.
    ///
    /// # Errors
    /// [`FsError`] naming the file that could not be moved; what was staged is removed.
    pub fn publish(mut self) -> Result<Vec<PathBuf>, FsError> {
        let out: Vec<PathBuf> = self.written.iter().map(|s| self.folder.join(s.file_name().unwrap_or(s.as_os_str()))).collect();
        if let Some(to) = out.iter().find(|to| std::fs::symlink_metadata(to).is_ok_and(|m| m.is_dir())) {
            let why = std::io::Error::new(std::io::ErrorKind::AlreadyExists, "a folder of that name is in the way; move it");
            return Err(FsError::new(to, why));
        }
        for (staged, to) in self.written.iter().zip(&out) {
            std::fs::rename(staged, to).map_err(|e| FsError::new(to, e))?;
        }
        self.written.clear();
        self.made_folder = false;
        Ok(out)
    }

    /// Removes everything staged (a failed or cancelled run).
    pub fn abandon(&mut self) {
        remove_all(&self.written);
        self.written.clear();
        let _ = std::fs::remove_dir_all(&self.staging);
        if self.made_folder {
            // Only when empty: a folder this set made holds nothing else of its own.
            let _ = std::fs::remove_dir(&self.folder);
            self.made_folder = false;
        }
    }
}

impl Drop for Staged {
    /// Unpublished files are removed, and the staging folder always is.
    fn drop(&mut self) {
        self.abandon();
    }
}

/// Removes files written so far (after a failed or cancelled multi-file write); files that are
/// already gone are not an error.
pub fn remove_all(paths: &[PathBuf]) {
    for p in paths {
        let _ = std::fs::remove_file(p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replace_and_leave_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/a.txt");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(dir.path().join("sub")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")]);
    }

    /// A staged set replaces an earlier one only when published; abandoned or dropped, it
    /// leaves the earlier files and no staging folder, and a folder it made is removed.
    #[test]
    fn a_staged_set_replaces_the_earlier_one_only_when_published() {
        let dir = tempfile::tempdir().unwrap();
        let earlier = dir.path().join("f_1.png");
        std::fs::write(&earlier, b"earlier").unwrap();
        let listing = || {
            let mut v: Vec<String> =
                std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            v.sort();
            v
        };
        let mut set = Staged::new(dir.path());
        set.write("f_1.png", b"new").unwrap();
        set.write("f_2.png", b"new").unwrap();
        assert_eq!(std::fs::read(&earlier).unwrap(), b"earlier", "nothing replaced before publishing");
        drop(set);
        assert_eq!(listing(), vec!["f_1.png"]);
        let mut set = Staged::new(dir.path());
        set.write("f_1.png", b"one").unwrap();
        let encoded = set.path("f.gif").unwrap();
        std::fs::write(&encoded, b"gif").unwrap();
        set.add(encoded);
        let out = set.publish().unwrap();
        assert_eq!(out, vec![dir.path().join("f_1.png"), dir.path().join("f.gif")]);
        assert_eq!(listing(), vec!["f.gif", "f_1.png"]);
        assert_eq!(std::fs::read(&earlier).unwrap(), b"one");
        let new = dir.path().join("made");
        let mut set = Staged::new(&new);
        set.write("a", b"x").unwrap();
        set.abandon();
        assert!(!new.exists(), "a folder the set made goes with it");
    }

    #[test]
    fn a_failed_write_names_the_file_and_keeps_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        // A folder in the way of the rename: the write fails and the folder is untouched.
        let path = dir.path().join("taken");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("inside"), b"keep").unwrap();
        let err = write_atomic(&path, b"new").unwrap_err();
        assert_eq!(err.path, path);
        assert!(err.to_string().contains("taken"), "{err}");
        assert_eq!(std::fs::read(path.join("inside")).unwrap(), b"keep");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_temporary_path_replaces_the_target_only_when_persisted() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out/a.mp4");
        let names = |d: &Path| -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            v.sort();
            v
        };
        // A writer that fails after writing part of its file: nothing is left.
        let failed = (|| -> std::io::Result<()> {
            let tmp = TempPath::beside(&target).unwrap();
            std::fs::write(tmp.path(), b"half")?;
            Err(std::io::Error::other("the encoder died"))
        })();
        assert!(failed.is_err());
        assert!(names(&dir.path().join("out")).is_empty(), "a failed write left a file");
        // Two at once get two names; the persisted one is the target, the other leaves nothing.
        let (a, b) = (TempPath::beside(&target).unwrap(), TempPath::beside(&target).unwrap());
        assert_ne!(a.path(), b.path());
        std::fs::write(a.path(), b"whole").unwrap();
        std::fs::write(b.path(), b"other").unwrap();
        a.persist().unwrap();
        drop(b);
        assert_eq!(names(&dir.path().join("out")), vec!["a.mp4"]);
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        // Persisting what was never written fails, names the target, and keeps the old file.
        let err = TempPath::beside(&target).unwrap().persist().unwrap_err();
        assert_eq!(err.path, target);
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        assert_eq!(names(&dir.path().join("out")), vec!["a.mp4"]);
    }
}
