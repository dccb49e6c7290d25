//! Uploading the worker's images as egui textures, lazily and once each.

use super::state::UiState;
use crate::worker::Rgba;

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
    let kept = ui.loaded.as_ref()?.model.meta.kept_for_number(number)?;
    source_texture(ui, ctx, kept)
}

/// What the output shows at `time`: a key's source frame, a computed in-between, or `None`
/// while it is being computed.
pub fn output_texture(app: &mut super::EditorApp, ctx: &egui::Context, time: u32) -> Option<egui::TextureHandle> {
    if let Some(k) = app.doc.key_at(time).copied() {
        return source_frame_texture(&mut app.ui, ctx, k.source_frame);
    }
    let spec = crate::project::segment_specs(&app.doc).into_iter().find(|s| s.contains(time))?;
    let seg = app.ui.segments.get_mut(&spec.key)?;
    let i = (time - spec.start_time - 1) as usize;
    if seg.textures.get(i)?.is_none() {
        let t = upload(ctx, "inbetween", seg.frames.get(i)?);
        seg.textures[i] = Some(t);
    }
    seg.textures[i].clone()
}
