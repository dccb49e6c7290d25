//! The status bar: running jobs with progress and cancel, the last message or error (with a
//! button to fix a missing file), and the method, path and backend in use.

use super::actions::Action;
use super::dialogs::Pick;
use super::state::Fix;
use super::EditorApp;
use crate::worker::Task;

/// What waits for a new video's model while it trains (the status bar's hover text).
pub const WAITING_FOR_MODEL: &str = "Until training's first checkpoint, in-betweens are drawn without the model: warp (on the straight line), flow and cross-fade. Waiting for the model: the manifold, spline and footage paths (keys far apart, or from different stretches), the generator and detail transfer, and the pose tool.";

fn task_name(t: Task) -> &'static str {
    match t {
        Task::Open => "Opening",
        Task::Render => "In-betweens",
        Task::Export => "Export",
        Task::Train => "Training",
        Task::File => "Files",
    }
}

pub fn status_bar_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    egui::Panel::bottom("status bar").show(ui, |ui| {
        // The facts on the right first: the jobs and the message get the room left of them, and
        // a long message is cut to it (whole on hover) instead of being drawn under them.
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            facts_ui(app, ui);
            ui.with_layout(egui::Layout::left_to_right(egui::Align::Center), |ui| {
                jobs_ui(app, ui);
                notice_ui(app, ui);
            });
        });
    });
}

/// Running jobs with their progress and a Cancel button.
fn jobs_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    for r in app.ui.running.clone() {
        ui.label(format!("{}: {}", task_name(r.task), r.message));
        if r.total > 0 {
            ui.add(egui::ProgressBar::new(r.done as f32 / r.total as f32).desired_width(120.0).show_percentage());
        } else {
            ui.add(egui::Spinner::new());
        }
        if r.cancel.is_some() && ui.small_button("Cancel").clicked() {
            app.push_action(Action::CancelTask(r.task));
        }
        ui.separator();
    }
}

/// The last message or error, its fix and its dismiss button (before it, so a long message
/// never pushes them out of sight).
fn notice_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    let Some(n) = app.ui.notice.clone() else { return };
    if ui.small_button("x").on_hover_text("dismiss").clicked() {
        app.ui.notice = None;
    }
    match n.fix {
        Some(Fix::LocateModel) if ui.button("Locate model…").clicked() => app.push_action(Action::Pick(Pick::LocateModel)),
        Some(Fix::LocateSource) if ui.button("Locate clip…").clicked() => app.push_action(Action::Pick(Pick::LocateSource)),
        _ => {}
    }
    let color = if n.error { ui.visuals().error_fg_color } else { ui.visuals().text_color() };
    ui.add(egui::Label::new(egui::RichText::new(&n.text).color(color)).truncate()).on_hover_text(&n.text);
}

/// What the in-betweens on screen are made with and where, and what the model lacks.
fn facts_ui(app: &EditorApp, ui: &mut egui::Ui) {
    let s = &app.doc.synthesis;
    ui.weak(format!("{} · {} path · {}", super::inspector::method_label(s.method), s.path.name(), app.ui.backend));
    if app.ui.loaded.as_ref().is_some_and(|l| l.model.is_none()) {
        let what = match app.ui.train.running {
            true => "waiting for the model: far keys, poses, detail",
            false => "no model: train again for far keys, poses, detail",
        };
        ui.colored_label(ui.visuals().warn_fg_color, what).on_hover_text(WAITING_FOR_MODEL);
    }
    if app.ui.loaded.as_ref().is_some_and(|l| l.unprotected) {
        let path = app.doc.resolve(app.doc_path.as_deref(), &app.doc.model);
        ui.colored_label(ui.visuals().warn_fg_color, "model unprotected (no checksum)")
            .on_hover_text(crate::model::Protection::Unprotected.advice(&path));
    }
}
