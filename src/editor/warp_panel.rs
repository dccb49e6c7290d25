//! The inspector's warp rows: the motion, that motion's own controls only (the flow motion's key
//! flow, footage tangents and fallback; the manifold's refinement), the sampling and the blend.
//! They edit a copy of the options, which the inspector hands to one command.

use crate::inbetween::warp::{FlowMotion, KeyFlow, ManifoldMotion, Motion, MotionKind, Sampling, WarpOptions};

/// Why a warp control is greyed out.
const NOT_WARPED: &str = "only the warp method and detail transfer on the warp warp the keys";

/// Three grid rows for `warp` (Warp, the motion's own row, Blend), greyed out unless `enabled`.
pub fn warp_rows_ui(ui: &mut egui::Ui, warp: &mut WarpOptions, enabled: bool) {
    ui.label("Warp");
    ui.add_enabled_ui(enabled, |ui| {
        let mut kind = warp.motion.kind();
        choice(ui, "motion", &mut kind, &MotionKind::ALL, MotionKind::label).on_hover_text(
            "Where the motion comes from: optical flow between the keys bent by the manifold (robust, fast), \
             or the manifold's own field (the paper's warp)",
        );
        // Another motion starts from its own defaults.
        if kind != warp.motion.kind() {
            warp.motion = Motion::of(kind);
        }
        choice(ui, "sampling", &mut warp.sampling, &Sampling::ALL, Sampling::label)
            .on_hover_text("How the keys are resampled: bicubic and B-spline keep more of their fine detail (on the CPU)");
    })
    .response
    .on_disabled_hover_text(NOT_WARPED);
    ui.end_row();
    match &mut warp.motion {
        Motion::Flow(m) => flow_row_ui(ui, m, enabled),
        Motion::Manifold(m) => manifold_row_ui(ui, m, enabled),
    }
    ui.end_row();
    ui.label("Blend");
    ui.add_enabled_ui(enabled, |ui| {
        ui.checkbox(&mut warp.keep_texture, "keep texture").on_hover_text(
            "Blend the two keys so that skin, hair and grain keep their contrast mid-way instead of fading (slightly less exact)",
        );
        if let Motion::Flow(m) = &mut warp.motion {
            ui.checkbox(&mut m.fallback, "fallback").on_hover_text(
                "Where the flow between the keys does not explain how they differ, dissolve instead of moving things along it",
            );
        }
    })
    .response
    .on_disabled_hover_text("only the warp method and detail transfer on the warp blend warped keys");
    ui.end_row();
}

/// The flow motion's row: how the flow between the keys is computed, and the footage tangents.
fn flow_row_ui(ui: &mut egui::Ui, m: &mut FlowMotion, enabled: bool) {
    ui.label("Key flow");
    ui.add_enabled_ui(enabled, |ui| {
        choice(ui, "key flow", &mut m.key_flow, &KeyFlow::ALL, KeyFlow::label).on_hover_text(
            "How the flow between the keys is computed: fast (at half resolution, as accurate on held-out gaps) \
             or fine (full resolution, four times the time)",
        );
        ui.checkbox(&mut m.tangents, "follow footage").on_hover_text(
            "Keys from one stretch of the clip are left and reached the way the footage moves there, on a curve, \
             instead of on the straight line between them (segments up to 32 frames fully, fading out by 64)",
        );
    })
    .response
    .on_disabled_hover_text(NOT_WARPED);
}

/// The manifold motion's row: whether a flow between the warped keys refines it, and how that
/// flow is computed.
fn manifold_row_ui(ui: &mut egui::Ui, m: &mut ManifoldMotion, enabled: bool) {
    ui.label("Refine");
    ui.add_enabled_ui(enabled, |ui| {
        let mut on = m.refine.is_some();
        ui.checkbox(&mut on, "by flow")
            .on_hover_text("Optical flow corrects what the learned field misses: right on fast moves (slower to compute)");
        let mut flow = m.refine.or(ManifoldMotion::default().refine).unwrap_or_default();
        ui.add_enabled_ui(on, |ui| {
            choice(ui, "refine flow", &mut flow, &KeyFlow::ALL, KeyFlow::label)
                .on_hover_text("How the flow between the warped keys is computed: fast (at half resolution) or fine (full resolution)")
        })
        .response
        .on_disabled_hover_text("unrefined: the paper's warp computes no flow");
        m.refine = on.then_some(flow);
    })
    .response
    .on_disabled_hover_text(NOT_WARPED);
}

/// A combo box over the values `all`, each shown by `label`, that sets `value`.
fn choice<T: Copy + PartialEq>(ui: &mut egui::Ui, id: &str, value: &mut T, all: &[T], label: fn(T) -> &'static str) -> egui::Response {
    egui::ComboBox::from_id_salt(id)
        .selected_text(label(*value))
        .show_ui(ui, |ui| {
            for &m in all {
                ui.selectable_value(value, m, label(m));
            }
        })
        .response
}
