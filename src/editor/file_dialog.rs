//! CHAD Studio's own file dialog, for a desktop whose dialog does not answer (on Linux: no XDG
//! desktop portal on the session bus and no zenity on `PATH`, where rfd shows nothing and says
//! nothing): a path field whose Tab completes the folder's entries, the folder's entries (a
//! click on a folder opens it, on a file takes it, a double click chooses it), and OK / Cancel,
//! in an egui window. It answers as the desktop's does: a path, or a cancel.
//!
//! Listing a folder is one `read_dir` when the field moves to another folder, not every frame.

use std::path::{Path, PathBuf};

use super::dialogs::Pick;

/// A folder's entry as listed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub name: String,
    pub is_dir: bool,
}

/// What the dialog asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// An existing file (or a folder of frames, for a video).
    Open,
    /// A file to write.
    Save,
    /// A folder.
    Folder,
}

/// The dialog's answer this frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Still open.
    Open,
    Chosen(PathBuf),
    Cancelled,
}

/// The in-app dialog's state.
#[derive(Debug, Clone)]
pub struct InAppDialog {
    pub pick: Pick,
    /// The path typed or chosen.
    pub path: String,
    /// The folder listed and its entries (or why it could not be read).
    listed: Option<(PathBuf, Result<Vec<Entry>, String>)>,
}

impl InAppDialog {
    /// The dialog for `pick`, starting in `folder` (with `file_name` typed, when saving).
    pub fn new(pick: Pick, folder: &Path, file_name: Option<&str>) -> Self {
        let mut path = folder.display().to_string();
        if !path.ends_with(std::path::MAIN_SEPARATOR) {
            path.push(std::path::MAIN_SEPARATOR);
        }
        path.push_str(file_name.unwrap_or_default());
        Self { pick, path, listed: None }
    }

    /// Draws the window; what the artist answered.
    pub fn ui(&mut self, ctx: &egui::Context, title: &str, mode: Mode) -> Outcome {
        self.list_folder();
        let mut outcome = Outcome::Open;
        let mut open = true;
        egui::Window::new(title).id(egui::Id::unique("in-app file dialog")).open(&mut open).collapsible(false).default_width(480.0).show(
            ctx,
            |ui| {
                let field = self.path_field_ui(ui);
                self.entries_ui(ui, &mut outcome);
                ui.horizontal(|ui| {
                    let ok = match mode {
                        Mode::Open => "Open",
                        Mode::Save => "Save",
                        Mode::Folder => "Choose folder",
                    };
                    let typed = !self.path.trim().is_empty();
                    let entered = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                    if ui.add_enabled(typed, egui::Button::new(ok)).clicked() || (typed && entered) {
                        outcome = Outcome::Chosen(PathBuf::from(self.path.trim()));
                    }
                    if ui.button("Cancel").clicked() {
                        outcome = Outcome::Cancelled;
                    }
                });
            },
        );
        if !open {
            outcome = Outcome::Cancelled;
        }
        outcome
    }

    /// The path field; Tab completes the name typed from the folder's entries.
    fn path_field_ui(&mut self, ui: &mut egui::Ui) -> egui::Response {
        let id = egui::Id::unique("in-app file dialog path");
        // Tab completes instead of moving the focus on.
        if ui.memory(|m| m.has_focus(id)) && ui.input_mut(|i| i.consume_key(egui::Modifiers::NONE, egui::Key::Tab)) {
            if let Some(Ok(entries)) = self.listed.as_ref().map(|(_, e)| e) {
                if let Some(done) = complete(&self.path, entries) {
                    self.path = done;
                }
            }
        }
        ui.horizontal(|ui| {
            let l = ui.label("Path");
            let field = egui::TextEdit::singleline(&mut self.path).id(id).desired_width(400.0).lock_focus(true);
            let r = ui.add(field).labelled_by(l.id);
            r.on_hover_text("Tab completes the name from the folder's entries")
        })
        .inner
    }

    /// The listed folder's entries; `..` goes up.
    fn entries_ui(&mut self, ui: &mut egui::Ui, outcome: &mut Outcome) {
        let Some((folder, listed)) = self.listed.clone() else { return };
        ui.weak(folder.display().to_string());
        egui::ScrollArea::vertical().max_height(260.0).auto_shrink([false, true]).show(ui, |ui| {
            if let Some(up) = folder.parent() {
                if ui.selectable_label(false, "..").clicked() {
                    self.path = with_separator(up);
                }
            }
            match listed {
                Err(why) => {
                    ui.colored_label(ui.visuals().error_fg_color, why);
                }
                Ok(entries) => {
                    for e in entries {
                        let shown = if e.is_dir { format!("{}/", e.name) } else { e.name.clone() };
                        let r = ui.selectable_label(false, shown);
                        let path = folder.join(&e.name);
                        if r.double_clicked() && !e.is_dir {
                            *outcome = Outcome::Chosen(path);
                        } else if r.clicked() {
                            self.path = if e.is_dir { with_separator(&path) } else { path.display().to_string() };
                        }
                    }
                }
            }
        });
    }

    /// Lists the folder the path is in (or is, ending with a separator) when it changed.
    fn list_folder(&mut self) {
        let folder = folder_of(&self.path);
        if self.listed.as_ref().is_some_and(|(f, _)| *f == folder) {
            return;
        }
        let entries = list(&folder);
        self.listed = Some((folder, entries));
    }
}

/// `path` as text with a separator at its end (a folder to go on typing in).
fn with_separator(path: &Path) -> String {
    let mut s = path.display().to_string();
    if !s.ends_with(std::path::MAIN_SEPARATOR) {
        s.push(std::path::MAIN_SEPARATOR);
    }
    s
}

/// The folder a typed path lists: itself when it ends with a separator, else its parent.
pub fn folder_of(typed: &str) -> PathBuf {
    if typed.ends_with(std::path::MAIN_SEPARATOR) || typed.is_empty() {
        return PathBuf::from(if typed.is_empty() { "." } else { typed });
    }
    match Path::new(typed).parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A folder's entries, folders first, each group by name; hidden ones (`.name`) left out.
fn list(folder: &Path) -> Result<Vec<Entry>, String> {
    let read = std::fs::read_dir(folder).map_err(|e| format!("cannot list {}: {e}", folder.display()))?;
    let mut entries: Vec<Entry> = read
        .filter_map(Result::ok)
        .map(|e| Entry { name: e.file_name().to_string_lossy().into_owned(), is_dir: e.path().is_dir() })
        .filter(|e| !e.name.starts_with('.'))
        .collect();
    entries.sort_by(|a, b| b.is_dir.cmp(&a.is_dir).then_with(|| a.name.cmp(&b.name)));
    Ok(entries)
}

/// The typed path completed from the folder's entries: the one entry its last part begins
/// (a folder gets a separator, to go on typing in it), or the part all such entries share;
/// `None` when nothing matches or nothing is added.
pub fn complete(typed: &str, entries: &[Entry]) -> Option<String> {
    let (head, part) = match typed.rfind(std::path::MAIN_SEPARATOR) {
        Some(i) => typed.split_at(i + 1),
        None => ("", typed),
    };
    let matching: Vec<&Entry> = entries.iter().filter(|e| e.name.starts_with(part)).collect();
    let first = matching.first()?;
    if let [only] = matching.as_slice() {
        let sep = if only.is_dir { std::path::MAIN_SEPARATOR_STR } else { "" };
        return Some(format!("{head}{}{sep}", only.name));
    }
    let mut shared = first.name.clone();
    for e in &matching[1..] {
        let n = shared.chars().zip(e.name.chars()).take_while(|(a, b)| a == b).count();
        shared = shared.chars().take(n).collect();
    }
    (shared.len() > part.len()).then(|| format!("{head}{shared}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(name: &str, is_dir: bool) -> Entry {
        Entry { name: name.into(), is_dir }
    }

    #[test]
    fn tab_completes_one_entry_or_the_part_several_share() {
        let entries = [entry("clips", true), entry("clip_a.mp4", false), entry("clip_b.mp4", false), entry("notes.txt", false)];
        assert_eq!(complete("/w/n", &entries).as_deref(), Some("/w/notes.txt"));
        assert_eq!(complete("/w/clips", &entries).as_deref(), Some("/w/clips/"));
        assert_eq!(complete("/w/cl", &entries).as_deref(), Some("/w/clip"));
        assert_eq!(complete("/w/clip_", &entries), None, "clip_a and clip_b share nothing more");
        assert_eq!(complete("/w/x", &entries), None);
    }

    #[test]
    fn a_folder_is_listed_folders_first_without_hidden_entries() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("b")).unwrap();
        std::fs::write(dir.path().join("a.chad"), b"").unwrap();
        std::fs::write(dir.path().join(".hidden"), b"").unwrap();
        assert_eq!(list(dir.path()).unwrap(), vec![entry("b", true), entry("a.chad", false)]);
        assert!(list(&dir.path().join("missing")).unwrap_err().contains("missing"));
        let typed = format!("{}{}a.ch", dir.path().display(), std::path::MAIN_SEPARATOR);
        assert_eq!(folder_of(&typed), dir.path());
        assert_eq!(folder_of(&with_separator(dir.path())), dir.path());
    }
}
