//! CHAD Studio: learn a configuration manifold of one character from one video and
//! interpolate between keyframes (Kanji & Levin, "Convolutional Humanoid Animation via
//! Deformation").
//!
//! Layers, each depending only on those above it: `video` (frame sources and
//! preprocessing) → `model` (PCA, decoder, warp, training, model file) → `interp`
//! (in-betweens) → `path` (motion paths through many keys: linear, spline or along the
//! training codes, with easing) and `keys` (keyframes resolved against a model and its clip).
//! The `chad` binary's `cli` module is the application edge.

pub mod editor;
pub mod gpu;
pub mod inbetween;
pub mod interp;
pub mod keys;
pub mod model;
pub mod path;
pub mod project;
pub mod synth;
pub mod video;
pub mod worker;

/// candle allocates a fresh buffer for every tensor op; glibc's malloc returns large ones to
/// the kernel and page-faults them back in, which measured as about half of a training step.
/// mimalloc keeps them.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
