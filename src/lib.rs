//! CHAD Studio: learn a configuration manifold of one character from one video and
//! interpolate between keyframes (Kanji & Levin, "Convolutional Humanoid Animation via
//! Deformation").
//!
//! Layers, bottom first; each may import only the layers listed before it:
//! - `fs`: atomic file writes (its own error type). Imports nothing.
//! - `simd`: closures compiled for AVX-512 and AVX2, chosen at run time. Imports nothing.
//! - `hash`: FNV-1a 64, the fingerprint of frames, model files and poses. Imports nothing.
//! - `image_buf`: the planar f32 image types (`Planar`, `PlanarRef`) the kernels take. Imports
//!   nothing.
//! - `pixels`: planar f32 ↔ RGB/RGBA8 ↔ `image`, PNG encoding, numbered PNG sequences. `fs`,
//!   `image_buf`.
//! - `video`: frame sources, crop and resample, held frames → `Clip`; the MP4 encoder. `fs`.
//! - `synth`: pure numerics for synthesis (blend, flow, selection, k-NN, metrics). `simd`,
//!   `image_buf` (its tests use `model`'s CPU warp and RNG as references).
//! - `model`: PCA, decoder χ, warp, training, generator γ, refiner ρ, the model file. `video`,
//!   `pixels`, `fs`, `hash`, `synth` (the flow its training distils).
//! - `gpu`: the wgpu kernels (warp, blend, the default in-between's stages) with their CPU
//!   twins as fallbacks. `model`, `synth`, `image_buf`.
//! - `pose`: poses by dragging points: the solver for the code, the posed frame, pose files.
//!   `model`, `video`, `pixels`, `fs`, `hash`.
//! - `keys`: keyframes resolved against a model and its clip (frames, images, poses). `video`,
//!   `model`, `pose`, `hash`.
//! - `inbetween`: the in-between methods (warp, gan, detail, flow, crossfade) and ρ's
//!   training. `keys`, `gpu`, `model`, `synth`, `video`, `pixels`.
//! - `path`: motion paths through many timed keys, and segments drawn at the output size.
//!   `inbetween`, `keys`, `model`, `pixels`, `video`.
//! - `project`: the editor's document, commands and undo. `path`, `inbetween`, `video`, `fs`.
//! - `worker`: the editor's background threads (typed jobs and events; file I/O on one of its
//!   own). Everything above.
//! - `editor`: the eframe app, the only layer that imports egui. `worker`, `project`, and below.
//!
//! The `chad` binary's `cli` (the user's commands) and `bench` (the measuring commands) modules
//! are the application edge (clap, `anyhow`).

pub mod editor;
pub mod fs;
pub mod gpu;
pub mod hash;
pub mod image_buf;
pub mod inbetween;
pub mod keys;
pub mod model;
pub mod path;
pub mod pixels;
pub mod pose;
pub mod project;
pub mod simd;
pub mod synth;
pub mod video;
pub mod worker;

/// candle allocates a fresh buffer for every tensor op; glibc's malloc returns large ones to
/// the kernel and page-faults them back in, which took a large share of every training step.
/// mimalloc keeps them.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
