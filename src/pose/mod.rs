//! Poses: a keyframe made by dragging points of a reference frame. The solver ([`solve`]) finds
//! the code z whose field moves each handle's point to its target while staying near the
//! clip's codes; the posed frame is the reference warped by x(z) − x(z_ref) ([`posed_frame`]).
//! A saved pose ([`PoseFile`], JSON) names its reference key and its handles; the solved code
//! is a cache, recomputed whenever the handles change.
//!
//! Depends on `model` (decoder, warp) and `pixels`; `keys` builds pose keys on it.

pub mod file;
pub mod solve;

use serde::{Deserialize, Serialize};

pub use file::PoseFile;
pub use solve::{Poser, Solution, SolveParams};

use crate::image_buf::resample::upsample_field;
use crate::image_buf::warp_bspline_cpu;
use crate::model::{Model, ModelError};

/// Most handles one pose may have.
pub const MAX_HANDLES: usize = 32;

/// One handle: the point `from` of the reference frame is to appear at `to` (model-frame pixels,
/// pixel centres at integer coordinates, x right, y down). A pinned handle holds its point
/// still (`to` is ignored and taken as `from`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Handle {
    pub from: [f32; 2],
    pub to: [f32; 2],
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub pinned: bool,
}

impl Handle {
    /// A handle dragged from `from` to `to`.
    pub fn drag(from: [f32; 2], to: [f32; 2]) -> Self {
        Self { from, to, pinned: false }
    }

    /// A pinned handle at `at`.
    pub fn pin(at: [f32; 2]) -> Self {
        Self { from: at, to: at, pinned: true }
    }

    /// The target the solver uses (`from` for a pinned handle).
    pub fn target(&self) -> [f32; 2] {
        if self.pinned {
            self.from
        } else {
            self.to
        }
    }

    /// Length of the drag in pixels (0 for a pinned handle).
    pub fn length(&self) -> f32 {
        let t = self.target();
        (t[0] - self.from[0]).hypot(t[1] - self.from[1])
    }

    /// Whether the solver uses this handle: pinned, or dragged some distance. A handle just
    /// placed (no drag yet) is not part of the pose.
    pub fn is_active(&self) -> bool {
        self.pinned || self.length() >= 1e-3
    }

    /// The handle as the solver sees it (a pinned handle's target is its point).
    pub fn solved(&self) -> Self {
        Self { to: self.target(), ..*self }
    }
}

/// The handles of a pose that take part in the solve, with pinned targets resolved.
pub fn active(handles: &[Handle]) -> Vec<Handle> {
    handles.iter().filter(|h| h.is_active()).map(Handle::solved).collect()
}

/// A stable fingerprint of a pose's handles (0 for none), to tell poses apart in caches.
pub fn fingerprint(handles: &[Handle]) -> u64 {
    let handles = active(handles);
    if handles.is_empty() {
        return 0;
    }
    let bytes: Vec<u8> =
        handles.iter().flat_map(|h| [h.from[0], h.from[1], h.to[0], h.to[1]].into_iter().flat_map(f32::to_le_bytes)).collect();
    crate::hash::fnv1a_continue(crate::hash::FNV1A_BASIS, &bytes).max(1)
}

/// Why a pose could not be solved or read.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
    #[error("handle {index} lies outside the frame at ({x}, {y}): points must be within 0..={max} (the model's frames are {res}×{res})", max = res - 1)]
    Outside { index: usize, x: f32, y: f32, res: usize },
    #[error("handle {index} at ({x}, {y}) is a drag of zero length: drag it somewhere, or pin it to hold the point still")]
    ZeroLength { index: usize, x: f32, y: f32 },
    #[error("a pose has at most {MAX_HANDLES} handles, this one has {count}")]
    TooMany { count: usize },
    #[error("the reference code has {found} components, the model's codes have {expected}")]
    CodeLength { found: usize, expected: usize },
    #[error("the pose solve became unstable (non-finite loss at step {step}); the last good pose is kept")]
    NonFinite { step: usize },
    #[error(
        "the pose solve did not settle within {steps} steps (loss {loss:.3}); the last good pose is kept: move the handles less far, or pin fewer points"
    )]
    NotConverged { steps: usize, loss: f32 },
    #[error("the model has no training codes to keep a pose near")]
    NoCodes,
    #[error("{path}: {why}")]
    File { path: std::path::PathBuf, why: String },
    #[error(transparent)]
    Model(#[from] ModelError),
}

impl From<candle_core::Error> for PoseError {
    fn from(e: candle_core::Error) -> Self {
        Self::Model(e.into())
    }
}

/// The posed frame: the reference `pixels` (u8 RGB interleaved, model resolution) warped by
/// x(code) − x(z_ref), sampled like the warp method's default (cubic B-spline). Returns u8 RGB.
///
/// # Errors
/// Decoder failures.
pub fn posed_frame(model: &Model, pixels: &[u8], z_ref: &[f32], code: &[f32]) -> Result<Vec<u8>, ModelError> {
    let res = model.meta.res();
    posed_frame_sized(model, pixels, (res, res), z_ref, code)
}

/// [`posed_frame`] at `(h, w)`: the reference `pixels` are the source's own at that size, and the
/// pose's field, computed at the model's resolution, is resampled to it and scaled like the
/// in-betweens' flows ([`upsample_field`]), so that a posed key is drawn at the output size
/// rather than scaled up from the model's. At the model's size it is [`posed_frame`].
///
/// # Errors
/// Decoder failures.
pub fn posed_frame_sized(model: &Model, pixels: &[u8], (h, w): (usize, usize), z_ref: &[f32], code: &[f32]) -> Result<Vec<u8>, ModelError> {
    let res = model.meta.res();
    let n = res * res;
    let fields: Vec<f32> = model.fields(&[z_ref, code].concat())?.flatten_all()?.to_vec1()?;
    let u: Vec<f32> = (0..2 * n).map(|i| fields[2 * n + i] - fields[i]).collect();
    let u = upsample_field(&u, (res, res), (h, w));
    let hw = h * w;
    let warped = warp_bspline_cpu(crate::pixels::planar_sized(pixels, (h, w)).view(), &u);
    Ok((0..hw * 3).map(|i| (warped[(i % 3) * hw + i / 3].clamp(0.0, 1.0) * 255.0).round() as u8).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinned_handles_target_their_point_and_fingerprints_tell_poses_apart() {
        let pin = Handle { from: [3.0, 4.0], to: [9.0, 9.0], pinned: true };
        assert_eq!(pin.target(), [3.0, 4.0]);
        assert_eq!(pin.length(), 0.0);
        assert!(pin.is_active());
        let placed = Handle::drag([1.0, 1.0], [1.0, 1.0]);
        assert!(!placed.is_active());
        assert_eq!(Handle::drag([0.0, 0.0], [3.0, 4.0]).length(), 5.0);
        assert_eq!(fingerprint(&[]), 0);
        assert_eq!(fingerprint(&[placed]), 0, "handles not yet dragged are not a pose");
        let a = fingerprint(&[Handle::drag([1.0, 1.0], [2.0, 1.0])]);
        let b = fingerprint(&[Handle::drag([1.0, 1.0], [2.0, 1.5])]);
        assert!(a != 0 && b != 0 && a != b);
        assert_eq!(a, fingerprint(&[Handle::drag([1.0, 1.0], [2.0, 1.0]), placed]));
    }
}
