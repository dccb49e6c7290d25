//! Whether the desktop's own file dialog can answer. rfd returns "nothing chosen" alike for a
//! cancel and for a dialog it could not show (on Linux it asks the XDG desktop portal on the
//! session D-Bus, then runs zenity, and only logs a failure of both), so the editor looks for
//! them itself before it asks: without either, its own dialog ([`super::file_dialog`]) opens
//! instead. `CHAD_FILE_DIALOG=builtin` always uses the editor's own, `=native` always rfd's.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// Which dialog a pick uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Desktop {
    /// The desktop's when [`missing`] finds it there (looked for on the dialog thread).
    Detect,
    /// The desktop's, unasked (`CHAD_FILE_DIALOG=native`).
    Native,
    /// The editor's own (`CHAD_FILE_DIALOG=builtin`).
    InApp,
}

impl Desktop {
    /// As `CHAD_FILE_DIALOG` says (`builtin`, `native`), else [`Desktop::Detect`].
    pub fn from_env() -> Self {
        match std::env::var("CHAD_FILE_DIALOG").as_deref() {
            Ok("builtin") => Self::InApp,
            Ok("native") => Self::Native,
            _ => Self::Detect,
        }
    }
}

/// Why the desktop's file dialog cannot answer here, or `None` when it can (or may: other
/// systems than Linux and the BSDs always have one). `env` reads a variable, `exists` a path.
pub fn missing(env: &dyn Fn(&str) -> Option<OsString>, exists: &dyn Fn(&Path) -> bool) -> Option<String> {
    if !cfg!(all(unix, not(target_os = "macos"))) {
        return None;
    }
    if portal(env, exists) || on_path("zenity", env, exists) {
        return None;
    }
    Some("no XDG desktop portal on the session bus and no zenity on PATH".into())
}

/// A session bus and the portal's D-Bus service installed where the bus finds services.
fn portal(env: &dyn Fn(&str) -> Option<OsString>, exists: &dyn Fn(&Path) -> bool) -> bool {
    let bus = env("DBUS_SESSION_BUS_ADDRESS").is_some_and(|a| !a.is_empty())
        || env("XDG_RUNTIME_DIR").is_some_and(|d| exists(&PathBuf::from(d).join("bus")));
    let data_dirs = env("XDG_DATA_DIRS").filter(|d| !d.is_empty()).unwrap_or_else(|| "/usr/local/share:/usr/share".into());
    let home_data = env("XDG_DATA_HOME").map(PathBuf::from).or_else(|| env("HOME").map(|h| PathBuf::from(h).join(".local/share")));
    let service = "dbus-1/services/org.freedesktop.portal.Desktop.service";
    bus && std::env::split_paths(&data_dirs).chain(home_data).any(|d| exists(&d.join(service)))
}

/// Whether `program` is a file in one of `PATH`'s folders.
fn on_path(program: &str, env: &dyn Fn(&str) -> Option<OsString>, exists: &dyn Fn(&Path) -> bool) -> bool {
    env("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| exists(&d.join(program))))
}

/// [`missing`] on this process's environment and disk.
pub fn missing_here() -> Option<String> {
    missing(&|k| std::env::var_os(k), &|p| p.exists())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn check(vars: &[(&str, &str)], files: &[&str]) -> Option<String> {
        let vars: HashMap<String, OsString> = vars.iter().map(|(k, v)| ((*k).to_string(), OsString::from(v))).collect();
        let files: Vec<PathBuf> = files.iter().map(PathBuf::from).collect();
        missing(&|k| vars.get(k).cloned(), &|p| files.iter().any(|f| f == p))
    }

    #[test]
    fn a_portal_on_the_session_bus_or_zenity_on_path_answers_and_neither_is_said() {
        if !cfg!(all(unix, not(target_os = "macos"))) {
            return;
        }
        let service = "/usr/share/dbus-1/services/org.freedesktop.portal.Desktop.service";
        assert_eq!(check(&[("DBUS_SESSION_BUS_ADDRESS", "unix:path=/run/user/1/bus")], &[service]), None);
        assert_eq!(check(&[("XDG_RUNTIME_DIR", "/run/user/1")], &["/run/user/1/bus", service]), None);
        assert_eq!(check(&[("PATH", "/opt/x:/usr/bin")], &["/usr/bin/zenity"]), None);
        // A portal without a bus, a bus without a portal, nothing at all: the editor's own.
        let why = check(&[("PATH", "/usr/bin")], &[service]).expect("no bus");
        assert!(why.contains("portal") && why.contains("zenity"), "{why}");
        assert!(check(&[("DBUS_SESSION_BUS_ADDRESS", "unix:path=/b")], &[]).is_some());
        assert!(check(&[], &[]).is_some());
    }
}
