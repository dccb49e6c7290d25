//! Uploading the worker's images as egui textures, lazily and once each.

use super::state::UiState;
use crate::pixels::Rgba;

/// Uploads one image.
pub fn upload(ctx: &egui::Context, name: &str, img: &Rgba) -> egui::TextureHandle {
    let color = egui::ColorImage::from_rgba_unmultiplied([img.width, img.height], &img.pixels);
    ctx.load_texture(name, color, egui::TextureOptions::LINEAR)
}

/// Most source frames kept uploaded at once.
const SOURCE_LIMIT: usize = 600;

/// The texture of training frame `kept` (uploaded on first use).
pub fn source_texture(ui: &mut UiState, ctx: &egui::Context, kept: usize) -> Option<egui::TextureHandle> {
    let loaded = ui.loaded.as_ref()?;
    if kept >= loaded.clip.len() {
        return None;
    }
    if let Some(t) = ui.source_textures.get(&kept) {
        return Some(t.clone());
    }
    let res = loaded.clip.res as usize;
    let img = Rgba::from_rgb(loaded.clip.frame(kept), res, res);
    if ui.source_textures.len() >= SOURCE_LIMIT {
        ui.source_textures.clear();
    }
    let t = upload(ctx, "source", &img);
    ui.source_textures.insert(kept, t.clone());
    Some(t)
}

/// The texture of source frame number `number`.
pub fn source_frame_texture(ui: &mut UiState, ctx: &egui::Context, number: u32) -> Option<egui::TextureHandle> {
    let kept = ui.loaded.as_ref()?.clip.kept_for_number(number)?;
    source_texture(ui, ctx, kept)
}

/// A texture on screen: one egui manages (kept alive by the handle) or one registered from the
/// GPU blend (kept alive by the worker's blend frame).
#[derive(Clone)]
pub enum Shown {
    Managed(egui::TextureHandle),
    Native(egui::TextureId),
}

impl Shown {
    pub fn id(&self) -> egui::TextureId {
        match self {
            Self::Managed(t) => t.id(),
            Self::Native(id) => *id,
        }
    }
}

/// What the output shows at `time`: a key's source frame (the first or last key's, held, before
/// or after them), a computed in-between (the GPU's own texture when it was blended there), or
/// `None` while it is being computed.
pub fn output_texture(app: &mut super::EditorApp, ctx: &egui::Context, time: u32) -> Option<Shown> {
    if let Some(k) = app.doc.key_at(time).or_else(|| app.doc.held_key(time).map(|(k, _)| k)) {
        let (r, frame) = (k.key_ref(), k.source_frame);
        if r.pose == 0 {
            // At the viewer's size where the worker has cut it from the source, as the
            // in-betweens around it are.
            let view = app.ui.view;
            if let Some((img, tex)) = app.ui.view_keys.as_mut().filter(|(s, _)| Some(*s) == view).and_then(|(_, m)| m.get_mut(&frame)) {
                return Some(Shown::Managed(tex.get_or_insert_with(|| upload(ctx, "view key", img)).clone()));
            }
            return source_frame_texture(&mut app.ui, ctx, frame).map(Shown::Managed);
        }
        // A posed key: its solved frame (none while it is being solved).
        let (img, tex, _) = app.ui.pose.solved.get_mut(&r)?;
        return Some(Shown::Managed(tex.get_or_insert_with(|| upload(ctx, "pose", img)).clone()));
    }
    let spec = crate::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(time))?;
    let i = (time - spec.start_time - 1) as usize;
    let seg = app.ui.segments.get_mut(&spec.key)?;
    if let Some(id) = app.ui.native.get(&spec.key).and_then(|ids| ids.get(i)) {
        return Some(Shown::Native(*id));
    }
    if seg.textures.get(i)?.is_none() {
        let t = upload(ctx, "inbetween", seg.frames.get(i)?);
        seg.textures[i] = Some(t);
    }
    seg.textures[i].clone().map(Shown::Managed)
}
