//! Worker events → UI state.

use super::state::{Fix, Loaded, SegmentFrames, SegmentStatus, TakeProbe, UiState};
use super::EditorApp;
use crate::worker::{Event, JobError, LoadError, Task};

/// Applies every event that has arrived.
pub fn drain(app: &mut EditorApp, ctx: &egui::Context) {
    while let Ok(event) = app.worker.events.try_recv() {
        handle(app, ctx, event);
    }
}

fn handle(app: &mut EditorApp, ctx: &egui::Context, event: Event) {
    // Pictures drawn before the project was closed (another opens, a new video starts one) are
    // of no project on screen: the worker draws none between its close and the next load.
    let drawn = matches!(event, Event::Segment { .. } | Event::RenderFailed { .. } | Event::Posed { .. } | Event::ViewKeys { .. });
    if drawn && app.ui.loaded.is_none() {
        app.ui.finish(Task::Render);
        return;
    }
    match event {
        Event::Progress { task, done, total, message } => app.ui.progress(task, done, total, message),
        e @ (Event::Opened { .. } | Event::OpenFailed(_)) => opened(app, e),
        e @ (Event::Segment { .. } | Event::RenderFailed { .. } | Event::Reblended { .. } | Event::ViewRefused { .. }) => {
            segments(&mut app.ui, ctx, e);
        }
        e @ (Event::Posed { .. } | Event::PoseFailed { .. }) => poses(app, e),
        e @ (Event::Exported { .. } | Event::ExportFailed(_) | Event::Probed { .. } | Event::ProbeFailed { .. }) => {
            probe_and_export(&mut app.ui, e);
        }
        e @ (Event::TrainLoss { .. } | Event::TrainFinished { .. } | Event::TrainFailed(_) | Event::Cancelled(_)) => training(app, e),
        Event::FileDone { path, done } => super::files::file_done(app, path, done),
        Event::FileFailed { path, task, error } => super::files::file_failed(app, &path, task, &error),
        Event::ViewKeys { size, keys } => {
            // Frames of another size belong to a viewer size no longer asked for.
            if app.ui.view_keys.as_ref().is_none_or(|(s, _)| *s != size) {
                app.ui.view_keys = Some((size, std::collections::HashMap::new()));
            }
            if let Some((_, shown)) = app.ui.view_keys.as_mut() {
                shown.extend(keys.iter().map(|(n, img)| (*n, (img.clone(), None))));
            }
        }
        Event::Backend { gpu, info } => {
            app.ui.backend = if gpu { format!("GPU: {info}") } else { "CPU".into() };
        }
    }
}

/// The model and clip loaded, or why not.
fn opened(app: &mut EditorApp, event: Event) {
    let ui = &mut app.ui;
    match event {
        // A training run of a project no longer open (a new video started another) is no news.
        Event::Opened { from_checkpoint: true, .. } if ui.train.out.is_none() => {}
        Event::Opened { model, clip, from_checkpoint, unprotected } => {
            ui.finish(Task::Open);
            let loaded = Loaded { model: model.clone(), clip, from_checkpoint, unprotected };
            // The scrub stays on a frame the clip has: the first key's (or the nearest), else the first.
            if loaded.clip.kept_for_number(ui.scrub).is_none() {
                ui.scrub = loaded.frame_at(app.doc.keys.first().map_or(0, |k| loaded.position(k.source_frame)));
            }
            ui.loaded = Some(loaded);
            ui.clear_segments();
            ui.source_textures.clear();
            app.sent = None;
            if from_checkpoint && model.is_some() {
                ui.train.checkpoints += 1;
            } else if from_checkpoint {
                // A new video's clip, decoded by the training run: its model is not missing, it is
                // being trained.
                if ui.notice.as_ref().is_some_and(|n| n.fix == Some(Fix::LocateModel)) {
                    ui.notice = None;
                }
            } else if unprotected {
                let path = app.doc.resolve(app.doc_path.as_deref(), &app.doc.model);
                ui.tell(format!("{}: {}", path.display(), crate::model::Protection::Unprotected.advice(&path)));
            } else if ui.notice.as_ref().is_some_and(|n| n.fix.is_some()) {
                ui.notice = None;
            }
        }
        Event::OpenFailed(e) => {
            ui.finish(Task::Open);
            let fix = match e {
                LoadError::ModelMissing(_) | LoadError::Model(_) => Some(Fix::LocateModel),
                LoadError::SourceMissing(_) | LoadError::Source(_) | LoadError::WrongClip(_) => Some(Fix::LocateSource),
                LoadError::Cancelled => None,
            };
            ui.error(e.to_string(), fix);
        }
        _ => {}
    }
}

/// In-betweens computed, failed or re-blended.
fn segments(ui: &mut UiState, ctx: &egui::Context, event: Event) {
    match event {
        Event::Segment { key, frames, lambda, gpu_views, route, travel } => {
            ui.finish(Task::Render);
            let n = frames.len();
            // The same GPU textures come back after a re-blend: register them once.
            if !gpu_views.is_empty() && ui.native.get(&key).is_none_or(|ids| ids.len() != gpu_views.len()) {
                ui.native_pending.push((key, gpu_views));
            }
            let view_refused = ui.segments.get(&key).and_then(|s| s.view_refused.clone());
            ui.segments.insert(key, SegmentFrames { frames, textures: vec![None; n], lambda, route, view_refused, travel });
            ui.status.insert(key, SegmentStatus::Ready);
        }
        Event::RenderFailed { key, error } => {
            ui.finish(Task::Render);
            // What waits for a training model is said on the viewer and the status bar, and is
            // no error.
            if matches!(error, JobError::Untrained(_) | JobError::UntrainedPath { .. }) {
                ui.status.insert(key, SegmentStatus::Waiting(error.to_string()));
            } else {
                ui.status.insert(key, SegmentStatus::Failed(error.to_string()));
                ui.error(format!("in-betweens failed: {error}"), None);
            }
        }
        Event::ViewRefused { key, why } => {
            if let Some(seg) = ui.segments.get_mut(&key) {
                seg.view_refused = Some(why);
            }
        }
        Event::Reblended { key, index, frame, lambda } => {
            if let Some(seg) = ui.segments.get_mut(&key) {
                let tex = super::textures::upload(ctx, "reblend", &frame);
                if let Some(slot) = seg.textures.get_mut(index) {
                    *slot = Some(tex);
                }
                let mut frames = seg.frames.as_ref().clone();
                if let Some(f) = frames.get_mut(index) {
                    *f = frame;
                }
                seg.frames = std::sync::Arc::new(frames);
            }
            if let Some((l, at)) = ui.timings.lambda_changed_at {
                if l == lambda {
                    ui.timings.lambda_ms.push(at.elapsed().as_secs_f64() * 1e3);
                    ui.timings.lambda_changed_at = None;
                }
            }
        }
        _ => {}
    }
}

/// A posed key solved, or why not (the pose goes back to its last good handles).
fn poses(app: &mut EditorApp, event: Event) {
    let ui = &mut app.ui;
    match event {
        Event::Posed { key, frame, error_px } => {
            ui.pose.failed.remove(&key);
            if let Some(k) = app.doc.keys.iter().find(|k| k.key_ref() == key) {
                ui.pose.good.insert(k.id, k.pose.clone());
            }
            ui.pose.solved.insert(key, (frame, None, error_px));
        }
        Event::PoseFailed { key, error } => {
            ui.pose.failed.insert(key, error.to_string());
            // Bad handles change no key: the pose goes back to the last handles that solved.
            let back = app.doc.keys.iter().find(|k| k.key_ref() == key).and_then(|k| Some((k.id, ui.pose.good.get(&k.id)?.clone())));
            ui.error(format!("The pose could not be solved: {error}"), None);
            if let Some((id, handles)) = back {
                let gesture = ui.pose.gesture;
                app.command_in(&crate::project::Command::SetPose { id, handles, gesture }, gesture);
            }
        }
        _ => {}
    }
}

/// An export's end, a video's probe.
fn probe_and_export(ui: &mut UiState, event: Event) {
    match event {
        Event::Exported { files } => {
            ui.finish(Task::Export);
            ui.tell(format!(
                "exported {} files to {}",
                files.len(),
                files.first().and_then(|f| f.parent()).map_or(String::new(), |p| p.display().to_string())
            ));
            ui.last_export = files;
        }
        Event::ExportFailed(e) => {
            ui.finish(Task::Export);
            ui.error(format!("export failed: {e}"), None);
        }
        Event::Probed { path, first, width, height, frames, fps, truncation } => {
            if let super::state::Dialog::NewModel(nm) = &mut ui.dialog {
                if nm.video == path {
                    nm.first = Some(first);
                    nm.width = width;
                    nm.height = height;
                    nm.frames = frames;
                    nm.truncation = truncation;
                    nm.fps = fps;
                    nm.size = width.min(height);
                    nm.x = (width - nm.size) / 2;
                    nm.y = (height - nm.size) / 2;
                    (nm.w, nm.h) = (width, height);
                }
                for take in nm.takes.iter_mut().filter(|t| t.path == path && t.probe == TakeProbe::Probing) {
                    take.probe = TakeProbe::Probed { width, height, frames, truncation };
                }
            }
        }
        Event::ProbeFailed { path, error } => {
            if let super::state::Dialog::NewModel(nm) = &mut ui.dialog {
                if nm.video == path {
                    nm.error = Some(error.to_string());
                }
                for take in nm.takes.iter_mut().filter(|t| t.path == path && t.probe == TakeProbe::Probing) {
                    take.probe = TakeProbe::Failed(error.to_string());
                }
            }
        }
        _ => {}
    }
}

/// Training's losses and end, and cancels.
fn training(app: &mut EditorApp, event: Event) {
    let ui = &mut app.ui;
    // A run of a project no longer open (a new video started another) is no news.
    let of_training =
        matches!(event, Event::TrainLoss { .. } | Event::TrainFinished { .. } | Event::TrainFailed(_) | Event::Cancelled(Task::Train));
    if of_training && ui.train.out.is_none() {
        return;
    }
    match event {
        Event::TrainLoss { generator, step, total, loss } => {
            let t = &mut ui.train;
            t.running = true;
            t.step = step;
            t.total = total;
            t.generator = generator;
            let series = if generator { &mut t.generator_loss } else { &mut t.manifold_loss };
            series.push([step as f64, f64::from(loss)]);
        }
        // The worker has swapped the final model in already: nothing is loaded again.
        Event::TrainFinished { model } => {
            ui.finish(Task::Train);
            ui.train.running = false;
            ui.tell(format!("training finished: {}", model.display()));
        }
        Event::TrainFailed(e) => {
            ui.finish(Task::Train);
            ui.train.running = false;
            no_model_coming(ui);
            ui.error(format!("training failed: {e}"), None);
        }
        Event::Cancelled(task) => {
            ui.finish(task);
            if task == Task::Train {
                ui.train.running = false;
                no_model_coming(ui);
                ui.tell("training cancelled; the checkpoint is kept: train again to resume");
            } else {
                ui.tell("cancelled");
            }
        }
        _ => {}
    }
}

/// Training stopped before its first checkpoint: what waited for the model says it needs one.
fn no_model_coming(ui: &mut UiState) {
    if ui.loaded.as_ref().is_some_and(|l| l.model.is_none()) {
        for status in ui.status.values_mut() {
            if let SegmentStatus::Waiting(_) = status {
                *status = SegmentStatus::Waiting(NO_MODEL.into());
            }
        }
    }
}

/// What a segment that needs a model says once training stopped without one.
const NO_MODEL: &str = "needs a trained model: training stopped before its first checkpoint; train again (it resumes from the checkpoint), or choose the linear path";
