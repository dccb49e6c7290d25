//! The inspector's segment section, for the segment that starts at the selected key: its own
//! path and method over the project's, the frames it passes on the artist's say (via frames),
//! what draws it and why, and a strip of the source frames its path passes. Every change is one
//! [`Command::SetSegment`], so undo covers it and the project file keeps it.

use super::inspector::method_label;
use super::EditorApp;
use crate::inbetween::{Method, Structure};
use crate::path::{PathKind, MAX_VIA};
use crate::project::{Command, KeyFrame, SegmentChoice};
use crate::video::number_label;

/// The segment section for the segment that starts at key `k`.
pub(super) fn segment_ui(app: &mut EditorApp, ui: &mut egui::Ui, k: &KeyFrame) {
    ui.separator();
    ui.strong("Segment to the next key");
    choice_ui(app, ui, k);
    via_ui(app, ui, k);
    route_ui(app, ui, k);
}

/// What the timeline writes on a segment whose choices are its own, or `None` where it
/// follows the project.
pub(super) fn override_label(choice: &SegmentChoice) -> Option<String> {
    let mut parts: Vec<String> = Vec::new();
    if let Some(p) = choice.path {
        parts.push(p.name().to_string());
    }
    if let Some(m) = choice.method {
        parts.push(m.name().to_string());
    }
    if !choice.via.is_empty() {
        parts.push(format!("via {}", choice.via.iter().map(|&n| number_label(n)).collect::<Vec<_>>().join(", ")));
    }
    if choice.directness > 0 {
        parts.push(format!("{} % direct", choice.directness));
    }
    (!parts.is_empty()).then(|| parts.join(" · "))
}

fn push_choice(app: &mut EditorApp, k: &KeyFrame, segment: SegmentChoice) {
    if segment != k.segment {
        app.push(Command::SetSegment { id: k.id, segment });
    }
}

/// The segment's own path and method, or the project's.
fn choice_ui(app: &mut EditorApp, ui: &mut egui::Ui, k: &KeyFrame) {
    let project = app.doc.synthesis;
    let has_gan = app.ui.loaded.as_ref().is_some_and(super::state::Loaded::has_generator);
    let mut c = k.segment.clone();
    egui::Grid::new("segment choice").num_columns(2).show(ui, |ui| {
        let l = ui.label("Its path");
        let project_path = format!("the project's: {}", project.path.name());
        let shown = c.path.map_or_else(|| project_path.clone(), |p| p.name().to_string());
        egui::ComboBox::from_id_salt("segment path")
            .selected_text(shown)
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut c.path, None, project_path);
                for p in PathKind::ALL {
                    ui.selectable_value(&mut c.path, Some(p), p.name());
                }
            })
            .response
            .labelled_by(l.id)
            .on_hover_text("this segment's own path, over the project's Path above");
        ui.end_row();
        let l = ui.label("Its method");
        let project_method = format!("the project's: {}", method_label(project.method));
        let shown = c.method.map_or_else(|| project_method.clone(), |m| method_label(m).to_string());
        egui::ComboBox::from_id_salt("segment method")
            .selected_text(shown)
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut c.method, None, project_method);
                for m in Method::ALL {
                    let needs_gan = m == Method::Gan || (m == Method::Detail && project.structure == Structure::Gan);
                    ui.add_enabled_ui(has_gan || !needs_gan, |ui| {
                        ui.selectable_value(&mut c.method, Some(m), method_label(m)).on_disabled_hover_text("this model has no generator");
                    });
                }
            })
            .response
            .labelled_by(l.id)
            .on_hover_text("this segment's own method, over the project's Method above");
        ui.end_row();
        directness_row(app, ui, k);
    });
    push_choice(app, k, c);
}

/// How direct the segment's path through the footage is; one drag is one undo step.
fn directness_row(app: &mut EditorApp, ui: &mut egui::Ui, k: &KeyFrame) {
    let l = ui.label("Directness");
    let mut d = k.segment.directness;
    let r = ui
        .add(egui::Slider::new(&mut d, 0..=100).suffix(" %"))
        .labelled_by(l.id)
        .on_hover_text("paths through the footage: 0 % passes many real frames, at a quick pace; 100 % the fewest, at a slower pace");
    let gesture = app.gesture(&r);
    if d != k.segment.directness {
        app.push_in(Command::SetSegment { id: k.id, segment: SegmentChoice { directness: d, ..k.segment.clone() } }, gesture);
    }
    ui.end_row();
}

/// The via frames, each removable, and a button that adds the source viewer's frame.
fn via_ui(app: &mut EditorApp, ui: &mut egui::Ui, k: &KeyFrame) {
    let via = &k.segment.via;
    if via.is_empty() {
        ui.weak("Passes no chosen frame: pick one in the source viewer, or double-click one in the strip below.");
    }
    let mut remove = None;
    for (i, &n) in via.iter().enumerate() {
        ui.horizontal(|ui| {
            ui.label(format!("via frame {}: source frame {}", i + 1, number_label(n)));
            if ui.small_button("Remove").on_hover_text("the path no longer passes this frame").clicked() {
                remove = Some(i);
            }
        });
    }
    if let Some(i) = remove {
        let mut c = k.segment.clone();
        c.via.remove(i);
        push_choice(app, k, c);
    }
    let scrub = app.ui.scrub;
    let full = via.len() >= MAX_VIA;
    let why = if full { format!("a segment passes at most {MAX_VIA} frames") } else { "the path passes it, in this order".into() };
    ui.horizontal(|ui| {
        let r = ui.add_enabled(!full, egui::Button::new(format!("Pass frame {}", number_label(scrub))));
        if r.on_hover_text(format!("the source viewer's frame: {why}")).on_disabled_hover_text(why).clicked() {
            add_via(app, k, scrub);
        }
        if !via.is_empty() && ui.button("Clear via").on_hover_text("the path chooses every frame it passes").clicked() {
            push_choice(app, k, SegmentChoice { via: Vec::new(), ..k.segment.clone() });
        }
    });
}

/// Adds source frame `n` to the segment's via frames (a frame passed already is said so).
fn add_via(app: &mut EditorApp, k: &KeyFrame, n: u32) {
    if k.segment.via.contains(&n) {
        app.ui.tell(format!("the segment passes frame {} already", number_label(n)));
        return;
    }
    let mut c = k.segment.clone();
    c.via.push(n);
    push_choice(app, k, c);
}

/// What draws the segment and why, and a strip of the source frames its path passes: a click
/// scrubs the source viewer there, a double-click makes the path pass it.
fn route_ui(app: &mut EditorApp, ui: &mut egui::Ui, k: &KeyFrame) {
    let spec = crate::project::segments::segment_specs(&app.doc).into_iter().find(|s| s.start_time == k.time);
    let route = spec.and_then(|s| app.ui.segments.get(&s.key)).and_then(|f| f.route.clone());
    let Some(route) = route else {
        let status = spec.and_then(|s| app.ui.status.get(&s.key));
        match status {
            Some(super::state::SegmentStatus::Waiting(why)) => ui.weak(format!("Waits: {why}.")),
            Some(super::state::SegmentStatus::Failed(why)) => ui.weak(format!("Failed: {why}.")),
            _ => ui.weak("Being computed…"),
        };
        return;
    };
    ui.label(format!("Drawn on the {} path", route.kind)).on_hover_text("change it with Its path above, or the project's Path");
    ui.weak(route.reason.describe());
    if let Some(why) = spec.and_then(|s| app.ui.segments.get(&s.key)).and_then(|f| f.view_refused.clone()) {
        ui.weak(format!("Shown at the model's size: {why}; an export at another size refuses it too.")).on_hover_text(
            "choose the default warp, the generator's frames or detail transfer onto either, on a straight or footage path, to see it at the viewer's size",
        );
    }
    if route.passes.is_empty() {
        return;
    }
    ui.label(format!("Passes {} source frames:", route.passes.len()));
    let ctx = ui.ctx().clone();
    egui::ScrollArea::horizontal().id_salt("passes").max_height(60.0).show(ui, |ui| {
        ui.horizontal(|ui| {
            for &number in &route.passes {
                let Some(t) = super::textures::source_frame_texture(&mut app.ui, &ctx, number) else { continue };
                let image = egui::Image::new((t.id(), egui::vec2(48.0, 48.0))).sense(egui::Sense::click());
                let chosen = k.segment.via.contains(&number);
                let r = ui.add(image);
                if chosen {
                    ui.painter().rect_stroke(r.rect, 2.0, egui::Stroke::new(2.0, ui.visuals().selection.bg_fill), egui::StrokeKind::Inside);
                }
                let what = if chosen { "a via frame" } else { "double-click: the path passes it" };
                let r = r.on_hover_text(format!("source frame {} ({what})", number_label(number)));
                if r.double_clicked() {
                    add_via(app, k, number);
                } else if r.clicked() {
                    app.ui.scrub = number;
                }
            }
        });
    });
}
