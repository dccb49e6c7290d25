//! The generator γ (paper §3.3): a frame from a configuration field x(z). The paper trains a
//! convolutional network adversarially; on this machine's budget that network drew a
//! faceless blob (docs/methods.md). γ here applies the manifold's own idea instead: it moves
//! the model's pictures of its nearest training frames onto the field and keeps the code's
//! coarse appearance ([`anchors`]); "training" fits its two settings in seconds ([`train`]).

pub mod anchors;
pub mod train;

pub use anchors::{AnchorConfig, Anchors};
