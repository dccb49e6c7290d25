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
///
/// A frame can hold several presses of one key (quick presses while a frame is slow, or key
/// repeats): the stepping keys, undo and redo run once per press, so none is lost.
pub fn handle(app: &mut EditorApp, ctx: &egui::Context) {
    let typing = ctx.egui_wants_keyboard_input();
    // The shifted variants first: Ctrl+Z also matches Ctrl+Shift+Z logically.
    let pressed = |s: &KeyboardShortcut| ctx.input_mut(|i| i.consume_shortcut(s));
    let presses = |s: &KeyboardShortcut| ctx.input_mut(|i| i.count_and_consume_key(s.modifiers, s.logical_key));
    let redos = presses(&REDO) + presses(&REDO_Y);
    for _ in 0..redos {
        app.redo();
    }
    if redos == 0 && !typing {
        for _ in 0..presses(&UNDO) {
            app.undo();
        }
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
        for _ in 0..presses(s) {
            app.act(a.clone());
        }
    }
}
