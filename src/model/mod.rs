//! The configuration manifold (paper §3.1–3.2): the PCA encoder, the convolutional decoder χ,
//! the differentiable warp, training, and the self-describing model file.
//!
//! Depends on `video` (for clips and preprocessing settings) and candle; never on a UI.

pub mod adam;
pub mod conv;
pub mod decoder;
pub mod file;
pub mod gan;
pub mod holdout;
pub mod init;
pub mod pca;
pub mod pipeline;
pub mod protect;
pub mod refiner;
pub mod train;
pub mod upsample;
pub mod warp;
pub mod warp_op;

pub use decoder::{Decoder, DecoderConfig};
pub use file::{GeneratedFrames, Model, ModelMeta, FORMAT_VERSION};
pub use pca::Pca;
pub use protect::{protection, rewrite, Protection};

/// Errors of the model layer.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("tensor computation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("{path}: {source}")]
    Io { path: std::path::PathBuf, source: std::io::Error },
    #[error(transparent)]
    Write(#[from] crate::fs::FsError),
    #[error("{0}")]
    Data(String),
    /// A GPU step failed where there is no CPU twin to fall back on within the step.
    #[error("GPU: {0}; {hint}", hint = crate::gpu::CPU_HINT)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error("{path}: not a CHAD model file, or one damaged in its header ({why}): restore it from a copy or train it again")]
    NotAModel { path: std::path::PathBuf, why: String },
    #[error("{path}: model format version {found}, but this build of CHAD reads version {expected}; retrain the model with `chad train`")]
    WrongVersion { path: std::path::PathBuf, found: u32, expected: u32 },
    #[error("{path}: {why}")]
    Incompatible { path: std::path::PathBuf, why: String },
    #[error(
        "{path} is damaged ({why}): a byte was changed or the file was cut short after it was written. Restore it from a copy or train it again (a damaged checkpoint: delete it, and training starts over)"
    )]
    Damaged { path: std::path::PathBuf, why: String },
    #[error(
        "training diverged: the loss became {value} at step {step}; the last good checkpoint is kept at {checkpoint}. Try a lower --lr"
    )]
    NonFinite { step: u64, value: f32, checkpoint: String },
    /// What the caller asked for needs the decoder, and no model is trained yet.
    #[error("{0} needs a trained model")]
    Untrained(&'static str),
    #[error("cancelled")]
    Cancelled,
}

/// A network shape that cannot be built (decoder or generator settings), with what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ShapeError(pub String);

impl ModelError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }
}

/// `f` on the values of an f32 tensor: read in place when it is a contiguous CPU tensor (a
/// custom op's backward gets its inputs as tensors; copying a batch of frames out cost
/// milliseconds per step), else copied.
pub(crate) fn with_f32<R>(t: &candle_core::Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    {
        let (storage, layout) = t.storage_and_layout();
        if let (candle_core::Storage::Cpu(candle_core::CpuStorage::F32(v)), Some((a, b))) = (&*storage, layout.contiguous_offsets()) {
            return Ok(f(&v[a..b]));
        }
    }
    Ok(f(&t.flatten_all()?.to_vec1::<f32>()?))
}

/// The elements of a contiguous CPU tensor's storage (for custom ops); `op` names the caller
/// in the error.
pub(crate) fn cpu_slice<'a, T>(v: &'a [T], layout: &candle_core::Layout, op: &str) -> candle_core::Result<&'a [T]> {
    match layout.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{op}: input must be contiguous"),
    }
}
