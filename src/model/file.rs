//! The model file: one self-describing safetensors file.
//!
//! Tensors: `pca.mean` (D, f32), `pca.basis` (|Z| × D, f16: half the size, and projection
//! error well below one grey level), `pca.variances`, `codes` (the training frames' codes,
//! N × |Z|), `decoder.*` (χ's weights) and, in checkpoints only, `adam.*`. The JSON metadata
//! under the key `chad` ([`ModelMeta`]) holds the format version, resolution, crop, |Z|, the
//! decoder shape, the training settings and per-frame fingerprints of the training frames, so
//! a model can be checked against a clip before it is used. Files are written to a temporary
//! file beside the target and renamed into place, so a crash never leaves half a model.
//!
//! Every file written carries a checksum of its metadata and tensors, checked on loading. A
//! file written before checksums existed has none: it loads unchecked (`Protection` says
//! so), and `rewrite` gives it one.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use super::gan::{AnchorConfig, Anchors};
use super::holdout::Holdout;
use super::init::sorted_vars;
use super::refiner::{Refiner, RefinerConfig};
use super::{Decoder, DecoderConfig, ModelError, Pca};
use crate::video::{Preprocess, SourceKind};

/// Version of the file layout and metadata; bumped on any incompatible change.
pub const FORMAT_VERSION: u32 = 1;
const MAGIC: &str = "chad-model";
const META_KEY: &str = "chad";
/// Header key of the checksum of the metadata and every tensor ([`checksum`]); files written
/// before it existed have none and load unchecked.
pub(super) const CHECKSUM_KEY: &str = "chad.checksum";

/// What the model was trained from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceSummary {
    /// The source path as given to `chad train`; relative paths are resolved against the
    /// model file's folder first, then the working directory.
    pub path: String,
    pub kind: SourceKind,
    pub width: u32,
    pub height: u32,
    pub frames_read: usize,
    pub fps: Option<f64>,
}

/// The metadata of a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    pub format: String,
    pub version: u32,
    pub preprocess: Preprocess,
    pub source: SourceSummary,
    /// Source frame number of each training frame (held frames removed).
    pub numbers: Vec<u32>,
    /// Segment of each training frame (sequences never cross segments).
    pub segments: Vec<u32>,
    /// FNV-1a fingerprint of each preprocessed training frame.
    pub hashes: Vec<u64>,
    /// Every source frame number read → index of the training frame that shows it.
    pub held_to_kept: Vec<(u32, usize)>,
    /// Training frames held out of training (for evaluation).
    #[serde(default)]
    pub holdout: Holdout,
    /// Training frames kept out of training for the validation split that picked the decoder
    /// (sorted; see [`crate::model::train::validate`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation: Vec<usize>,
    /// Codes are divided by this before entering the decoder (√ of the top PCA variance).
    pub z_scale: f32,
    pub decoder: DecoderConfig,
    pub training: serde_json::Value,
    /// The generator γ, when one was trained.
    #[serde(default)]
    pub gan: Option<GanMeta>,
    /// The in-between refiner ρ, when one was trained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refiner: Option<RefinerMeta>,
}

/// Metadata of the in-between refiner ρ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefinerMeta {
    pub config: RefinerConfig,
    pub training: serde_json::Value,
}

/// The refiner ρ and its variables.
pub struct RefinerPart {
    pub vars: VarMap,
    pub net: Refiner,
}

/// Metadata of the generator γ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GanMeta {
    pub config: GanDesign,
    pub training: serde_json::Value,
}

/// Which γ a file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GanDesign {
    /// γ by deformation ([`crate::model::gan::anchors`]).
    Anchors(AnchorConfig),
    /// The convolutional γ of files written before it was replaced: not read (it drew a
    /// blob); `chad train --resume --gan` fits the new one.
    Earlier(serde_json::Value),
}

/// The generator γ. Its anchors' fields are computed from the decoder when γ first draws, so
/// the file holds only γ's settings.
#[derive(Debug, Clone)]
pub struct GanPart {
    pub anchors: Anchors,
}

impl GanMeta {
    /// Whether this is the earlier, convolutional γ, which is no longer read.
    pub fn is_earlier(&self) -> bool {
        matches!(self.config, GanDesign::Earlier(_))
    }
}

/// What `chad info` says of a model whose γ is of the earlier design.
pub const EARLIER_GAN: &str =
    "γ of an earlier design (a network that drew a blob), not used: `chad train --resume --gan --out MODEL` fits the new one in seconds";

impl ModelMeta {
    /// First and last source frame number the model knows (keys may show any in between).
    pub fn source_range(&self) -> (u32, u32) {
        (self.held_to_kept.first().map_or(0, |p| p.0), self.held_to_kept.last().map_or(0, |p| p.0))
    }

    /// Index of the training frame that shows source frame `number`.
    pub fn kept_for_number(&self, number: u32) -> Option<usize> {
        crate::video::kept_for_number(&self.held_to_kept, number)
    }

    /// Whether training frame `i` was held out.
    pub fn is_held_out(&self, i: usize) -> bool {
        self.holdout.contains(i)
    }

    /// Whether training frame `i` was in the validation split.
    pub fn is_validation(&self, i: usize) -> bool {
        self.validation.binary_search(&i).is_ok()
    }

    /// Frame resolution (square).
    pub fn res(&self) -> usize {
        self.preprocess.res as usize
    }
}

/// γ's frames and the codes' native-size fields ([`Model::generate_without`]), one row per code.
pub type GeneratedFrames = (Vec<Vec<f32>>, Vec<Vec<f32>>);

/// A loaded model: metadata, PCA encoder, training codes and the decoder χ.
pub struct Model {
    pub meta: ModelMeta,
    pub pca: Pca,
    /// Training codes, N × |Z|, row-major (unscaled PCA coordinates).
    pub codes: Vec<f32>,
    pub vars: VarMap,
    pub decoder: Decoder,
    /// γ, when trained.
    pub gan: Option<GanPart>,
    /// ρ, when trained.
    pub refiner: Option<RefinerPart>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("res", &self.meta.res())
            .field("frames", &self.meta.numbers.len())
            .field("k", &self.k())
            .field("generator", &self.gan.is_some())
            .field("refiner", &self.refiner.is_some())
            .finish_non_exhaustive()
    }
}

impl Model {
    /// Attaches a trained refiner ρ (replacing any earlier one).
    pub fn attach_refiner(&mut self, meta: RefinerMeta, part: RefinerPart) {
        self.meta.refiner = Some(meta);
        self.refiner = Some(part);
    }

    /// Builds a model with freshly initialised (unseeded) decoder variables.
    pub fn new(meta: ModelMeta, pca: Pca, codes: Vec<f32>) -> Result<Self, ModelError> {
        let vars = VarMap::new();
        let decoder = Decoder::new(&meta.decoder, VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu))?;
        Ok(Self { meta, pca, codes, vars, decoder, gan: None, refiner: None })
    }

    /// |Z|.
    pub fn k(&self) -> usize {
        self.pca.k()
    }

    /// Code of training frame `i`.
    pub fn code(&self, i: usize) -> &[f32] {
        &self.codes[i * self.k()..(i + 1) * self.k()]
    }

    /// Full-resolution fields `(B, 2, res, res)` for unscaled codes `(B, |Z|)`.
    pub fn fields(&self, codes: &[f32]) -> Result<Tensor, ModelError> {
        let b = codes.len() / self.k();
        let z = Tensor::from_slice(codes, (b, self.k()), &Device::Cpu)?;
        let z = (z / f64::from(self.meta.z_scale))?;
        Ok(candle_core::Module::forward(&self.decoder, &z)?)
    }

    /// Native-resolution fields `(B, 2, field_res, field_res)` for unscaled codes.
    pub fn low_fields(&self, codes: &[f32]) -> Result<Tensor, ModelError> {
        let b = codes.len() / self.k();
        let z = (Tensor::from_slice(codes, (b, self.k()), &Device::Cpu)? / f64::from(self.meta.z_scale))?;
        Ok(self.decoder.forward_low(&z)?)
    }

    /// Native-resolution fields of every training frame, computed in chunks.
    pub fn low_fields_all(&self) -> Result<Tensor, ModelError> {
        let n = self.codes.len() / self.k().max(1);
        let parts = (0..n)
            .step_by(64)
            .map(|s| self.low_fields(&self.codes[s * self.k()..(s + 64).min(n) * self.k()]))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Tensor::cat(&parts, 0)?)
    }

    /// Frames γ(x(z)) (planar `3 × res²`, one per code) for unscaled codes `(B, |Z|)`, if the
    /// model has a generator.
    pub fn generate(&self, codes: &[f32]) -> Result<Option<Vec<Vec<f32>>>, ModelError> {
        Ok(self.generate_without(codes, &[])?.map(|(frames, _)| frames))
    }

    /// γ's frames for `codes` drawn without the training frames `skip` (their anchors), and
    /// the codes' fields at the decoder's native size (`2 · field_res²` each), if the model
    /// has a generator.
    pub fn generate_without(&self, codes: &[f32], skip: &[usize]) -> Result<Option<GeneratedFrames>, ModelError> {
        let Some(gan) = &self.gan else { return Ok(None) };
        let k = self.k();
        let (mut frames, mut fields) = (Vec::with_capacity(codes.len() / k.max(1)), Vec::with_capacity(codes.len() / k.max(1)));
        for chunk in codes.chunks(64 * k) {
            let low = self.low_fields(chunk)?.flatten_all()?.to_vec1::<f32>()?;
            let row = low.len() / (chunk.len() / k).max(1);
            frames.extend(gan.anchors.draw_many_without(self, chunk, &low, |f| skip.contains(&f))?);
            fields.extend(low.chunks_exact(row).map(<[f32]>::to_vec));
        }
        Ok(Some((frames, fields)))
    }

    /// Writes the model (and `extra` tensors, e.g. optimiser state) atomically.
    pub fn save(&self, path: &Path, extra: &BTreeMap<String, Tensor>) -> Result<(), ModelError> {
        let mut tensors: BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)> = BTreeMap::new();
        let k = self.k();
        let d = self.pca.dim;
        tensors.insert("pca.mean".into(), (Dtype::F32, vec![d], f32_bytes(&self.pca.mean)));
        tensors.insert("pca.basis".into(), (Dtype::F16, vec![k, d], f16_bytes(&self.pca.basis)));
        tensors.insert("pca.variances".into(), (Dtype::F32, vec![k], f32_bytes(&self.pca.variances)));
        tensors.insert("codes".into(), (Dtype::F32, vec![self.codes.len() / k.max(1), k], f32_bytes(&self.codes)));
        for (name, var) in sorted_vars(&self.vars) {
            tensors.insert(format!("decoder.{name}"), tensor_entry(var.as_tensor())?);
        }
        if let Some(r) = &self.refiner {
            for (name, var) in sorted_vars(&r.vars) {
                tensors.insert(format!("refiner.{name}"), tensor_entry(var.as_tensor())?);
            }
        }
        for (name, t) in extra {
            tensors.insert(name.clone(), tensor_entry(t)?);
        }
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
            .iter()
            .map(|(n, (dt, shape, bytes))| {
                Ok((
                    n.clone(),
                    safetensors::tensor::TensorView::new(*dt, shape.clone(), bytes)
                        .map_err(|e| ModelError::Data(format!("tensor {n}: {e}")))?,
                ))
            })
            .collect::<Result<_, ModelError>>()?;
        let meta = serde_json::to_string(&self.meta).map_err(|e| ModelError::Data(format!("metadata: {e}")))?;
        let sum = checksum(&meta, tensors.iter().map(|(n, (dt, shape, bytes))| (n.as_str(), *dt, shape.as_slice(), bytes.as_slice())));
        let header = HashMap::from([(META_KEY.to_string(), meta), (CHECKSUM_KEY.to_string(), sum)]);
        let bytes = safetensors::tensor::serialize(views, Some(header))
            .map_err(|e| ModelError::Data(format!("serialising {}: {e}", path.display())))?;
        Ok(crate::fs::write_atomic(path, &bytes)?)
    }

    /// Reads a model file, checking format, version and architecture. Returns the model and
    /// any tensors not part of it (e.g. `adam.*` in a checkpoint).
    pub fn load(path: &Path) -> Result<(Self, BTreeMap<String, Tensor>), ModelError> {
        let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
        let not_model = |why: String| ModelError::NotAModel { path: path.to_path_buf(), why };
        let incompatible = |why: String| ModelError::Incompatible { path: path.to_path_buf(), why };
        let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| match e {
            // A header that parses but promises more bytes than the file has: cut short.
            safetensors::SafeTensorError::MetadataIncompleteBuffer => {
                ModelError::Damaged { path: path.to_path_buf(), why: "it is shorter than its header says".into() }
            }
            e => not_model(format!("not a safetensors file: {e}")),
        })?;
        let json = header.metadata().as_ref().and_then(|m| m.get(META_KEY)).ok_or_else(|| not_model("no CHAD metadata".into()))?;
        let meta = parse_meta(path, json)?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| ModelError::Damaged { path: path.to_path_buf(), why: e.to_string() })?;
        if let Some(want) = header.metadata().as_ref().and_then(|m| m.get(CHECKSUM_KEY)) {
            let mut views = st.tensors();
            views.sort_by(|a, b| a.0.cmp(&b.0));
            let got = checksum(json, views.iter().map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())));
            if &got != want {
                return Err(ModelError::Damaged {
                    path: path.to_path_buf(),
                    why: "its contents do not match the checksum written with it".into(),
                });
            }
        }
        let mut all: BTreeMap<String, Tensor> = BTreeMap::new();
        for (name, view) in st.tensors() {
            let values = view_to_f32(&view).map_err(&incompatible)?;
            all.insert(name.clone(), Tensor::from_vec(values, view.shape(), &Device::Cpu)?);
        }
        let mut take = |name: &str| all.remove(name).ok_or_else(|| incompatible(format!("missing tensor `{name}`")));
        let mean: Vec<f32> = take("pca.mean")?.to_vec1()?;
        let basis_t = take("pca.basis")?;
        let variances: Vec<f32> = take("pca.variances")?.to_vec1()?;
        let codes_t = take("codes")?;
        let (k, d) = basis_t.dims2()?;
        let res = meta.res();
        if d != res * res * 3
            || mean.len() != d
            || variances.len() != k
            || meta.decoder.z_dim != k
            || codes_t.dims2()? != (meta.numbers.len(), k)
        {
            return Err(incompatible(format!("tensor shapes do not match a {res}² model with |Z| = {}", meta.decoder.z_dim)));
        }
        let pca = Pca { dim: d, mean, basis: basis_t.flatten_all()?.to_vec1()?, variances };
        let gan_cfg = meta.gan.as_ref().and_then(|g| match &g.config {
            GanDesign::Anchors(cfg) => Some(cfg.clone()),
            GanDesign::Earlier(_) => None,
        });
        let refiner_cfg = meta.refiner.as_ref().map(|r| r.config.clone());
        let mut model = Self::new(meta, pca, codes_t.flatten_all()?.to_vec1()?)?;
        take_weights(&model.vars, &mut all, "decoder", &incompatible)?;
        if let Some(cfg) = gan_cfg {
            cfg.validate(&model).map_err(|e| incompatible(e.to_string()))?;
            model.gan = Some(GanPart { anchors: Anchors::new(&model, cfg)? });
        }
        // The earlier γ's weights are not part of the model.
        all.retain(|name, _| !name.starts_with("generator."));
        if let Some(cfg) = refiner_cfg {
            cfg.validate().map_err(|e| incompatible(e.to_string()))?;
            let vars = VarMap::new();
            let net = Refiner::new(&cfg, VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu))?;
            take_weights(&vars, &mut all, "refiner", &incompatible)?;
            model.refiner = Some(RefinerPart { vars, net });
        }
        Ok((model, all))
    }
}

/// Moves the tensors `<prefix>.<name>` of `all` into the variables of `vars`, refusing missing,
/// misshapen or unexpected weights.
fn take_weights(
    vars: &VarMap,
    all: &mut BTreeMap<String, Tensor>,
    prefix: &str,
    incompatible: &dyn Fn(String) -> ModelError,
) -> Result<(), ModelError> {
    for (name, var) in sorted_vars(vars) {
        let t = all
            .remove(&format!("{prefix}.{name}"))
            .ok_or_else(|| incompatible(format!("{prefix} architecture differs: no weights for `{name}`")))?;
        if t.dims() != var.dims() {
            return Err(incompatible(format!("{prefix} architecture differs: `{name}` is {:?}, expected {:?}", t.dims(), var.dims())));
        }
        var.set(&t)?;
    }
    if let Some(stray) = all.keys().find(|n| n.starts_with(&format!("{prefix}."))) {
        return Err(incompatible(format!("{prefix} architecture differs: unexpected weights `{stray}`")));
    }
    Ok(())
}

/// Checks and parses the CHAD metadata string of the model file at `path`.
fn parse_meta(path: &Path, json: &str) -> Result<ModelMeta, ModelError> {
    let not_model = |why: String| ModelError::NotAModel { path: path.to_path_buf(), why };
    let value: serde_json::Value = serde_json::from_str(json).map_err(|e| not_model(format!("metadata is not JSON: {e}")))?;
    if value.get("format").and_then(|v| v.as_str()) != Some(MAGIC) {
        return Err(not_model("metadata has no `format: chad-model`".into()));
    }
    let found = value.get("version").and_then(serde_json::Value::as_u64).unwrap_or(0) as u32;
    if found != FORMAT_VERSION {
        return Err(ModelError::WrongVersion { path: path.to_path_buf(), found, expected: FORMAT_VERSION });
    }
    let incompatible = |why: String| ModelError::Incompatible { path: path.to_path_buf(), why };
    let meta: ModelMeta = serde_json::from_value(value).map_err(|e| incompatible(format!("metadata does not match this version: {e}")))?;
    meta.decoder.validate().map_err(|e| incompatible(e.to_string()))?;
    Ok(meta)
}

/// The safetensors header of the file at `path` (its JSON), read without the tensors.
pub(super) fn read_header(path: &Path) -> Result<serde_json::Value, ModelError> {
    use std::io::Read;
    let not_model = |why: String| ModelError::NotAModel { path: path.to_path_buf(), why };
    let mut f = std::fs::File::open(path).map_err(|e| ModelError::io(path, e))?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).map_err(|_| not_model("too short for a safetensors file".into()))?;
    let n = u64::from_le_bytes(len);
    if n > 100_000_000 {
        return Err(not_model("not a safetensors file: header length out of range".into()));
    }
    let mut header = vec![0u8; n as usize];
    f.read_exact(&mut header).map_err(|_| not_model("not a safetensors file: truncated header".into()))?;
    serde_json::from_slice(&header).map_err(|e| not_model(format!("not a safetensors file: {e}")))
}

impl ModelMeta {
    /// Reads only the metadata of a model file (its safetensors header), without the tensors.
    pub fn read(path: &Path) -> Result<Self, ModelError> {
        let value = read_header(path)?;
        let json = value
            .get("__metadata__")
            .and_then(|m| m.get(META_KEY))
            .and_then(|v| v.as_str())
            .ok_or_else(|| ModelError::NotAModel { path: path.to_path_buf(), why: "no CHAD metadata".into() })?;
        parse_meta(path, json)
    }
}

/// FNV-1a (64 bit) over the metadata string and every tensor's name, type, shape and bytes, in
/// name order, as `fnv1a64:<16 hex digits>`: any flipped byte of a model file changes it.
fn checksum<'a>(meta: &str, tensors: impl Iterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>) -> String {
    use crate::hash::fnv1a_continue as eat;
    let mut h = eat(crate::hash::FNV1A_BASIS, meta.as_bytes());
    for (name, dtype, shape, bytes) in tensors {
        h = eat(h, name.as_bytes());
        h = eat(h, format!("{dtype:?}{shape:?}").as_bytes());
        h = eat(h, bytes);
    }
    format!("fnv1a64:{h:016x}")
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn f16_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|&x| half::f16::from_f32(x).to_le_bytes()).collect()
}

fn tensor_entry(t: &Tensor) -> Result<(Dtype, Vec<usize>, Vec<u8>), ModelError> {
    let v: Vec<f32> = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
    Ok((Dtype::F32, t.dims().to_vec(), f32_bytes(&v)))
}

fn view_to_f32(view: &safetensors::tensor::TensorView<'_>) -> Result<Vec<f32>, String> {
    let data = view.data();
    match view.dtype() {
        Dtype::F32 => Ok(data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()),
        Dtype::F16 => Ok(data.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect()),
        other => Err(format!("unexpected tensor type {other:?}")),
    }
}

#[cfg(test)]
mod tests {
    /// Numbers in the metadata come back from the file's JSON bit for bit (serde_json's
    /// `float_roundtrip`: its default parser can miss the last bit of a 17-digit number, and a
    /// reloaded model's training record then differs from the one saved).
    #[test]
    fn metadata_numbers_round_trip_exactly() {
        for x in [0.003_478_093_538_433_313_4_f64, 0.1 + 0.2, 1.0 / 3.0, 23.969_445_409, 1e-300, 6.02e23] {
            let text = serde_json::to_string(&serde_json::json!({ "final_loss": x })).unwrap();
            let back: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(back["final_loss"].as_f64().unwrap().to_bits(), x.to_bits(), "{x:e} through {text}");
        }
    }
}
