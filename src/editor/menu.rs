//! The menu bar: File, Edit, Playback, View, Help; every item shows its shortcut.

use super::actions::Action;
use super::dialogs::Pick;
use super::shortcuts::{self as sc, label};
use super::state::Dialog;
use super::EditorApp;

fn item(ui: &mut egui::Ui, text: &str, shortcut: Option<&egui::KeyboardShortcut>, enabled: bool) -> bool {
    let mut b = egui::Button::new(text);
    if let Some(s) = shortcut {
        b = b.shortcut_text(label(ui.ctx(), s));
    }
    ui.add_enabled(enabled, b).clicked()
}

pub fn menu_bar_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    egui::Panel::top("menu bar").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| file_menu_ui(app, ui));
            ui.menu_button("Edit", |ui| {
                if item(ui, "Undo", Some(&sc::UNDO), app.history.can_undo()) {
                    app.undo();
                }
                if item(ui, "Redo", Some(&sc::REDO), app.history.can_redo()) {
                    app.redo();
                }
                ui.separator();
                if item(ui, "Add keyframe at playhead", Some(&sc::ADD_KEY), app.ui.loaded.is_some()) {
                    app.push_action(Action::AddKey);
                }
                if item(ui, "Delete keyframe", Some(&sc::DELETE_KEY), app.ui.selected.is_some()) {
                    app.push_action(Action::DeleteSelected);
                }
            });
            ui.menu_button("Playback", |ui| {
                if item(ui, "Play / pause", Some(&sc::PLAY), true) {
                    app.push_action(Action::PlayPause);
                }
                if item(ui, "Previous frame", Some(&sc::PREV), true) {
                    app.push_action(Action::Step(-1));
                }
                if item(ui, "Next frame", Some(&sc::NEXT), true) {
                    app.push_action(Action::Step(1));
                }
                if item(ui, "First frame", Some(&sc::HOME), true) {
                    app.push_action(Action::Home);
                }
                if item(ui, "Last frame", Some(&sc::END), true) {
                    app.push_action(Action::End);
                }
                ui.checkbox(&mut app.ui.looping, "Loop");
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut app.ui.onion, "Onion skin");
            });
            ui.menu_button("Help", |ui| {
                if item(ui, "About", None, true) {
                    app.ui.dialog = Dialog::About;
                }
            });
        });
    });
}

/// File: open, new model, demo, recent, recover, save, export, quit.
fn file_menu_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    if item(ui, "Open…", Some(&sc::OPEN), true) {
        app.push_action(Action::Pick(Pick::Open));
    }
    if item(ui, "New model from video…", None, true) {
        app.push_action(Action::Pick(Pick::NewFromVideo));
    }
    if item(ui, "Open the demo", None, true) {
        app.push_action(Action::OpenDemo);
    }
    let recent = app.config.recent().to_vec();
    ui.add_enabled_ui(!recent.is_empty(), |ui| {
        ui.menu_button("Open recent", |ui| {
            for p in recent {
                if ui.button(p.display().to_string()).clicked() {
                    app.push_action(Action::OpenPath(p));
                }
            }
        });
    });
    if app.config.has_autosave && item(ui, "Recover autosave", None, true) {
        app.push_action(Action::RecoverAutosave);
    }
    ui.separator();
    if item(ui, "Save", Some(&sc::SAVE), true) {
        app.push_action(Action::Save);
    }
    if item(ui, "Save as…", Some(&sc::SAVE_AS), true) {
        app.push_action(Action::Pick(Pick::SaveProject));
    }
    if item(ui, "Export PNG sequence…", Some(&sc::EXPORT), true) {
        app.ui.dialog = Dialog::Export;
    }
    ui.separator();
    if item(ui, "Quit", None, true) {
        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
    }
}
