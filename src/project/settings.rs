//! The synthesis settings' versions. A project stores its [`Synthesis`] explicitly, every field,
//! under [`SETTINGS_VERSION`], so that a change of a default in code never changes what a saved
//! project renders; [`migrate`] reads the layouts of older versions into the current one, each
//! missing or renamed field set to what the build that wrote the file did (Blender's
//! `versioning_*.cc` in miniature).
//!
//! Versions:
//! - 0 (no `settings_version` in the file): flat warp options, written with serde defaults,
//!   so a file holds the fields that existed when it was written. A field the file lacks was
//!   added after it was written: it takes the behaviour before that field existed, not
//!   today's default. The removed options `trusted`, `pixel_trust` and `visibility` (off by
//!   default, measured worse) and the flow motion's early `bend` switch are dropped.
//! - 1: the motion an enum carrying its own options; detail's trust fallback and dissolve and
//!   the paths through the training frames were not stored: they were what every build since
//!   the first project file did ([`BEFORE_V2_PATHS`], trust on and a dissolve over 4 frames
//!   since commit 0ec34f6, none before).
//! - 2: [`Synthesis`] as it is, with those stored.

use serde::Deserialize;

use super::Synthesis;
use crate::inbetween::warp::{FlowMotion, KeyFlow, ManifoldMotion, Motion, Sampling, WarpOptions};
use crate::inbetween::{Align, Method, Structure};
use crate::path::{HopCost, ManifoldOptions, Pace, PathKind};

/// The layout of the synthesis settings this build writes.
pub const SETTINGS_VERSION: u32 = 2;

/// The paths through the training frames of every build before settings version 2 (since the
/// first project file, commit 61dfcb4: 8 neighbours, smoothing 1, squared hops; the footage
/// path's even pace since it exists). Frozen here, not read from today's defaults.
pub const BEFORE_V2_PATHS: ManifoldOptions = ManifoldOptions { neighbours: 8, smooth: 1.0, cost: HopCost::Squared, pace: Pace::Even };

/// Detail transfer's trust fallback and dissolve (frames) in builds since commit 0ec34f6 and
/// before settings version 2.
const BEFORE_V2_DETAIL: (bool, usize) = (true, 4);

/// Detail transfer before commit 0ec34f6 (the files without a `structure`): no trust fallback,
/// the chosen candidate switched at once.
const BEFORE_0EC34F6_DETAIL: (bool, usize) = (false, 1);

/// Why stored synthesis settings cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    #[error("synthesis settings of version {0}; this CHAD Studio reads versions up to {SETTINGS_VERSION}: open it with a newer one")]
    Newer(u64),
    #[error("synthesis settings of version {version}: {source}")]
    Layout { version: u64, source: serde_json::Error },
}

/// The synthesis settings stored in the layout of settings `version`, in the current layout.
///
/// # Errors
/// [`SettingsError::Newer`] for a version after [`SETTINGS_VERSION`]; [`SettingsError::Layout`]
/// where the settings do not have that version's layout (a field missing or of the wrong type).
pub fn migrate(stored: serde_json::Value, version: u64) -> Result<Synthesis, SettingsError> {
    let layout = |source| SettingsError::Layout { version, source };
    match version {
        0 => Ok(from_flat(Flat::deserialize(stored).map_err(layout)?)),
        1 => from_v1(stored).map_err(layout),
        2 => Synthesis::deserialize(stored).map_err(layout),
        newer => Err(SettingsError::Newer(newer)),
    }
}

/// Version 1 in the current layout: version 2's without detail's trust and dissolve and the
/// paths' settings, which take what its builds did.
fn from_v1(mut stored: serde_json::Value) -> Result<Synthesis, serde_json::Error> {
    let (trust, dissolve) = BEFORE_V2_DETAIL;
    let paths = serde_json::to_value(BEFORE_V2_PATHS)?;
    if let Some(fields) = stored.as_object_mut() {
        fields.insert("trust".into(), trust.into());
        fields.insert("dissolve".into(), dissolve.into());
        fields.insert("paths".into(), paths);
    }
    Synthesis::deserialize(stored)
}

/// Version 0's synthesis settings: the fields every build wrote, and what some did not.
#[derive(Deserialize)]
struct Flat {
    method: Method,
    /// Stored since the first project file (commit 61dfcb4); `auto`, today's default for new
    /// projects, did not exist before commit 0c526ae.
    path: PathKind,
    lambda: f32,
    alpha: f32,
    beta: f32,
    k: usize,
    align: Align,
    /// Since commit 0ec34f6.
    structure: Option<Structure>,
    /// Since commit 21b44cb.
    warp: Option<FlatWarp>,
}

/// Version 0's warp options, each with the commit that added it.
#[derive(Deserialize)]
struct FlatWarp {
    /// 21b44cb.
    refine: Option<bool>,
    /// 21b44cb; replaced by `sampling` in 0ec34f6.
    bicubic: Option<bool>,
    /// 0ec34f6.
    sampling: Option<Sampling>,
    /// 9e153fa.
    refiner: Option<bool>,
    /// ae335dd.
    keep_texture: Option<bool>,
    /// cff25a9.
    motion: Option<FlatMotion>,
    /// 1c76276.
    splat: Option<bool>,
    /// 9003698.
    fallback: Option<bool>,
    /// 29db0f6.
    key_flow: Option<KeyFlow>,
    /// 3d6084d.
    tangents: Option<bool>,
}

/// Version 0's motion: a name; its options were fields beside it.
#[derive(Deserialize)]
#[serde(rename_all = "kebab-case")]
enum FlatMotion {
    Flow,
    Manifold,
}

/// Version 0 in the current layout. A field the file lacks takes what builds before the field
/// did: the generator's frame as detail's structure, the paper's warp where there were no warp
/// options, the manifold's motion, no ρ, the plain blend, bilinear sampling unless `bicubic`,
/// the full-resolution flow, Super SloMo's intermediate flows, no fallback and no tangents.
fn from_flat(flat: Flat) -> Synthesis {
    let Flat { method, path, lambda, alpha, beta, k, align, structure, warp } = flat;
    let warp = warp.map_or(WarpOptions::PLAIN, |w| {
        // Before the key flow was a choice, every warp flow was the full-resolution default.
        let key_flow = w.key_flow.unwrap_or(KeyFlow::Fine);
        let motion = match w.motion.unwrap_or(FlatMotion::Manifold) {
            FlatMotion::Flow => Motion::Flow(FlowMotion {
                key_flow,
                splat: w.splat.unwrap_or(false),
                fallback: w.fallback.unwrap_or(false),
                tangents: w.tangents.unwrap_or(false),
            }),
            FlatMotion::Manifold => Motion::Manifold(ManifoldMotion { refine: w.refine.unwrap_or(false).then_some(key_flow) }),
        };
        let bicubic = if w.bicubic.unwrap_or(false) { Sampling::Bicubic } else { Sampling::Bilinear };
        WarpOptions {
            motion,
            sampling: w.sampling.unwrap_or(bicubic),
            keep_texture: w.keep_texture.unwrap_or(false),
            refiner: w.refiner.unwrap_or(false),
        }
    });
    let (trust, dissolve) = if structure.is_some() { BEFORE_V2_DETAIL } else { BEFORE_0EC34F6_DETAIL };
    let structure = structure.unwrap_or(Structure::Gan);
    Synthesis { method, path, lambda, alpha, beta, k, align, structure, warp, trust, dissolve, paths: BEFORE_V2_PATHS }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// Version 0's settings with `warp` (or none) beside the fields every build wrote, as the
    /// editor's defaults of the time: warp method, straight path, detail's λ 0.2, α = β = 1, k 4,
    /// manifold alignment.
    fn flat(structure: Option<&str>, warp: Option<serde_json::Value>) -> serde_json::Value {
        let mut s = json!({ "method": "warp", "path": "linear", "lambda": 0.2, "alpha": 1.0, "beta": 1.0, "k": 4, "align": "manifold" });
        if let Some(fields) = s.as_object_mut() {
            structure.map(|v| fields.insert("structure".into(), v.into()));
            warp.map(|w| fields.insert("warp".into(), w));
        }
        s
    }

    fn warp_of(stored: serde_json::Value) -> WarpOptions {
        migrate(stored, 0).map(|s| s.warp).unwrap_or_else(|e| panic!("{e}"))
    }

    fn manifold(refine: Option<KeyFlow>, sampling: Sampling, keep_texture: bool, refiner: bool) -> WarpOptions {
        WarpOptions { motion: Motion::Manifold(ManifoldMotion { refine }), sampling, keep_texture, refiner }
    }

    /// The first project files (61dfcb4): no structure, no warp options; detail went onto γ's
    /// frame and the warp was the paper's. Their path is stored and stays: `linear` does not
    /// become `auto`.
    #[test]
    fn v0_before_the_warp_options() {
        let s = migrate(flat(None, None), 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((s.structure, s.warp, s.path), (Structure::Gan, WarpOptions::PLAIN, PathKind::Linear));
        let manifold_path = flat(None, None).as_object().cloned().map(|mut f| {
            f.insert("path".into(), "manifold".into());
            serde_json::Value::Object(f)
        });
        let s = migrate(manifold_path.unwrap_or_default(), 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.path, PathKind::Manifold);
    }

    /// 21b44cb (refined by default) and ff2f1cc (bicubic by default): the manifold's motion,
    /// refined by the full-resolution flow; the removed `trusted` is dropped.
    #[test]
    fn v0_refine_trusted_bicubic() {
        let w = json!({ "refine": true, "trusted": false, "bicubic": false });
        assert_eq!(warp_of(flat(None, Some(w))), manifold(Some(KeyFlow::Fine), Sampling::Bilinear, false, false));
        let w = json!({ "refine": true, "trusted": true, "bicubic": true });
        assert_eq!(warp_of(flat(None, Some(w))), manifold(Some(KeyFlow::Fine), Sampling::Bicubic, false, false));
        let w = json!({ "refine": false, "trusted": false, "bicubic": true });
        assert_eq!(warp_of(flat(None, Some(w))), manifold(None, Sampling::Bicubic, false, false));
    }

    /// 0ec34f6 (sampling, visibility; B-spline by default; detail's structure stored) and
    /// cc954cd (pixel_trust).
    #[test]
    fn v0_sampling_visibility_pixel_trust() {
        let w = json!({ "refine": true, "trusted": false, "sampling": "bspline", "visibility": false });
        let s = migrate(flat(Some("warp"), Some(w)), 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((s.structure, s.warp), (Structure::Warp, manifold(Some(KeyFlow::Fine), Sampling::Bspline, false, false)));
        let w = json!({ "refine": true, "trusted": false, "sampling": "bicubic", "visibility": true, "pixel_trust": false });
        assert_eq!(warp_of(flat(Some("warp"), Some(w))), manifold(Some(KeyFlow::Fine), Sampling::Bicubic, false, false));
    }

    /// 9e153fa (the refiner ρ, used when the model has one) and ae335dd (keep texture).
    #[test]
    fn v0_refiner_keep_texture() {
        let mut w =
            json!({ "refine": true, "trusted": false, "sampling": "bspline", "visibility": false, "pixel_trust": false, "refiner": true });
        assert_eq!(warp_of(flat(Some("warp"), Some(w.clone()))), manifold(Some(KeyFlow::Fine), Sampling::Bspline, false, true));
        w["keep_texture"] = true.into();
        assert_eq!(warp_of(flat(Some("warp"), Some(w))), manifold(Some(KeyFlow::Fine), Sampling::Bspline, true, true));
    }

    /// The warp options of ae335dd's layout.
    fn before_motion() -> serde_json::Value {
        json!({ "refine": true, "trusted": false, "sampling": "bspline", "visibility": false, "pixel_trust": false, "refiner": true, "keep_texture": true })
    }

    /// `before_motion` with `fields` added.
    fn with(fields: serde_json::Value) -> serde_json::Value {
        let mut w = before_motion();
        if let (Some(w), serde_json::Value::Object(f)) = (w.as_object_mut(), fields) {
            w.extend(f);
        }
        flat(Some("warp"), Some(w))
    }

    fn flow(key_flow: KeyFlow, splat: bool, fallback: bool, tangents: bool) -> WarpOptions {
        let motion = Motion::Flow(FlowMotion { key_flow, splat, fallback, tangents });
        WarpOptions { motion, sampling: Sampling::Bspline, keep_texture: true, refiner: true }
    }

    /// cff25a9 (the motion, flow by default, with a `bend` switch, dropped in 1b7daea): the
    /// flow motion of the time, the full-resolution flow and Super SloMo's flows; a manifold
    /// motion keeps its refinement.
    #[test]
    fn v0_motion() {
        assert_eq!(warp_of(with(json!({ "motion": "flow", "bend": true }))), flow(KeyFlow::Fine, false, false, false));
        assert_eq!(warp_of(with(json!({ "motion": "flow" }))), flow(KeyFlow::Fine, false, false, false));
        let manifold_motion = warp_of(with(json!({ "motion": "manifold" })));
        assert_eq!(manifold_motion, manifold(Some(KeyFlow::Fine), Sampling::Bspline, true, true));
    }

    /// 1c76276 (splat) and 9003698 (fallback), both on by default.
    #[test]
    fn v0_splat_fallback() {
        assert_eq!(warp_of(with(json!({ "motion": "flow", "splat": true }))), flow(KeyFlow::Fine, true, false, false));
        let w = with(json!({ "motion": "flow", "splat": false, "fallback": true }));
        assert_eq!(warp_of(w), flow(KeyFlow::Fine, false, true, false));
    }

    /// 29db0f6 (the key flow, fast by default; it is the manifold's refining flow too) and
    /// 3d6084d (the footage's tangents, on by default: the layout of the last version-0 build,
    /// whose defaults are today's).
    #[test]
    fn v0_key_flow_tangents() {
        let w = with(json!({ "motion": "flow", "splat": true, "fallback": true, "key_flow": "fast" }));
        assert_eq!(warp_of(w), flow(KeyFlow::Fast, true, true, false));
        let w = with(json!({ "motion": "manifold", "splat": true, "fallback": true, "key_flow": "fast" }));
        assert_eq!(warp_of(w), manifold(Some(KeyFlow::Fast), Sampling::Bspline, true, true));
        let w = with(json!({ "motion": "flow", "splat": true, "fallback": true, "key_flow": "fast", "tangents": true }));
        assert_eq!(warp_of(w), WarpOptions::default());
        let w =
            with(json!({ "motion": "manifold", "refine": false, "splat": true, "fallback": true, "key_flow": "fine", "tangents": true }));
        assert_eq!(warp_of(w), manifold(None, Sampling::Bspline, true, true));
    }

    /// Settings other than today's defaults in every field version 2 added.
    fn unusual() -> Synthesis {
        let paths = ManifoldOptions { neighbours: 3, smooth: 0.25, cost: HopCost::Distance, pace: Pace::Filmed };
        Synthesis { trust: false, dissolve: 9, paths, ..Synthesis::default() }
    }

    /// Version 1 (commit 7e53d8f on): without detail's trust and dissolve and the paths'
    /// settings, which take what its builds did (the constants of the time, written out here),
    /// not today's defaults; the rest is read as it is.
    #[test]
    fn v1_takes_the_detail_and_path_settings_its_builds_had() {
        let mut v1 = serde_json::to_value(unusual()).unwrap_or_default();
        for field in ["trust", "dissolve", "paths"] {
            v1.as_object_mut().map(|f| f.remove(field));
        }
        let s = migrate(v1, 1).unwrap_or_else(|e| panic!("{e}"));
        let then = ManifoldOptions { neighbours: 8, smooth: 1.0, cost: HopCost::Squared, pace: Pace::Even };
        assert_eq!((s.trust, s.dissolve, s.paths), (true, 4, then));
        assert_eq!(Synthesis { trust: false, dissolve: 9, paths: unusual().paths, ..s }, unusual());
    }

    /// Version 0 takes them too: the first files (no `structure`) from before detail's trust
    /// and dissolve, the later ones with them.
    #[test]
    fn v0_detail_trust_and_dissolve_by_age() {
        let first = migrate(flat(None, None), 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((first.trust, first.dissolve, first.paths), (false, 1, BEFORE_V2_PATHS));
        let later = migrate(flat(Some("warp"), None), 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((later.trust, later.dissolve), (true, 4));
    }

    /// Version 2 is the current layout, every field required and read as written; later
    /// versions are refused.
    #[test]
    fn v2_is_the_current_layout_and_later_versions_are_refused() {
        let current = serde_json::to_value(unusual()).unwrap_or_default();
        assert_eq!(migrate(current.clone(), 2).ok(), Some(unusual()));
        for field in ["structure", "paths"] {
            let mut missing = current.clone();
            missing.as_object_mut().map(|f| f.remove(field));
            assert!(matches!(migrate(missing, 2), Err(SettingsError::Layout { version: 2, .. })), "{field}");
        }
        assert!(matches!(migrate(current, 3), Err(SettingsError::Newer(3))));
        // A version-0 file without a field every build wrote is no project of that version.
        let mut broken = flat(None, None);
        broken.as_object_mut().map(|f| f.remove("method"));
        assert!(matches!(migrate(broken, 0), Err(SettingsError::Layout { version: 0, .. })));
    }
}
