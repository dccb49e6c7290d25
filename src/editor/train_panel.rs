//! Training from the editor: the new-model window (the takes, crop over a preview of the
//! clip's first frame, resolution, length) and the training section of the inspector (progress, live loss
//! plot, pause/resume/cancel).

use super::actions::Action;
use super::state::{CropDrag, CropShape, Dialog, NewModel, TakeProbe};
use super::EditorApp;
use crate::pixels::Rgba;

pub fn training_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    let t = &app.ui.train;
    if !t.running && t.manifold_loss.is_empty() {
        return;
    }
    ui.separator();
    ui.heading("Training");
    let phase = if t.generator { "generator γ" } else { "manifold χ" };
    let frac = if t.total > 0 { t.step as f32 / t.total as f32 } else { 0.0 };
    ui.add(egui::ProgressBar::new(frac).text(format!("{phase}: step {} of {}", t.step, t.total)));
    if t.checkpoints > 0 {
        ui.weak(format!("preview uses checkpoint {}", t.checkpoints));
    }
    let manifold: Vec<[f64; 2]> = t.manifold_loss.clone();
    let generator: Vec<[f64; 2]> = t.generator_loss.clone();
    egui_plot::Plot::new("loss plot").height(120.0).allow_scroll(false).allow_zoom(false).allow_drag(false).show(ui, |plot| {
        plot.line(egui_plot::Line::new("warp loss", manifold));
        if !generator.is_empty() {
            plot.line(egui_plot::Line::new("γ L1", generator));
        }
    });
    let (running, paused) = (app.ui.train.running, app.ui.train.paused);
    ui.horizontal(|ui| {
        if running {
            if ui.button(if paused { "Resume" } else { "Pause" }).clicked() {
                app.push_action(Action::PauseTraining(!paused));
            }
            if ui.button("Cancel").on_hover_text("stop and keep the checkpoint; training again resumes").clicked() {
                app.push_action(Action::CancelTraining);
            }
        }
    });
}

pub fn new_model_window_ui(app: &mut EditorApp, ctx: &egui::Context) {
    let Dialog::NewModel(mut nm) = app.ui.dialog.clone() else { return };
    let mut open = true;
    let mut train = false;
    let title = new_model_title(&nm);
    let window = egui::Window::new(title).id(egui::Id::unique("new model window"));
    window.open(&mut open).collapsible(false).default_width(520.0).show(ctx, |ui| {
        ui.label(nm.video.display().to_string());
        if let Some(e) = &nm.error {
            ui.colored_label(ui.visuals().error_fg_color, e);
            return;
        }
        let Some(first) = nm.first.clone() else {
            ui.add(egui::Spinner::new());
            return;
        };
        ui.label(format!(
            "{}×{}{}{}",
            nm.width,
            nm.height,
            nm.frames.map_or(String::new(), |n| format!(", {n} frames")),
            nm.fps.map_or(String::new(), |f| format!(", {f:.1} fps"))
        ));
        if let Some(t) = nm.truncation {
            ui.colored_label(
                ui.visuals().warn_fg_color,
                format!("{t}: the file was cut short, and training will refuse it; copy it again from its source"),
            );
        }
        let takes_why_not = takes_ui(app, ui, &nm);
        crop_preview_ui(app, ui, &mut nm, &first);
        options_ui(ui, &mut nm);
        let why_not = takes_why_not.or(model_out_ui(app, ui, &mut nm));
        train = ui.add_enabled(why_not.is_none(), egui::Button::new("Train")).on_disabled_hover_text(why_not.unwrap_or_default()).clicked();
    });
    let typed = matches!(&app.ui.dialog, Dialog::NewModel(old) if old.out != nm.out).then(|| nm.out.clone());
    app.ui.dialog = if open { Dialog::NewModel(nm) } else { Dialog::None };
    if let Some(text) = typed {
        app.set_model_out(text);
    }
    if train {
        app.push_action(Action::StartTraining);
    }
}

/// The new-model window's title: what it offers, or, where the file could not even be read
/// (a project or video that is not there, a file of another kind), that it cannot be opened —
/// no model is on offer then.
pub fn new_model_title(nm: &NewModel) -> String {
    match (&nm.error, &nm.first) {
        (Some(_), None) => {
            let name = nm.video.file_name().map_or_else(|| nm.video.display().to_string(), |n| n.to_string_lossy().into_owned());
            format!("Cannot open {name}")
        }
        _ => NEW_MODEL_TITLE.to_string(),
    }
}

/// The new-model dialog's box for γ.
pub const GAN_BOX: &str = "also fit the generator γ (for the gan methods; seconds more)";

/// The new-model window's title while it offers a model.
pub const NEW_MODEL_TITLE: &str = "New model from a video";

/// The takes trained as one model: the video (take 1) and those added, each with its size and
/// frames and a Remove button, an *Add a take…* button, and why they cannot be trained (yet),
/// which is also why Train is not possible.
fn takes_ui(app: &mut EditorApp, ui: &mut egui::Ui, nm: &NewModel) -> Option<String> {
    if !nm.takes.is_empty() {
        ui.label(format!(
            "{} takes of one character, trained as one model{} (keys name a take and a frame: 2:120)",
            nm.takes.len() + 1,
            nm.total_frames().map_or(String::new(), |n| format!(", {n} frames in all"))
        ));
        let name = |p: &std::path::Path| p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
        egui::Grid::new("takes").num_columns(3).striped(true).show(ui, |ui| {
            ui.label("take 1").on_hover_text(nm.video.display().to_string());
            ui.label(name(&nm.video)).on_hover_text(nm.video.display().to_string());
            ui.label(format!("{}×{}{}", nm.width, nm.height, nm.frames.map_or(String::new(), |n| format!(", {n} frames"))));
            ui.end_row();
            for (i, take) in nm.takes.iter().enumerate() {
                ui.label(format!("take {}", i + 2));
                ui.label(name(&take.path)).on_hover_text(take.path.display().to_string());
                ui.horizontal(|ui| {
                    match &take.probe {
                        TakeProbe::Probing => {
                            ui.add(egui::Spinner::new());
                        }
                        TakeProbe::Probed { width, height, frames, .. } => {
                            ui.label(format!("{width}×{height}{}", frames.map_or(String::new(), |n| format!(", {n} frames"))));
                        }
                        TakeProbe::Failed(_) => {
                            ui.colored_label(ui.visuals().error_fg_color, "cannot be a take");
                        }
                    }
                    if ui.button("Remove").on_hover_text(format!("train without take {}", i + 2)).clicked() {
                        app.push_action(Action::RemoveTake(i));
                    }
                });
                ui.end_row();
            }
        });
    }
    let is_takes = nm.video.extension().is_some_and(|e| e.eq_ignore_ascii_case(crate::video::TAKES_EXT));
    let add = ui
        .add_enabled(!is_takes, egui::Button::new("Add a take…"))
        .on_hover_text(
            "another video, GIF or folder of frames of the same character, at the same frame size: trained with this one as one model",
        )
        .on_disabled_hover_text("this is a takes file already: list another take in it");
    if add.clicked() {
        app.push_action(Action::Pick(super::dialogs::Pick::AddTake));
    }
    let why = nm.takes_refused();
    if let Some(why) = &why {
        ui.colored_label(ui.visuals().error_fg_color, why);
    } else if let Some(list) = nm.takes_file() {
        ui.weak(format!("the crop cuts every take; Train lists the takes in {}", list.display()));
    }
    why
}

/// Where the model is written: a field and a Choose… button, and whether it can be written
/// there; why Train is not possible yet, if it is not.
fn model_out_ui(app: &mut EditorApp, ui: &mut egui::Ui, nm: &mut NewModel) -> Option<String> {
    ui.horizontal(|ui| {
        let l = ui.label("Model file");
        ui.add(egui::TextEdit::singleline(&mut nm.out).desired_width(360.0)).labelled_by(l.id);
        if ui.button("Choose…").on_hover_text("choose where the model is written").clicked() {
            app.push_action(Action::Pick(super::dialogs::Pick::ModelOut));
        }
    });
    let checked = nm.out_check.as_ref().filter(|(p, _)| p.as_path() == std::path::Path::new(nm.out.trim())).map(|(_, a)| a);
    match checked {
        _ if nm.out.trim().is_empty() => Some("say where the model is written".to_string()),
        Some(Err(why)) => {
            let why = why.to_string();
            ui.colored_label(ui.visuals().error_fg_color, &why);
            Some(why)
        }
        Some(Ok(())) => {
            ui.weak("training writes the model there, and its checkpoint beside it");
            None
        }
        None => {
            ui.weak("checking that the folder can be written…");
            Some("checking that the folder can be written…".to_string())
        }
    }
}

/// The height the new-model window needs below its preview (the options, the model's file and
/// Train), in points.
const BELOW_PREVIEW: f32 = 240.0;

/// The clip's first frame with the crop drawn over it; a box or a rectangle follows drags (a
/// rectangle's bottom-right corner resizes it).
fn crop_preview_ui(app: &mut EditorApp, ui: &mut egui::Ui, nm: &mut NewModel, first: &Rgba) {
    let tex = match &app.ui.probe_texture {
        Some((p, t)) if *p == nm.video => t.clone(),
        _ => {
            let t = super::textures::upload(ui.ctx(), "probe", first);
            app.ui.probe_texture = Some((nm.video.clone(), t.clone()));
            t
        }
    };
    // The picture fits 480 points wide or high, whichever is its longer side, and less high
    // where the window would run past the screen (a list of takes makes it taller): what
    // follows it, the options and Train, stays in sight.
    let room = (ui.ctx().content_rect().bottom() - ui.cursor().top() - BELOW_PREVIEW).clamp(120.0, 480.0);
    let scale = (480.0 / first.width.max(first.height).max(1) as f32).min(room / first.height.max(1) as f32);
    let size = egui::vec2(first.width as f32 * scale, first.height as f32 * scale);
    let r = ui.add(egui::Image::new((tex.id(), size)).sense(egui::Sense::drag()).alt_text(CROP_PREVIEW));
    let img_scale = size.x / nm.width.max(1) as f32;
    let (x0, y0, cw, ch) = crate::video::crop_area(&nm.crop(), nm.width, nm.height);
    let area =
        egui::Rect::from_min_size(r.rect.min + egui::vec2(x0 as f32, y0 as f32) * img_scale, egui::vec2(cw as f32, ch as f32) * img_scale);
    ui.painter().rect_stroke(area, 0.0, egui::Stroke::new(2.0, egui::Color32::YELLOW), egui::StrokeKind::Inside);
    if nm.shape == CropShape::Rect {
        let corner = egui::Rect::from_center_size(area.max, egui::vec2(14.0, 14.0));
        ui.painter().rect_filled(corner, 2.0, egui::Color32::YELLOW);
        // The corner's own widget, on top of the picture and larger than drawn (it reaches
        // past the picture's edge, where a press would otherwise move the window). It senses
        // drags only, so a drag on it starts at the press, not once egui has told it from a click.
        let grab = ui
            .interact(corner.expand(CORNER_GRAB), ui.scope_id().with("crop corner"), egui::Sense::drag())
            .on_hover_cursor(egui::CursorIcon::ResizeNwSe);
        grab.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, CROP_CORNER));
        follow_drag(nm, ui, &grab, img_scale, true);
        // Room below the picture for the grab area, clear of the options' row.
        ui.add_space(CORNER_GRAB + 3.0);
    }
    follow_drag(nm, ui, &r, img_scale, false);
}

/// The crop preview's and its corner's names (for screen readers and tests).
pub const CROP_PREVIEW: &str = "the crop over the clip's first frame";
pub const CROP_CORNER: &str = "the crop's corner (drag to resize)";

/// Points the corner's grab area reaches past its drawn square on each side.
const CORNER_GRAB: f32 = 7.0;

/// Starts, follows and ends a drag of `r`: the crop (or, `resize`, its corner) follows the
/// pointer's whole way from the press, at `scale` points per source pixel.
fn follow_drag(nm: &mut NewModel, ui: &egui::Ui, r: &egui::Response, scale: f32, resize: bool) {
    if r.drag_started() {
        let origin = ui.input(|i| i.pointer.press_origin()).or(r.interact_pointer_pos());
        nm.crop_drag = origin.map(|origin| CropDrag { resize, origin, start: [nm.x, nm.y, nm.w, nm.h] });
    }
    let Some(d) = nm.crop_drag.filter(|d| d.resize == resize) else { return };
    if r.dragged() || r.drag_stopped() {
        if let Some(p) = r.interact_pointer_pos().or(ui.input(|i| i.pointer.latest_pos())) {
            drag_crop(nm, &d, (p - d.origin) / scale);
        }
    }
    if r.drag_stopped() {
        nm.crop_drag = None;
    }
}

/// Moves the box or rectangle by `d` source pixels from where the drag started, or (a
/// rectangle's corner) its bottom-right corner, keeping it inside the frame and at least 16
/// pixels a side.
fn drag_crop(nm: &mut NewModel, drag: &CropDrag, d: egui::Vec2) {
    let moved = |v: u32, by: f32, max: u32| (v as f32 + by).round().clamp(0.0, max as f32) as u32;
    let [x, y, w, h] = drag.start;
    match (nm.shape, drag.resize) {
        (CropShape::Box, _) => {
            nm.x = moved(x, d.x, nm.width.saturating_sub(nm.size));
            nm.y = moved(y, d.y, nm.height.saturating_sub(nm.size));
        }
        (CropShape::Rect, false) => {
            nm.x = moved(x, d.x, nm.width.saturating_sub(nm.w));
            nm.y = moved(y, d.y, nm.height.saturating_sub(nm.h));
        }
        (CropShape::Rect, true) => {
            nm.w = moved(w, d.x, nm.width.saturating_sub(nm.x)).max(16);
            nm.h = moved(h, d.y, nm.height.saturating_sub(nm.y)).max(16);
        }
        _ => {}
    }
}

/// The crop, resolution, training length and generator choices.
fn options_ui(ui: &mut egui::Ui, nm: &mut NewModel) {
    ui.horizontal(|ui| {
        ui.radio_value(&mut nm.shape, CropShape::Full, "whole frame")
            .on_hover_text("the footage's own shape: in-betweens and exports keep it");
        if ui.radio_value(&mut nm.shape, CropShape::Rect, "rectangle (drag it; its corner resizes)").clicked() {
            // It starts as the whole frame, which it then shrinks from.
            (nm.x, nm.y, nm.w, nm.h) = (0, 0, nm.width, nm.height);
        }
        ui.radio_value(&mut nm.shape, CropShape::Center, "centre square");
        ui.radio_value(&mut nm.shape, CropShape::Box, "square box with margin");
    });
    match nm.shape {
        CropShape::Box => {
            ui.horizontal(|ui| {
                let max_side = nm.width.min(nm.height).max(1);
                ui.add(egui::DragValue::new(&mut nm.x).range(0..=nm.width).prefix("x "));
                ui.add(egui::DragValue::new(&mut nm.y).range(0..=nm.height).prefix("y "));
                ui.add(egui::DragValue::new(&mut nm.size).range(8..=max_side).prefix("size "));
                ui.add(egui::DragValue::new(&mut nm.margin).range(0..=max_side / 2).prefix("margin "));
            });
        }
        CropShape::Rect => {
            ui.horizontal(|ui| {
                ui.add(egui::DragValue::new(&mut nm.x).range(0..=nm.width.saturating_sub(16)).prefix("x "));
                ui.add(egui::DragValue::new(&mut nm.y).range(0..=nm.height.saturating_sub(16)).prefix("y "));
                ui.add(egui::DragValue::new(&mut nm.w).range(16..=nm.width.saturating_sub(nm.x).max(16)).prefix("w "));
                ui.add(egui::DragValue::new(&mut nm.h).range(16..=nm.height.saturating_sub(nm.y).max(16)).prefix("h "));
            });
        }
        CropShape::Full | CropShape::Center => {}
    }
    let (_, _, cw, ch) = crate::video::crop_area(&nm.crop(), nm.width, nm.height);
    ui.weak(format!("the crop is {cw}×{ch}; the model sees it at its square resolution, and exports keep its shape"));
    ui.horizontal(|ui| {
        ui.label("Resolution");
        ui.radio_value(&mut nm.res, 128, "128²");
        ui.radio_value(&mut nm.res, 256, "256²");
    });
    ui.horizontal(|ui| {
        ui.radio_value(&mut nm.quick, true, "quick (minutes: to try the clip)");
        ui.radio_value(&mut nm.quick, false, "full (best quality; long on a CPU)");
    });
    ui.checkbox(&mut nm.gan, GAN_BOX);
}
