//! Whether a model file is protected by a checksum, and rewriting one that is not (files
//! written before checksums existed still load, but a damaged copy of one would load
//! unnoticed).

use std::path::Path;

use candle_core::DType;

use super::file::{read_header, CHECKSUM_KEY};
use super::init::sorted_vars;
use super::{Model, ModelError};

/// Whether a model file can tell a damaged copy from a sound one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Protection {
    /// It carries a checksum of its metadata and tensors (`fnv1a64:…`), checked on loading.
    Checksum(String),
    /// It has none (written before checksums existed): a changed byte would load unnoticed.
    Unprotected,
}

impl Protection {
    /// What to tell the user about the model file at `path`.
    pub fn advice(&self, path: &Path) -> String {
        match self {
            Self::Checksum(sum) => format!("checksum {sum}, checked on loading"),
            Self::Unprotected => format!(
                "unprotected: the file has no checksum, so a damaged copy would load without a word; \
                 fix: chad model rewrite {} NEW.chad (then use NEW.chad)",
                path.display()
            ),
        }
    }
}

/// Whether the model file at `path` carries a checksum (reads its header only).
///
/// # Errors
/// [`ModelError::NotAModel`] for a file that is no safetensors file, [`ModelError::Io`].
pub fn protection(path: &Path) -> Result<Protection, ModelError> {
    let value = read_header(path)?;
    Ok(match value.get("__metadata__").and_then(|m| m.get(CHECKSUM_KEY)).and_then(|v| v.as_str()) {
        Some(sum) => Protection::Checksum(sum.to_string()),
        None => Protection::Unprotected,
    })
}

/// Rewrites the model file `input` as `output` with a checksum: loaded (shapes checked against
/// the architecture, as always), every tensor checked to be finite, then saved atomically with
/// any extra tensors (a checkpoint's optimiser state) kept. `output` may be `input`. Returns
/// how many values were checked.
///
/// # Errors
/// What [`Model::load`] refuses; [`ModelError::Damaged`] naming a tensor with a NaN or an
/// infinity (nothing is written then); the write's errors.
pub fn rewrite(input: &Path, output: &Path) -> Result<usize, ModelError> {
    let (model, extra) = Model::load(input)?;
    let mut checked = 0;
    let mut finite = |name: &str, values: &[f32]| match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ModelError::Damaged { path: input.to_path_buf(), why: format!("tensor `{name}` holds {} at index {i}", values[i]) }),
        None => {
            checked += values.len();
            Ok(())
        }
    };
    finite("pca.mean", &model.pca.mean)?;
    finite("pca.basis", &model.pca.basis)?;
    finite("pca.variances", &model.pca.variances)?;
    finite("codes", &model.codes)?;
    let nets = [("decoder", Some(&model.vars)), ("refiner", model.refiner.as_ref().map(|r| &r.vars))];
    for (prefix, vars) in nets {
        for (name, var) in vars.map(sorted_vars).unwrap_or_default() {
            finite(&format!("{prefix}.{name}"), &var.as_tensor().flatten_all()?.to_dtype(DType::F32)?.to_vec1()?)?;
        }
    }
    for (name, t) in &extra {
        finite(name, &t.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?)?;
    }
    model.save(output, &extra)?;
    Ok(checked)
}
