//! The pose tool on the animation viewer: with the playhead on a keyframe, click to add a
//! handle, drag a handle's target to move it, right-click to pin or unpin it, Delete to remove
//! the selected one. The handles are drawn live during a drag; on release the drag is one
//! [`Command::SetPose`] (one undo step) and the worker solves the pose and sends its frame.
//! "Make pose keyframe" puts a key at the playhead (the source viewer's frame, if there is no
//! key there) and turns the tool on.

use super::EditorApp;
use crate::pose::{Handle, MAX_HANDLES};
use crate::project::{Command, KeyId};

/// The pose tool's state and the solved poses the worker sent.
#[derive(Default)]
pub struct PoseTool {
    /// Whether clicks and drags on the animation viewer edit the key's pose.
    pub active: bool,
    /// The handle being dragged: its key, index, and the handles as they are during the drag.
    pub drag: Option<(crate::project::KeyId, usize, Vec<crate::pose::Handle>)>,
    /// The selected handle (Delete removes it).
    pub selected: Option<usize>,
    /// Solved poses: the frame (uploaded on first use) and the mean remaining handle error.
    pub solved: std::collections::HashMap<crate::project::KeyRef, (crate::pixels::Rgba, Option<egui::TextureHandle>, f32)>,
    /// Poses whose solve failed, with why.
    pub failed: std::collections::HashMap<crate::project::KeyRef, String>,
    /// The gesture of the last pose edit: a failed solve's revert joins its undo step.
    pub gesture: Option<u64>,
    /// The last handles of each key that solved (what a failed solve goes back to).
    pub good: std::collections::HashMap<crate::project::KeyId, Vec<crate::pose::Handle>>,
}

/// Screen distance within which a click or drag takes an existing handle.
const GRAB: f32 = 10.0;

/// Model-frame pixel ↔ screen point for a viewer `rect` showing a `res × res` frame (pixel
/// centres at integer coordinates).
fn to_model(rect: egui::Rect, res: usize, p: egui::Pos2) -> [f32; 2] {
    let max = (res - 1) as f32;
    let f = |v: f32, lo: f32, side: f32| ((v - lo) / side * res as f32 - 0.5).clamp(0.0, max);
    [f(p.x, rect.min.x, rect.width()), f(p.y, rect.min.y, rect.height())]
}

fn to_screen(rect: egui::Rect, res: usize, v: [f32; 2]) -> egui::Pos2 {
    let g = |c: f32, lo: f32, side: f32| lo + (c + 0.5) / res as f32 * side;
    egui::pos2(g(v[0], rect.min.x, rect.width()), g(v[1], rect.min.y, rect.height()))
}

/// The handle whose target (or pinned point) is nearest `p` on screen, within [`GRAB`].
fn nearest(handles: &[Handle], rect: egui::Rect, res: usize, p: egui::Pos2) -> Option<usize> {
    handles
        .iter()
        .enumerate()
        .map(|(i, h)| (i, to_screen(rect, res, h.target()).distance(p)))
        .filter(|(_, d)| *d <= GRAB)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// The tool's buttons above the viewer, and below them its hint or the solver's result.
pub fn toolbar(app: &mut EditorApp, ui: &mut egui::Ui) {
    let on_key = app.doc.key_at(app.ui.playhead).is_some();
    let trained = app.ui.loaded.as_ref().is_some_and(|l| l.model.is_some());
    ui.horizontal_wrapped(|ui| {
        ui.add_enabled_ui(trained, |ui| {
            ui.toggle_value(&mut app.ui.pose.active, "Pose tool")
                .on_hover_text("Drag points of the keyframe at the playhead; the character follows, staying on the learned manifold");
            if ui
                .button("Make pose keyframe")
                .on_hover_text("Put a keyframe at the playhead (the source viewer's frame if there is none) and pose it")
                .clicked()
            {
                if on_key {
                    // Nothing to add: say so, rather than a press that seems to do nothing.
                    app.ui.tell(format!("frame {} is a keyframe already: drag its points with the pose tool, now on", app.ui.playhead));
                } else {
                    app.push(Command::AddKey { time: app.ui.playhead, source_frame: app.ui.scrub });
                }
                app.ui.pose.active = true;
            }
        });
    });
    // A row of its own that wraps at the column's width: beside the buttons, a long hint or
    // result would widen the column and push the viewer under the inspector.
    if let Some(text) = hint(app) {
        ui.add(egui::Label::new(text).wrap());
    }
}

/// What the tool says about the key at the playhead: why its pose failed, the solver's result,
/// or (with the tool on) what to do.
fn hint(app: &EditorApp) -> Option<egui::RichText> {
    let Some(k) = app.doc.key_at(app.ui.playhead) else {
        return app.ui.pose.active.then(|| egui::RichText::new("move the playhead onto a keyframe to pose it").weak());
    };
    let r = k.key_ref();
    if let Some(why) = app.ui.pose.failed.get(&r) {
        Some(egui::RichText::new(why).color(egui::Color32::LIGHT_RED))
    } else if r.pose != 0 {
        Some(match app.ui.pose.solved.get(&r) {
            Some((_, _, e)) => egui::RichText::new(format!("pose: handles {e:.1} px from their targets")).weak(),
            None => egui::RichText::new("solving the pose…").weak(),
        })
    } else {
        app.ui.pose.active.then(|| egui::RichText::new("click the frame to add a handle, drag it to move, right-click to pin").weak())
    }
}

/// Handles the tool's clicks and drags on the viewer `rect` and draws the handles.
pub fn interact(app: &mut EditorApp, ui: &mut egui::Ui, rect: egui::Rect) {
    let Some(res) = app.ui.loaded.as_ref().map(super::state::Loaded::res) else { return };
    let Some(key) = app.doc.key_at(app.ui.playhead).cloned() else { return };
    if !app.ui.pose.active {
        return;
    }
    let response = ui.interact(rect, egui::Id::unique("pose tool"), egui::Sense::click_and_drag());
    let pointer = response.interact_pointer_pos().or_else(|| response.hover_pos());
    let handles = match &app.ui.pose.drag {
        Some((id, _, live)) if *id == key.id => live.clone(),
        _ => key.pose.clone(),
    };
    if response.drag_started_by(egui::PointerButton::Primary) {
        // Where the button went down (egui reports the drag once the pointer has moved on).
        if let Some(p) = ui.input(|i| i.pointer.press_origin()).or(pointer) {
            let mut live = handles.clone();
            let i = match nearest(&live, rect, res, p) {
                Some(i) => i,
                None if live.len() < MAX_HANDLES => {
                    let at = to_model(rect, res, p);
                    live.push(Handle::drag(at, at));
                    live.len() - 1
                }
                None => {
                    app.ui.error(format!("a pose has at most {MAX_HANDLES} handles"), None);
                    return;
                }
            };
            app.ui.pose.selected = Some(i);
            app.ui.pose.drag = Some((key.id, i, live));
        }
    } else if response.dragged() {
        if let (Some((_, i, live)), Some(p)) = (app.ui.pose.drag.as_mut(), pointer) {
            if let Some(h) = live.get_mut(*i) {
                h.to = to_model(rect, res, p);
                h.pinned = false;
            }
        }
    } else if response.drag_stopped() {
        if let Some((id, _, live)) = app.ui.pose.drag.take() {
            set(app, id, live);
        }
    } else if response.clicked() {
        if let Some(p) = pointer {
            match nearest(&handles, rect, res, p) {
                Some(i) => app.ui.pose.selected = Some(i),
                None if handles.len() < MAX_HANDLES => {
                    let at = to_model(rect, res, p);
                    let mut next = handles.clone();
                    next.push(Handle::drag(at, at));
                    app.ui.pose.selected = Some(next.len() - 1);
                    set(app, key.id, next);
                }
                None => app.ui.error(format!("a pose has at most {MAX_HANDLES} handles"), None),
            }
        }
    } else if response.secondary_clicked() {
        if let Some(i) = pointer.and_then(|p| nearest(&handles, rect, res, p)) {
            let mut next = handles.clone();
            next[i] = if next[i].pinned { Handle { pinned: false, ..next[i] } } else { Handle::pin(next[i].from) };
            app.ui.pose.selected = Some(i);
            set(app, key.id, next);
        }
    }
    draw(ui, rect, res, &handles, app.ui.pose.selected);
}

/// Removes the selected handle of the key at the playhead; `false` when there is none (the
/// Delete key then deletes the keyframe as usual).
pub fn delete_selected(app: &mut EditorApp) -> bool {
    if !app.ui.pose.active {
        return false;
    }
    let Some(key) = app.doc.key_at(app.ui.playhead).cloned() else { return false };
    let Some(i) = app.ui.pose.selected.take().filter(|&i| i < key.pose.len()) else { return false };
    let mut next = key.pose.clone();
    next.remove(i);
    set(app, key.id, next);
    true
}

/// One pose edit, with a gesture of its own, so that if its solve fails the revert joins this
/// edit's undo step (Undo then goes back to before the edit, not to the failing handles).
fn set(app: &mut EditorApp, id: KeyId, handles: Vec<Handle>) {
    let gesture = Some(app.ui.next_gesture);
    app.ui.next_gesture += 1;
    app.ui.pose.gesture = gesture;
    app.command_in(&Command::SetPose { id, handles, gesture }, gesture);
}

fn draw(ui: &egui::Ui, rect: egui::Rect, res: usize, handles: &[Handle], selected: Option<usize>) {
    let painter = ui.painter_at(rect);
    for (i, h) in handles.iter().enumerate() {
        let from = to_screen(rect, res, h.from);
        let to = to_screen(rect, res, h.target());
        let colour = if Some(i) == selected { egui::Color32::YELLOW } else { egui::Color32::from_rgb(80, 220, 255) };
        if h.pinned {
            painter.rect_filled(egui::Rect::from_center_size(from, egui::vec2(8.0, 8.0)), 1.0, egui::Color32::from_rgb(255, 90, 90));
            continue;
        }
        painter.circle_stroke(from, 4.0, egui::Stroke::new(1.5, colour));
        if from.distance(to) > 1.0 {
            painter.arrow(from, to - from, egui::Stroke::new(2.0, colour));
        }
        painter.circle_filled(to, 4.0, colour);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn screen_and_model_coordinates_round_trip_and_clamp() {
        let rect = egui::Rect::from_min_size(egui::pos2(10.0, 20.0), egui::vec2(256.0, 256.0));
        for v in [[0.0, 0.0], [63.5, 100.25], [127.0, 127.0]] {
            let back = to_model(rect, 128, to_screen(rect, 128, v));
            assert!((back[0] - v[0]).abs() < 1e-4 && (back[1] - v[1]).abs() < 1e-4, "{v:?} → {back:?}");
        }
        // Pixel 0's centre is half a pixel (2 screen points here) inside the viewer.
        assert_eq!(to_screen(rect, 128, [0.0, 0.0]), egui::pos2(11.0, 21.0));
        assert_eq!(to_model(rect, 128, egui::pos2(0.0, 1000.0)), [0.0, 127.0]);
    }
}
