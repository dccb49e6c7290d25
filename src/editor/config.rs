//! The editor's own files in its config folder: recent projects and the autosave. They are
//! read once at start; what changes is written on the worker's `chad-files` thread (this
//! module says what and where). Without a folder (tests) nothing is read or written.

use std::path::{Path, PathBuf};

/// Most recent files listed.
const RECENT: usize = 10;

pub struct Config {
    dir: Option<PathBuf>,
    recent: Vec<PathBuf>,
    /// Whether there is an autosave to recover (found at start, or written since).
    pub has_autosave: bool,
}

/// The default config folder: `$CHAD_CONFIG_DIR`, else `$XDG_CONFIG_HOME/chad-studio`, else
/// `~/.config/chad-studio`.
pub fn default_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("CHAD_CONFIG_DIR") {
        return Some(PathBuf::from(d));
    }
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("chad-studio"))
}

/// The user's data folder, where models of untitled projects are written by default:
/// `$CHAD_DATA_DIR`, else `$XDG_DATA_HOME/chad-studio`, else `~/.local/share/chad-studio`.
pub fn data_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("CHAD_DATA_DIR") {
        return Some(PathBuf::from(d));
    }
    let base = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(base.join("chad-studio"))
}

/// Where a new model of `video` is written unless the artist says otherwise: beside the
/// project file, or in the data folder's `models/` when the project has no file.
pub fn default_model_path(video: &Path, project: Option<&Path>) -> PathBuf {
    let stem = video.file_stem().map_or("clip".into(), |s| s.to_string_lossy().into_owned());
    let name = format!("{stem}.model.chad");
    match project.and_then(Path::parent) {
        Some(folder) => folder.join(name),
        None => data_dir().map_or_else(|| PathBuf::from(&name), |d| d.join("models").join(&name)),
    }
}

impl Config {
    pub fn load(dir: Option<PathBuf>) -> Self {
        let recent = dir
            .as_ref()
            .and_then(|d| std::fs::read_to_string(d.join("recent.json")).ok())
            .and_then(|t| serde_json::from_str::<Vec<PathBuf>>(&t).ok())
            .unwrap_or_default();
        let has_autosave = dir.as_ref().is_some_and(|d| d.join(AUTOSAVE).exists());
        Self { dir, recent, has_autosave }
    }

    pub fn recent(&self) -> &[PathBuf] {
        &self.recent
    }

    /// Puts `path` (made absolute, without touching the disk) first in the recent list;
    /// returns the file to write and its bytes (`None` without a config folder).
    pub fn add_recent(&mut self, path: &Path) -> Option<(PathBuf, Vec<u8>)> {
        let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| p != &abs);
        self.recent.insert(0, abs);
        self.recent.truncate(RECENT);
        let text = serde_json::to_string_pretty(&self.recent).ok()?;
        Some((self.dir.as_ref()?.join("recent.json"), text.into_bytes()))
    }

    pub fn autosave_path(&self) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join(AUTOSAVE))
    }
}

/// The autosave's file name in the config folder.
const AUTOSAVE: &str = "autosave.chad";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_files_are_deduplicated_capped_and_persisted() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = Config::load(Some(dir.path().to_path_buf()));
        for i in 0..12 {
            c.add_recent(&dir.path().join(format!("p{i}.chad")));
        }
        let (path, bytes) = c.add_recent(&dir.path().join("p5.chad")).unwrap();
        std::fs::write(path, bytes).unwrap();
        assert_eq!(c.recent().len(), RECENT);
        assert!(c.recent()[0].ends_with("p5.chad"));
        assert_eq!(c.recent().iter().filter(|p| p.ends_with("p5.chad")).count(), 1);
        let again = Config::load(Some(dir.path().to_path_buf()));
        assert_eq!(again.recent(), c.recent());
    }

    #[test]
    fn an_autosave_is_found_at_start_and_no_dir_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let c = Config::load(Some(dir.path().join("cfg")));
        assert!(!c.has_autosave);
        let doc = super::super::demo_project();
        doc.save(&c.autosave_path().unwrap()).unwrap();
        assert!(Config::load(Some(dir.path().join("cfg"))).has_autosave);
        let mut none = Config::load(None);
        assert!(none.autosave_path().is_none() && none.recent().is_empty() && !none.has_autosave);
        assert!(none.add_recent(Path::new("p.chad")).is_none());
    }
}
