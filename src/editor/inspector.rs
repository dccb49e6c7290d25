//! The inspector: synthesis settings (method, path, λ, α, β, k), the selected keyframe, the
//! project's frame rate, the model, and training.

use super::actions::Action;
use super::dialogs::Pick;
use super::frame_field::{frame_drag, number_drag};
use super::state::Loaded;
use super::EditorApp;
use crate::inbetween::{Align, Method, Structure};
use crate::path::{Ease, PathKind};
use crate::project::{Command, Synthesis};

pub fn inspector_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    let panel = egui::Panel::right("inspector").resizable(true).default_size(300.0).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            synthesis_ui(app, ui);
            ui.separator();
            key_ui(app, ui);
            ui.separator();
            model_ui(app, ui);
            super::train_panel::training_ui(app, ui);
        });
    });
    app.ui.inspector_rect = panel.response.rect;
}

/// Emits a synthesis change; drags of one slider share a gesture (one undo step).
fn set_synthesis(app: &mut EditorApp, s: Synthesis, r: &egui::Response) {
    let gesture = app.gesture(r);
    if s != app.doc.synthesis {
        app.push(Command::SetSynthesis { synthesis: s, gesture });
    }
}

fn synthesis_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    ui.heading("In-betweens");
    let has_gan = app.ui.loaded.as_ref().is_some_and(super::state::Loaded::has_generator);
    let mut s = app.doc.synthesis;
    egui::Grid::new("synthesis").num_columns(2).show(ui, |ui| {
        method_rows_ui(app, ui, &mut s, has_gan);
        let detail = s.method == Method::Detail;
        let warp = s.method == Method::Warp || (detail && s.structure == Structure::Warp);
        let before = s.warp;
        super::warp_panel::warp_rows_ui(ui, &mut s.warp, warp);
        if s.warp != before {
            app.push(Command::SetSynthesis { synthesis: s, gesture: None });
        }
        detail_rows_ui(app, ui, &mut s, has_gan);
    });
}

/// The method and path rows; each change is one command.
fn method_rows_ui(app: &mut EditorApp, ui: &mut egui::Ui, s: &mut Synthesis, has_gan: bool) {
    let l = ui.label("Method");
    let before = s.method;
    egui::ComboBox::from_id_salt("method")
        .selected_text(method_label(s.method))
        .show_ui(ui, |ui| {
            for m in Method::ALL {
                let needs_gan = m == Method::Gan || (m == Method::Detail && s.structure == Structure::Gan);
                ui.add_enabled_ui(has_gan || !needs_gan, |ui| {
                    let r = ui.selectable_value(&mut s.method, m, method_label(m)).on_disabled_hover_text("this model has no generator");
                    if needs_gan {
                        r.on_hover_text(GENERATOR_NEEDS);
                    }
                });
            }
        })
        .response
        .labelled_by(l.id);
    if s.method != before {
        app.push(Command::SetSynthesis { synthesis: *s, gesture: None });
    }
    ui.end_row();
    if s.method == Method::Gan || (s.method == Method::Detail && s.structure == Structure::Gan) {
        ui.label("");
        ui.label(egui::RichText::new(GENERATOR_LINE).small()).on_hover_text(GENERATOR_NEEDS);
        ui.end_row();
    }
    let l = ui.label("Path");
    let before = s.path;
    egui::ComboBox::from_id_salt("path")
        .selected_text(s.path.name())
        .show_ui(ui, |ui| {
            for p in PathKind::ALL {
                ui.selectable_value(&mut s.path, p, p.name());
            }
        })
        .response
        .labelled_by(l.id);
    if s.path != before {
        app.push(Command::SetSynthesis { synthesis: *s, gesture: None });
    }
    ui.end_row();
}

/// Detail transfer's rows: the structure, λ, α, β, k and the alignment, greyed out unless the
/// method is detail transfer; a slider's drag is one command.
fn detail_rows_ui(app: &mut EditorApp, ui: &mut egui::Ui, s: &mut Synthesis, has_gan: bool) {
    let detail = s.method == Method::Detail;
    let l = ui.label("Detail onto");
    let before = s.structure;
    ui.add_enabled_ui(detail, |ui| {
        egui::ComboBox::from_id_salt("structure")
            .selected_text(structure_label(s.structure))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut s.structure, Structure::Warp, structure_label(Structure::Warp)).on_hover_text(
                    "the warp in-between: the footage's colours and shapes, sharpened by the keys' and nearest frames' detail",
                );
                ui.add_enabled_ui(has_gan, |ui| {
                    ui.selectable_value(&mut s.structure, Structure::Gan, structure_label(Structure::Gan))
                        .on_disabled_hover_text("this model has no generator")
                        .on_hover_text(GENERATOR_NEEDS);
                });
            })
            .response
            .labelled_by(l.id)
    })
    .response
    .on_disabled_hover_text("only detail transfer has a structure frame");
    if s.structure != before {
        app.push(Command::SetSynthesis { synthesis: *s, gesture: None });
    }
    ui.end_row();
    ui.label("Detail / structure");
    let travel = travel_at_playhead(app).filter(|_| detail);
    // λ weighs the structure's picture against a real frame's detail; the warp in-between is
    // as detailed as the real frames (on the clips measured), so no setting changes what an
    // artist sees: offered there only where the segment's own frames say otherwise.
    if detail && s.structure == Structure::Warp && travel.is_none_or(|t| levels(t) < VISIBLE_LEVELS) {
        ui.label(LAMBDA_ON_WARP).on_hover_text(LAMBDA_TIP);
        travel_row(ui, travel);
    } else {
        let slider =
            egui::Slider::new(&mut s.lambda, 0.0..=LAMBDA_MAX).logarithmic(true).smallest_positive(f64::from(LAMBDA_MIN)).text("λ");
        let r = ui.add_enabled(detail, slider);
        // Beside the slider, over the inspector: a tooltip moved left to fit would cover the viewer.
        let r = super::tooltip::hover_text_rightwards(r, LAMBDA_TIP).on_disabled_hover_text(ONLY_DETAIL);
        set_synthesis(app, *s, &r);
        if detail {
            ui.end_row();
            ui.label("");
            ui.label(egui::RichText::new(LAMBDA_TRADES).small());
            travel_row(ui, travel);
        }
    }
    ui.end_row();
    ui.label("α (data)");
    let r = ui.add_enabled(detail, egui::Slider::new(&mut s.alpha, 0.0..=10.0).text("α")).on_disabled_hover_text(ONLY_DETAIL);
    set_synthesis(app, *s, &r);
    ui.end_row();
    ui.label("β (smoothness)");
    let r = ui.add_enabled(detail, egui::Slider::new(&mut s.beta, 0.0..=10.0).text("β")).on_disabled_hover_text(ONLY_DETAIL);
    set_synthesis(app, *s, &r);
    ui.end_row();
    ui.label("k (candidates)");
    // The keys are candidates already: k = 0 is keys only.
    let r = ui.add_enabled(detail, egui::Slider::new(&mut s.k, 0..=8).text("k")).on_disabled_hover_text(ONLY_DETAIL);
    set_synthesis(app, *s, &r);
    ui.end_row();
    ui.label("Align");
    let before = s.align;
    ui.add_enabled_ui(detail, |ui| {
        ui.selectable_value(&mut s.align, Align::Manifold, "manifold");
        ui.selectable_value(&mut s.align, Align::Flow, "optical flow");
    })
    .response
    .on_disabled_hover_text(ONLY_DETAIL);
    if s.align != before {
        app.push(Command::SetSynthesis { synthesis: *s, gesture: None });
    }
    ui.end_row();
}

/// γ in a line, under the method where γ draws the frames.
pub const GENERATOR_LINE: &str = "γ: the nearest real frames moved onto the pose";

/// What the generator's frames are, said wherever they can be chosen.
const GENERATOR_NEEDS: &str = "The generator γ draws each frame from the pose alone: the nearest training frames moved \
     onto it, with the pose's own coarse look, carried into the keys. It is softer than the warp; on keys far apart it \
     stays nearer the real frames than the warp on some clips and not on others. Detail transfer onto it puts real \
     texture back, as much as λ says.";

/// What λ weighs (the slider's hover text).
pub const LAMBDA_TIP: &str =
    "Screened-Poisson weight of the structure frame: 0 = all detail from the real frames, 100 = the structure's picture";

/// The one line under the slider: what λ trades.
pub const LAMBDA_TRADES: &str = "left: real texture; right: the structure's look";

/// Said instead of the slider where λ can change nothing visible.
pub const LAMBDA_ON_WARP: &str =
    "λ changes nothing visible here: the warp in-between is already as detailed as the real frames it would take texture from.";

/// How much λ's whole travel changes the segment at the playhead (drawn by detail transfer):
/// the segment that holds it, or the one that starts at a key there; `None` until it is drawn.
fn travel_at_playhead(app: &EditorApp) -> Option<f32> {
    let at = app.ui.playhead;
    let spec = crate::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(at) || s.start_time == at)?;
    app.ui.segments.get(&spec.key)?.travel
}

/// The measured line, on a grid row of its own under the λ row, once the segment is drawn.
fn travel_row(ui: &mut egui::Ui, travel: Option<f32>) {
    if let Some(travel) = travel {
        ui.end_row();
        ui.label("");
        ui.label(egui::RichText::new(travel_line(travel)).small()).on_hover_text(TRAVEL_TIP);
    }
}

/// Below this mean change (of 255 levels a pixel) λ's two ends look alike.
pub const VISIBLE_LEVELS: f32 = 1.0;

/// λ's travel (0–1) in levels of 255, rounded as [`travel_line`] writes it, so that what the
/// inspector decides and what it says agree.
fn levels(travel: f32) -> f32 {
    (travel * 2550.0).round() / 10.0
}

/// The measured line under the slider: how much λ's whole travel (0 to the structure's picture)
/// changes this segment, a pixel on average.
pub fn travel_line(travel: f32) -> String {
    let levels = levels(travel);
    if levels < VISIBLE_LEVELS {
        format!("λ changes this segment by {levels:.1} of 255 levels: too little to see")
    } else {
        format!("λ changes this segment by {levels:.1} of 255 levels")
    }
}

/// What the measured line measures (its hover text).
const TRAVEL_TIP: &str = "Measured on the frames of the segment at the playhead: the mean change of a pixel from λ = 0 \
     (the real frames' detail) to the structure's own picture, the slider's whole travel and a little more. Where it is under one level the slider's ends look alike: \
     the structure is already as detailed as the real frames.";

/// The slider's ends past 0, a decade each side of where λ moves the picture most (the
/// decades beyond move it by a tenth as much: `docs/results.md`, "The generator γ"): at 100 the
/// blend is the structure's picture to within 8 % at the finest detail.
pub const LAMBDA_MIN: f32 = 0.01;
pub const LAMBDA_MAX: f32 = 100.0;

/// Why a detail-transfer control is greyed out.
const ONLY_DETAIL: &str = "only detail transfer uses this: choose Method ▸ detail transfer";

fn structure_label(s: Structure) -> &'static str {
    match s {
        Structure::Warp => "warp in-between",
        Structure::Gan => "generator γ's frame",
    }
}

pub(super) fn method_label(m: Method) -> &'static str {
    match m {
        Method::Warp => "warp (flow between the keys)",
        Method::Gan => "generator γ",
        Method::Detail => "detail transfer",
        Method::Flow => "optical flow",
        Method::Crossfade => "cross-fade",
    }
}

fn key_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    ui.heading("Keyframe");
    let Some(k) = app.ui.selected.and_then(|id| app.doc.key(id)).cloned() else {
        ui.weak("Click a keyframe on the timeline.");
        fps_ui(app, ui);
        return;
    };
    let next = app.doc.keys.iter().find(|n| n.time > k.time).map(|n| n.time);
    key_grid(app, ui, &k, next);
    ui.horizontal(|ui| {
        if ui.button("Use scrubbed frame").on_hover_text("show the source viewer's frame at this key").clicked() {
            app.push(Command::SetKeySource { id: k.id, source_frame: app.ui.scrub });
        }
        if ui
            .button("Delete")
            .on_hover_text(format!("Delete this keyframe ({})", super::shortcuts::label(ui.ctx(), &super::shortcuts::DELETE_KEY)))
            .clicked()
        {
            app.push_action(Action::DeleteKeyframe);
        }
    });
    if next.is_some() {
        super::segment_panel::segment_ui(app, ui, &k);
    }
    if !k.pose.is_empty() {
        ui.horizontal(|ui| {
            let pinned = k.pose.iter().filter(|h| h.pinned).count();
            ui.label(format!("Posed: {} ({pinned} pinned)", super::wording::count(k.pose.len(), "handle")));
            if ui.button("Clear pose").on_hover_text("remove every handle: the key shows its source frame again").clicked() {
                app.push(Command::SetPose { id: k.id, handles: Vec::new(), gesture: None });
            }
        });
    }
    fps_ui(app, ui);
}

/// The key's grid: its time, its source frame (and take), and with a next key the
/// in-betweens until it and the timing.
fn key_grid(app: &mut EditorApp, ui: &mut egui::Ui, k: &crate::project::KeyFrame, next: Option<u32>) {
    let loaded = app.ui.loaded.clone();
    egui::Grid::new("key").num_columns(2).show(ui, |ui| {
        ui.label("At frame");
        ui.label(k.time.to_string());
        ui.end_row();
        let l = ui.label("Source frame");
        // Over the frames the clip has (typed `120` or `2:120`), else any number until it is loaded.
        let (r, f) = match &loaded {
            Some(loaded) => {
                let at = loaded.position(k.source_frame);
                let mut pos = at;
                let r = ui.add(frame_drag(loaded, &mut pos));
                (r, if pos == at { k.source_frame } else { loaded.frame_at(pos) })
            }
            None => {
                let mut f = k.source_frame;
                (ui.add(number_drag(&mut f)), f)
            }
        };
        let r = r.labelled_by(l.id).on_hover_text("a frame of the clip: 120, or 2:120 for frame 120 of take 2");
        let gesture = app.gesture(&r);
        if f != k.source_frame {
            app.push_in(Command::SetKeySource { id: k.id, source_frame: f }, gesture);
        }
        ui.end_row();
        if let Some(take) = loaded.as_ref().and_then(|l| l.take_label(k.source_frame)) {
            ui.label("Take");
            ui.label(take);
            ui.end_row();
        }
        if let Some(next) = next {
            let l = ui.label("In-betweens");
            let mut n = next - k.time - 1;
            let r = ui
                .add(egui::DragValue::new(&mut n).range(0..=600))
                .labelled_by(l.id)
                .on_hover_text("frames until the next keyframe; later keys move");
            let gesture = app.gesture(&r);
            if n != next - k.time - 1 {
                app.push_in(Command::SetInbetweens { id: k.id, inbetweens: n }, gesture);
            }
            ui.end_row();
            let l = ui.label("Timing");
            let mut e = k.ease;
            egui::ComboBox::from_id_salt("ease")
                .selected_text(e.name())
                .show_ui(ui, |ui| {
                    for c in Ease::ALL {
                        ui.selectable_value(&mut e, c, c.name());
                    }
                })
                .response
                .labelled_by(l.id);
            if e != k.ease {
                app.push(Command::SetEase { id: k.id, ease: e });
            }
            ui.end_row();
        }
    });
}

fn fps_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    let mut fps = app.doc.fps;
    ui.horizontal(|ui| {
        let l = ui.label("Frame rate");
        let r = ui.add(egui::DragValue::new(&mut fps).range(1.0..=120.0).speed(0.1).suffix(" fps")).labelled_by(l.id);
        let gesture = app.gesture(&r);
        if fps != app.doc.fps {
            app.push_in(Command::SetFps { fps }, gesture);
        }
    });
}

fn model_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    ui.heading("Model");
    match &app.ui.loaded {
        Some(Loaded { model: None, clip, .. }) => {
            ui.label(format!("{}², {} frames", clip.res, clip.len()));
            ui.colored_label(egui::Color32::YELLOW, "training: no model yet").on_hover_text(super::status_bar::WAITING_FOR_MODEL);
        }
        Some(l @ Loaded { model: Some(model), .. }) => {
            let m = &model.meta;
            ui.label(format!("{}², {} frames, |Z| = {}", m.res(), m.numbers.len(), model.k()));
            ui.label(if l.has_generator() { "with generator γ" } else { "manifold only (warp and cross-fade)" });
            if l.from_checkpoint {
                ui.colored_label(egui::Color32::YELLOW, "preview from a training checkpoint");
            }
        }
        None => {
            ui.weak("no model loaded");
        }
    }
    let name = app.doc.model.file_name().map_or_else(|| app.doc.model.display().to_string(), |n| n.to_string_lossy().into_owned());
    ui.weak(name).on_hover_text(app.doc.model.display().to_string());
    let mut gpu = app.ui.use_gpu;
    let r = ui.add_enabled(app.ui.gpu_available, egui::Checkbox::new(&mut gpu, GPU_CHECKBOX));
    r.on_hover_text(format!("now: {}", app.ui.backend)).on_disabled_hover_text("no GPU renderer");
    if gpu != app.ui.use_gpu {
        app.push_action(Action::UseGpu(gpu));
    }
    if ui.add_enabled(!app.ui.train.running, egui::Button::new("Train a model on a video…")).clicked() {
        app.push_action(Action::Pick(Pick::NewFromVideo));
    }
}

/// The inspector's GPU switch, which every GPU error's hint names.
pub const GPU_CHECKBOX: &str = "Warp and blend on the GPU";

#[cfg(test)]
mod tests {
    /// A GPU error names the switch the artist can find, by its label in the inspector.
    #[test]
    fn a_gpu_error_names_the_inspectors_switch_and_the_command_lines() {
        let e = crate::model::ModelError::from(crate::gpu::GpuError::Input("a test".into()));
        let said = e.to_string();
        assert!(said.contains(&format!("“{}”", super::GPU_CHECKBOX)) && said.contains("--gpu off") && said.contains("a test"), "{said}");
    }
}
