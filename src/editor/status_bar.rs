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
                // What does not fit in a narrow window is cut at the facts, not drawn under them.
                ui.shrink_clip_rect(ui.max_rect());
                // The jobs take at most half of the room beside a message, which keeps the rest.
                let share = if app.ui.notice.is_some() { 0.5 } else { 1.0 };
                let room = egui::Rect::from_min_size(ui.cursor().min, egui::vec2(ui.available_width() * share, ui.available_height()));
                let mut jobs = ui.new_child(egui::UiBuilder::new().max_rect(room).layout(egui::Layout::left_to_right(egui::Align::Center)));
                jobs.shrink_clip_rect(room);
                jobs_ui(app, &mut jobs);
                ui.advance_cursor_after_rect(jobs.min_rect().intersect(room));
                notice_ui(app, ui);
            });
        });
    });
}

/// Running jobs with their progress and a Cancel button.
fn jobs_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    for r in app.ui.running.clone() {
        let what = format!("{}: {}", task_name(r.task), r.message);
        ui.add(egui::Label::new(what.as_str()).truncate()).on_hover_text(what);
        if r.total > 0 {
            let width = (ui.available_width() * 0.4).clamp(40.0, 120.0);
            ui.add(egui::ProgressBar::new(r.done as f32 / r.total as f32).desired_width(width).show_percentage());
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
    if let Some(said) = crate::gpu::fallback() {
        ui.colored_label(ui.visuals().warn_fg_color, "GPU fell back to the CPU").on_hover_text(said);
    }
    if app.ui.loaded.as_ref().is_some_and(|l| l.unprotected) {
        let path = app.doc.resolve(app.doc_path.as_deref(), &app.doc.model);
        ui.colored_label(ui.visuals().warn_fg_color, "model unprotected (no checksum)")
            .on_hover_text(crate::model::Protection::Unprotected.advice(&path));
    }
}
