//! The timeline: output frames left to right, the animation track with one handle per
//! keyframe (its source frame as a thumbnail), segment bars coloured by their state, and the
//! playhead. Click or drag the background to move the playhead; drag a key to retime it.

use super::state::{KeyDrag, SegmentStatus};
use super::textures::source_frame_texture;
use super::EditorApp;
use crate::project::{segment_specs, Command, KeyFrame};

/// Where frames sit on screen.
struct Ruler {
    left: f32,
    px_per_frame: f32,
    last: u32,
}

impl Ruler {
    fn screen_from_frame(&self, f: u32) -> f32 {
        self.left + f as f32 * self.px_per_frame
    }

    fn frame_from_screen(&self, x: f32) -> u32 {
        (((x - self.left) / self.px_per_frame).round().max(0.0) as u32).min(self.last)
    }
}

pub fn timeline_panel_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    egui::Panel::bottom("timeline").resizable(false).exact_size(150.0).show(ui, |ui| timeline_ui(app, ui));
}

fn timeline_ui(app: &mut EditorApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        ui.strong("Timeline");
        use super::wording::{count, fps};
        ui.label(format!(
            "{}, {} at {} fps",
            count(app.doc.keys.len(), "keyframe"),
            count(app.doc.frame_count() as usize, "frame"),
            fps(app.doc.fps)
        ));
    });
    let (rect, bg) = ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
    let span = view_span(ui, app);
    // Margins of half a thumbnail, so the first and last keys' pictures stay inside.
    let ruler = Ruler { left: rect.left() + 32.0, px_per_frame: (rect.width() - 64.0) / span as f32, last: span - 1 };
    let track_y = rect.top() + 92.0;
    paint_ticks(ui, &painter, rect, &ruler, app.doc.fps);
    paint_segments(app, &painter, &ruler, track_y);
    segment_labels_ui(app, ui, &ruler, track_y);
    // The playhead follows clicks and drags on the background.
    if bg.clicked() || bg.dragged() {
        if let Some(p) = bg.interact_pointer_pos() {
            app.ui.playhead = ruler.frame_from_screen(p.x);
            app.ui.playback = super::state::Playback::Stopped;
        }
    }
    // Keys on top of the background.
    let keys = app.doc.keys.clone();
    for k in &keys {
        key_ui(app, ui, &painter, &ruler, track_y, k);
    }
    let x = ruler.screen_from_frame(app.ui.playhead);
    painter.line_segment(
        [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
        egui::Stroke::new(2.0, egui::Color32::from_rgb(230, 70, 70)),
    );
}

/// What the timeline shows: `span` frames, fitted to an animation of `frames` frames; a key
/// drag under way (or just let go) while `after_drag`.
#[derive(Debug, Clone, Copy)]
struct View {
    span: u32,
    frames: u32,
    after_drag: bool,
}

/// How many frames the timeline shows: the animation's and twelve more, 48 at least, fitted
/// again when its length changes — except by the key drag just let go, while the animation
/// still fits: the view stays as it was during the drag, so the key stays under the pointer
/// instead of the whole timeline re-zooming on release.
fn view_span(ui: &egui::Ui, app: &EditorApp) -> u32 {
    let id = ui.scope_id().with("view");
    let frames = app.doc.frame_count();
    let fitted = (frames + 12).max(48);
    let view = match ui.data(|d| d.get_temp::<View>(id)) {
        None => View { span: fitted, frames, after_drag: false },
        Some(v) if app.ui.drag.is_some() => View { span: v.span.max(frames), frames, after_drag: true },
        Some(v) => {
            let kept = v.frames == frames || (v.after_drag && frames <= v.span);
            View { span: if kept { v.span } else { fitted }, frames, after_drag: false }
        }
    };
    ui.data_mut(|d| d.insert_temp(id, view));
    view.span
}

/// Ticks every second of animation (every few seconds when they would crowd), labelled.
fn paint_ticks(ui: &egui::Ui, painter: &egui::Painter, rect: egui::Rect, ruler: &Ruler, fps: f32) {
    let second = fps.round().max(1.0) as u32;
    let every = second * ((48.0 / (second as f32 * ruler.px_per_frame)).ceil().max(1.0) as u32);
    for f in (0..=ruler.last).step_by(every as usize) {
        let x = ruler.screen_from_frame(f);
        painter.line_segment(
            [egui::pos2(x, rect.bottom() - 14.0), egui::pos2(x, rect.bottom() - 4.0)],
            ui.visuals().widgets.noninteractive.fg_stroke,
        );
        painter.text(
            egui::pos2(x + 2.0, rect.bottom() - 14.0),
            egui::Align2::LEFT_BOTTOM,
            f.to_string(),
            egui::FontId::monospace(10.0),
            ui.visuals().weak_text_color(),
        );
    }
}

/// One bar per segment along the track, coloured by its state.
fn paint_segments(app: &EditorApp, painter: &egui::Painter, ruler: &Ruler, track_y: f32) {
    for s in segment_specs(&app.doc) {
        let color = match app.ui.status.get(&s.key) {
            Some(SegmentStatus::Ready) => egui::Color32::from_rgb(70, 150, 90),
            Some(SegmentStatus::Failed(_)) => egui::Color32::from_rgb(180, 60, 60),
            Some(SegmentStatus::Waiting(_)) => egui::Color32::from_rgb(200, 150, 60),
            _ => egui::Color32::from_gray(110),
        };
        let a = egui::pos2(ruler.screen_from_frame(s.start_time), track_y - 3.0);
        let b = egui::pos2(ruler.screen_from_frame(s.end_time()), track_y + 3.0);
        painter.rect_filled(egui::Rect::from_two_pos(a, b), 2.0, color);
    }
}

/// Under each segment whose path, method or via frames are its own, what they are (the
/// project's settings elsewhere).
fn segment_labels_ui(app: &EditorApp, ui: &mut egui::Ui, ruler: &Ruler, track_y: f32) {
    for w in app.doc.keys.windows(2) {
        let Some(text) = super::segment_panel::override_label(&w[0].segment) else { continue };
        let (a, b) = (ruler.screen_from_frame(w[0].time) + 10.0, ruler.screen_from_frame(w[1].time) - 10.0);
        if b - a < 12.0 {
            continue;
        }
        let rect = egui::Rect::from_min_max(egui::pos2(a, track_y + 6.0), egui::pos2(b, track_y + 22.0));
        let label = egui::Label::new(egui::RichText::new(text.clone()).small().color(egui::Color32::from_rgb(120, 190, 240))).truncate();
        ui.put(rect, label).on_hover_text(format!("this segment's own choices: {text} (the inspector changes them)"));
    }
}

/// Key `k`'s handle and thumbnail: drag to retime, click to select and show it.
fn key_ui(app: &mut EditorApp, ui: &egui::Ui, painter: &egui::Painter, ruler: &Ruler, track_y: f32, k: &KeyFrame) {
    let shown = app.ui.drag.filter(|d| d.id == k.id).map_or(k.time, |d| d.time);
    let x = ruler.screen_from_frame(shown);
    let handle = egui::Rect::from_center_size(egui::pos2(x, track_y), egui::vec2(14.0, 14.0));
    let thumb = egui::Rect::from_center_size(egui::pos2(x, track_y - 44.0), egui::vec2(56.0, 56.0));
    let area = handle.union(thumb);
    let id = ui.scope_id().with(("key", k.id));
    let r = ui.interact(area, id, egui::Sense::click_and_drag());
    let posed = if k.is_posed() { ", posed" } else { "" };
    let label = format!("Keyframe at frame {} (source frame {}{posed})", k.time, crate::video::number_label(k.source_frame));
    r.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, &label));
    if r.drag_started() {
        app.ui.drag = Some(KeyDrag { id: k.id, time: k.time });
    }
    if r.dragged() {
        if let Some(p) = r.interact_pointer_pos() {
            app.ui.drag = Some(KeyDrag { id: k.id, time: ruler.frame_from_screen(p.x) });
        }
    }
    if r.drag_stopped() {
        if let Some(d) = app.ui.drag.take() {
            if d.time != k.time {
                app.push(Command::MoveKey { id: k.id, time: d.time });
                app.ui.playhead = d.time;
            }
        }
        app.ui.selected = Some(k.id);
    }
    if r.clicked() {
        app.ui.selected = Some(k.id);
        app.ui.playhead = k.time;
        app.ui.scrub = k.source_frame;
    }
    let selected = app.ui.selected == Some(k.id);
    if let Some(t) = source_frame_texture(&mut app.ui, ui.ctx(), k.source_frame) {
        painter.image(t.id(), thumb, egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)), egui::Color32::WHITE);
    }
    let stroke = if selected {
        egui::Stroke::new(2.5, ui.visuals().selection.bg_fill)
    } else {
        egui::Stroke::new(1.0, egui::Color32::from_gray(160))
    };
    painter.rect_stroke(thumb, 2.0, stroke, egui::StrokeKind::Outside);
    let c = handle.center();
    let d = 7.0;
    let diamond = vec![c + egui::vec2(0.0, -d), c + egui::vec2(d, 0.0), c + egui::vec2(0.0, d), c + egui::vec2(-d, 0.0)];
    let fill = if selected { ui.visuals().selection.bg_fill } else { egui::Color32::from_rgb(230, 190, 60) };
    painter.add(egui::Shape::convex_polygon(diamond, fill, egui::Stroke::new(1.0, egui::Color32::BLACK)));
    r.on_hover_text(format!("{label}\ndrag to retime, click to select"));
}
