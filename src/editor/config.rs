//! The editor's own files in its config folder: recent projects and the autosave.
//! Without a folder (tests) nothing is read or written.

use std::path::{Path, PathBuf};

use crate::project::Project;

/// Most recent files listed.
const RECENT: usize = 10;

pub struct Config {
    dir: Option<PathBuf>,
    recent: Vec<PathBuf>,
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

impl Config {
    pub fn load(dir: Option<PathBuf>) -> Self {
        let recent = dir
            .as_ref()
            .and_then(|d| std::fs::read_to_string(d.join("recent.json")).ok())
            .and_then(|t| serde_json::from_str::<Vec<PathBuf>>(&t).ok())
            .unwrap_or_default();
        Self { dir, recent }
    }

    pub fn recent(&self) -> &[PathBuf] {
        &self.recent
    }

    /// Puts `path` first in the recent list and writes it.
    pub fn add_recent(&mut self, path: &Path) {
        let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| p != &abs);
        self.recent.insert(0, abs);
        self.recent.truncate(RECENT);
        if let Some(d) = &self.dir {
            let _ = std::fs::create_dir_all(d);
            if let Ok(t) = serde_json::to_string_pretty(&self.recent) {
                let _ = crate::fs::write_atomic(&d.join("recent.json"), t.as_bytes());
            }
        }
    }

    pub fn autosave_path(&self) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join("autosave.chad"))
    }

    /// Writes the document to the autosave file (atomically).
    pub fn autosave(&self, doc: &Project) -> anyhow::Result<()> {
        let Some(p) = self.autosave_path() else { return Ok(()) };
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d)?;
        }
        doc.save(&p)?;
        Ok(())
    }
}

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
        c.add_recent(&dir.path().join("p5.chad"));
        assert_eq!(c.recent().len(), RECENT);
        assert!(c.recent()[0].ends_with("p5.chad"));
        assert_eq!(c.recent().iter().filter(|p| p.ends_with("p5.chad")).count(), 1);
        let again = Config::load(Some(dir.path().to_path_buf()));
        assert_eq!(again.recent(), c.recent());
    }

    #[test]
    fn autosave_writes_a_project_that_loads_back_and_no_dir_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let c = Config::load(Some(dir.path().join("cfg")));
        let doc = super::super::demo_project();
        c.autosave(&doc).unwrap();
        assert_eq!(Project::load(&c.autosave_path().unwrap()).unwrap(), doc);
        let none = Config::load(None);
        assert!(none.autosave_path().is_none() && none.recent().is_empty());
        none.autosave(&doc).unwrap();
    }
}
