//! Keyboard shortcuts, one table for the handler and for the labels in menus and tooltips.

use egui::{Key, KeyboardShortcut, Modifiers};

use super::actions::Action;
use super::dialogs::Pick;
use super::EditorApp;

pub const UNDO: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
pub const REDO: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::Z);
pub const REDO_Y: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::Y);
pub const SAVE: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
pub const SAVE_AS: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::S);
pub const OPEN: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
pub const EXPORT: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::E);
pub const ADD_KEY: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::K);
pub const DELETE_KEY: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::Delete);
pub const PLAY: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::Space);
pub const PREV: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::ArrowLeft);
pub const NEXT: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::ArrowRight);
pub const HOME: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::Home);
pub const END: KeyboardShortcut = KeyboardShortcut::new(Modifiers::NONE, Key::End);

/// "Ctrl+Z" etc. for this platform.
pub fn label(ctx: &egui::Context, s: &KeyboardShortcut) -> String {
    ctx.format_shortcut(s)
}

/// Handles this frame's shortcuts. Single keys are left to a focused text field.
pub fn handle(app: &mut EditorApp, ctx: &egui::Context) {
    let typing = ctx.egui_wants_keyboard_input();
    // The shifted variants first: Ctrl+Z also matches Ctrl+Shift+Z logically.
    let pressed = |s: &KeyboardShortcut| ctx.input_mut(|i| i.consume_shortcut(s));
    if pressed(&REDO) || pressed(&REDO_Y) {
        app.redo();
    } else if !typing && pressed(&UNDO) {
        app.undo();
    }
    if pressed(&SAVE_AS) {
        app.act(Action::Pick(Pick::SaveProject));
    } else if pressed(&SAVE) {
        app.act(Action::Save);
    }
    if pressed(&OPEN) {
        app.act(Action::Pick(Pick::Open));
    }
    if pressed(&EXPORT) {
        app.ui.dialog = super::state::Dialog::Export;
    }
    if typing {
        return;
    }
    let table: [(&KeyboardShortcut, Action); 7] = [
        (&ADD_KEY, Action::AddKey),
        (&DELETE_KEY, Action::DeleteSelected),
        (&PLAY, Action::PlayPause),
        (&PREV, Action::Step(-1)),
        (&NEXT, Action::Step(1)),
        (&HOME, Action::Home),
        (&END, Action::End),
    ];
    for (s, a) in table {
        if pressed(s) {
            app.act(a);
        }
    }
}
