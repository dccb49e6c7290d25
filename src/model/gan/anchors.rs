//! γ by deformation: a frame drawn from a configuration field x(z) by moving the model's own
//! pictures of training frames onto it (paper §3.3, with the idea of §3.1 applied to γ: a
//! difference of fields warps one frame into another).
//!
//! Each training frame `j` is an *anchor*: its field `x_j` at the decoder's native resolution
//! and its picture `R_j = μ + U z_j`, the PCA's reconstruction from its whole code (so γ needs
//! nothing but the model file). For the field x of a code z:
//! 1. the anchors nearest to x in field space are the candidates, each warped by `x − x_j`
//!    (upsampled to the frame; cubic B-spline sampling, the warp method's default, sharper
//!    than bilinear): `M_j`;
//! 2. each is weighed by how well its picture agrees with what x is made of, the code's first
//!    components (those the decoder reads): `e_j = ‖U_nᵀ(M_j − μ) − z_n‖²`, weight
//!    `exp(−(e_j − e_min) / (spread · e_min))`;
//! 3. the blend's first components are set to z's own, so its coarse appearance (the mouth
//!    open or shut, the light) is the code's and its detail the anchors'. Each is held within
//!    the range the anchors span: a pose dragged past anything the clip shows is drawn with
//!    the nearest look the clip has, not an extrapolated picture (which tore the lunge's far
//!    poses; `docs/results.md`, "The generator γ").
//!
//! The number of candidates and the spread are fitted ([`fit`]) by drawing training frames
//! from anchors away from them in time, so that the fit sees the distances an in-between sees.

use std::sync::OnceLock;

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::image_buf::{warp_bspline_cpu, PlanarRef};
use crate::model::{Model, ModelError};
use crate::synth::knn;

mod fit;
mod weights;
pub use fit::{fit, near_in_time, FitProgress, FIT_EXCLUDE, FIT_SAMPLES, NEIGHBOURS, SPREADS};
use weights::{fitted_weights, soft_weights};

/// Shape and fitted settings of γ. Stored in the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnchorConfig {
    /// Side of the fields γ reads (the decoder's `field_res`).
    pub field_res: usize,
    /// Side of the frames it draws.
    pub res: usize,
    /// Candidates per frame (fitted).
    pub neighbours: usize,
    /// How fast a candidate's weight falls with its disagreement (fitted).
    pub spread: f32,
    /// 0: one weight per candidate; else a weight per pixel, from its disagreement over a box
    /// of this radius (fitted).
    pub radius: usize,
}

impl AnchorConfig {
    /// γ's shape for a model, before its settings are fitted.
    pub fn for_model(model: &Model) -> Self {
        Self { field_res: model.meta.decoder.field_res, res: model.meta.res(), neighbours: 4, spread: 0.2, radius: 0 }
    }

    pub fn validate(&self, model: &Model) -> Result<(), crate::model::ShapeError> {
        if self.field_res != model.meta.decoder.field_res || self.res != model.meta.res() || self.neighbours == 0 {
            return Err(crate::model::ShapeError(format!(
                "generator: fields {}² → {}² with {} neighbours does not fit a model with fields {}² → {}²",
                self.field_res,
                self.res,
                self.neighbours,
                model.meta.decoder.field_res,
                model.meta.res()
            )));
        }
        if !(self.spread.is_finite() && self.spread > 0.0) {
            return Err(crate::model::ShapeError(format!("generator: spread {} is not a positive number", self.spread)));
        }
        Ok(())
    }
}

/// γ: the anchors' training frames and fields, and the settings they are blended by.
#[derive(Debug, Clone)]
pub struct Anchors {
    cfg: AnchorConfig,
    /// The training frame of each anchor.
    frames: Vec<usize>,
    /// Their fields at the decoder's native resolution, one row of `2 · field_res²` each,
    /// computed from the decoder on first use, so that reading a model file stays quick (the
    /// demo's 832 fields take about a second on 2 cores).
    fields: OnceLock<Vec<f32>>,
    known: Known,
}

/// The PCA's mean and its first components (those the decoder reads), planar.
#[derive(Debug, Clone)]
struct Known {
    mean: Vec<f32>,
    basis: Vec<Vec<f32>>,
    /// The least and greatest value of each of those components over the anchors: a code
    /// outside them (a pose dragged far) is drawn with the coarse look the clip comes nearest
    /// to showing, not with an extrapolated picture.
    range: Vec<(f32, f32)>,
}

impl Known {
    fn of(model: &Model, frames: &[usize]) -> Self {
        let pca = &model.pca;
        let n = model.meta.decoder.inputs();
        let range = (0..n.min(model.k()))
            .map(|c| {
                frames.iter().map(|&f| model.code(f)[c]).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
            })
            .collect();
        Self { mean: planar_of(&pca.mean), basis: pca.basis.chunks_exact(pca.dim).take(n).map(planar_of).collect(), range }
    }

    /// `z`'s first components, each held within the anchors' range.
    fn held(&self, z: &[f32]) -> Vec<f32> {
        z.iter().zip(&self.range).map(|(v, &(lo, hi))| v.clamp(lo, hi)).collect()
    }

    /// The picture of the first components `z` (planar, not clamped).
    fn picture(&self, z: &[f32]) -> Vec<f32> {
        let mut out = self.mean.clone();
        for (row, &c) in self.basis.iter().zip(z) {
            out.iter_mut().zip(row).for_each(|(o, b)| *o += c * b);
        }
        out
    }

    /// The first components of a planar picture.
    fn components(&self, picture: &[f32]) -> Vec<f32> {
        self.basis.iter().map(|row| row.iter().zip(picture).zip(&self.mean).map(|((b, p), m)| b * (p - m)).sum()).collect()
    }
}

/// A candidate: an anchor moved onto a field, and its first components.
#[derive(Debug, Clone)]
struct Candidate {
    pub picture: Vec<f32>,
    pub components: Vec<f32>,
}

impl Anchors {
    /// Every training frame not held out, as an anchor of `model`'s γ.
    ///
    /// # Errors
    /// A model with every frame held out.
    pub fn new(model: &Model, cfg: AnchorConfig) -> Result<Self, ModelError> {
        let frames: Vec<usize> = (0..model.meta.numbers.len()).filter(|&i| !model.meta.is_held_out(i)).collect();
        if frames.is_empty() {
            return Err(ModelError::Data("generator: every training frame is held out".into()));
        }
        Ok(Self { cfg, known: Known::of(model, &frames), frames, fields: OnceLock::new() })
    }

    /// The anchors' fields (`model` is the one γ belongs to), computed on first use.
    ///
    /// # Errors
    /// Decoder failures.
    fn fields(&self, model: &Model) -> Result<&[f32], ModelError> {
        if let Some(f) = self.fields.get() {
            return Ok(f);
        }
        let mut fields = Vec::with_capacity(self.frames.len() * self.row());
        for chunk in self.frames.chunks(64) {
            let codes: Vec<f32> = chunk.iter().flat_map(|&i| model.code(i).iter().copied()).collect();
            fields.extend(model.low_fields(&codes)?.flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(self.fields.get_or_init(|| fields))
    }

    /// Whether the anchors' fields have been computed (they are on γ's first frame, not when
    /// a model file is read).
    pub fn fields_computed(&self) -> bool {
        self.fields.get().is_some()
    }

    pub fn config(&self) -> &AnchorConfig {
        &self.cfg
    }

    /// The training frame of each anchor.
    pub fn frames(&self) -> &[usize] {
        &self.frames
    }

    fn row(&self) -> usize {
        2 * self.cfg.field_res * self.cfg.field_res
    }

    /// The `k` anchors nearest to the field `x` (`2 · field_res²`), nearest first, leaving out
    /// the anchors whose training frame `skip` names.
    ///
    /// # Errors
    /// Decoder failures (the anchors' fields, on first use).
    fn nearest(&self, model: &Model, x: &[f32], k: usize, skip: impl Fn(usize) -> bool) -> Result<Vec<usize>, ModelError> {
        let fields = self.fields(model)?;
        Ok(knn::knn_excluding(fields, self.row(), x, k, |a| skip(self.frames[a])).into_iter().map(|(anchor, _)| anchor).collect())
    }

    /// Anchor `near`'s picture moved onto the field `x`: `R_j` warped by `x − x_j`, planar
    /// `3 × res²`.
    ///
    /// # Errors
    /// Decoder (upsampling) failures.
    fn moved(&self, model: &Model, anchor: usize, x: &[f32], picture: &[f32]) -> Result<Candidate, ModelError> {
        let (fr, res) = (self.cfg.field_res, self.cfg.res);
        let row = self.row();
        let own = &self.fields(model)?[anchor * row..(anchor + 1) * row];
        let diff: Vec<f32> = x.iter().zip(own).map(|(a, b)| a - b).collect();
        let u = model.decoder.upsample(&Tensor::from_vec(diff, (1, 2, fr, fr), &Device::Cpu)?)?.flatten_all()?.to_vec1::<f32>()?;
        let picture = warp_bspline_cpu(PlanarRef::new(picture, 3, res, res), &u).into_vec();
        Ok(Candidate { components: self.known.components(&picture), picture })
    }

    /// The `k` candidates for the field `x`: the nearest anchors (leaving out the training
    /// frames `skip` names), moved onto it, nearest first.
    ///
    /// # Errors
    /// Decoder (upsampling) failures.
    fn candidates(&self, model: &Model, x: &[f32], k: usize, skip: impl Fn(usize) -> bool) -> Result<Vec<Candidate>, ModelError> {
        self.nearest(model, x, k, skip)?
            .iter()
            .map(|&anchor| self.moved(model, anchor, x, &reconstruction(model, self.frames[anchor])))
            .collect()
    }

    /// The frame for code `z` from its candidates at `spread`, planar `3 × res²` in [0, 1]:
    /// with `radius` 0 each candidate has one weight, by how well its first components agree
    /// with z's; else a weight per pixel, by how well its picture from those components agrees
    /// with z's over a box of that radius, so that each part of the frame is drawn from the
    /// candidates that show it as the code does.
    fn compose(&self, candidates: &[Candidate], z: &[f32], spread: f32, radius: usize) -> Vec<f32> {
        let z = &self.known.held(z)[..];
        if candidates.is_empty() {
            return self.known.mean.clone();
        }
        let mut out = if radius == 0 { self.blend_whole(candidates, z, spread) } else { self.blend_local(candidates, z, spread, radius) };
        let have = self.known.components(&out);
        for ((row, h), want) in self.known.basis.iter().zip(&have).zip(z) {
            let d = want - h;
            out.iter_mut().zip(row).for_each(|(o, b)| *o += d * b);
        }
        out.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
        out
    }

    /// The candidates blended by one weight each.
    fn blend_whole(&self, candidates: &[Candidate], z: &[f32], spread: f32) -> Vec<f32> {
        let err: Vec<f32> = candidates.iter().map(|c| c.components.iter().zip(z).map(|(a, b)| (a - b) * (a - b)).sum::<f32>()).collect();
        let soft = soft_weights(&err, spread);
        let w = fitted_weights(candidates, z, &soft);
        let mut out = vec![0f32; candidates[0].picture.len()];
        for (c, w) in candidates.iter().zip(w) {
            out.iter_mut().zip(&c.picture).for_each(|(o, v)| *o += w * v);
        }
        out
    }

    /// The candidates blended by a weight per pixel.
    fn blend_local(&self, candidates: &[Candidate], z: &[f32], spread: f32, radius: usize) -> Vec<f32> {
        let res = self.cfg.res;
        let hw = res * res;
        let want = self.known.picture(z);
        let err: Vec<Vec<f32>> = candidates
            .iter()
            .map(|c| {
                let have = self.known.picture(&c.components);
                let sq: Vec<f32> = (0..hw).map(|p| (0..3).map(|ch| (have[ch * hw + p] - want[ch * hw + p]).powi(2)).sum()).collect();
                crate::synth::texture::box_blur(&sq, res, res, radius)
            })
            .collect();
        let mut out = vec![0f32; 3 * hw];
        let mut e = vec![0f32; candidates.len()];
        for p in 0..hw {
            e.iter_mut().zip(&err).for_each(|(o, m)| *o = m[p]);
            for (c, w) in candidates.iter().zip(soft_weights(&e, spread)) {
                for ch in 0..3 {
                    out[ch * hw + p] += w * c.picture[ch * hw + p];
                }
            }
        }
        out
    }

    /// γ(x(z)): the frame for the code `z` with field `x` (`2 · field_res²`), planar
    /// `3 × res²` in [0, 1].
    ///
    /// # Errors
    /// Decoder (upsampling) failures.
    pub fn draw(&self, model: &Model, z: &[f32], x: &[f32]) -> Result<Vec<f32>, ModelError> {
        self.draw_without(model, z, x, |_| false)
    }

    /// γ(x(z)) drawn without the anchors of the training frames `skip` names.
    ///
    /// # Errors
    /// Decoder (upsampling) failures.
    pub fn draw_without(&self, model: &Model, z: &[f32], x: &[f32], skip: impl Fn(usize) -> bool) -> Result<Vec<f32>, ModelError> {
        let candidates = self.candidates(model, x, self.cfg.neighbours, skip)?;
        Ok(self.compose(&candidates, z, self.cfg.spread, self.cfg.radius))
    }

    /// γ(x(z)) of many codes (`codes`, the model's `k` values each, and their fields `fields`,
    /// `2 · field_res²` each) drawn without the anchors of the training frames `skip` names: the
    /// frames of [`Anchors::draw_without`], on all cores, each candidate's picture decoded once
    /// for all the frames of a batch of [`BATCH`] that take it (neighbouring in-betweens share
    /// most of their candidates; decoding a picture from its whole code is most of γ's work).
    ///
    /// # Errors
    /// Decoder (upsampling) failures.
    pub fn draw_many_without(
        &self,
        model: &Model,
        codes: &[f32],
        fields: &[f32],
        skip: impl Fn(usize) -> bool,
    ) -> Result<Vec<Vec<f32>>, ModelError> {
        use rayon::prelude::*;
        let (k, row) = (model.k(), self.row());
        let mut out = Vec::with_capacity(codes.len() / k.max(1));
        for (zs, xs) in codes.chunks(BATCH * k).zip(fields.chunks(BATCH * row)) {
            let near: Vec<Vec<usize>> =
                xs.chunks_exact(row).map(|x| self.nearest(model, x, self.cfg.neighbours, &skip)).collect::<Result<_, _>>()?;
            let mut taken: Vec<usize> = near.iter().flatten().copied().collect();
            taken.sort_unstable();
            taken.dedup();
            let pictures: Vec<Vec<f32>> = taken.par_iter().map(|&a| reconstruction(model, self.frames[a])).collect();
            // Every candidate is in `taken`, so its place there is its picture's.
            let picture = |a: usize| &pictures[taken.partition_point(|&t| t < a)][..];
            let frames: Vec<Vec<f32>> = zs
                .par_chunks_exact(k)
                .zip(xs.par_chunks_exact(row))
                .zip(near.par_iter())
                .map(|((z, x), near)| {
                    let candidates: Vec<Candidate> = near.iter().map(|&a| self.moved(model, a, x, picture(a))).collect::<Result<_, _>>()?;
                    Ok(self.compose(&candidates, z, self.cfg.spread, self.cfg.radius))
                })
                .collect::<Result<_, ModelError>>()?;
            out.extend(frames);
        }
        Ok(out)
    }
}

/// Frames [`Anchors::draw_many_without`] draws together: their candidates' pictures are held at
/// once (at most `BATCH × neighbours`, 38 MB at 128² and 150 MB at 256² with 12 candidates each;
/// a segment's neighbouring in-betweens share most of them).
pub const BATCH: usize = 16;

/// The PCA's picture of training frame `i` from its whole code, planar `3 × res²`, clamped
/// to [0, 1].
pub fn reconstruction(model: &Model, i: usize) -> Vec<f32> {
    clamped(planar_of(&model.pca.decode(model.code(i))))
}

/// The PCA's picture from the first `n` components of `code` alone, planar, clamped.
pub fn truncated_reconstruction(model: &Model, code: &[f32], n: usize) -> Vec<f32> {
    let mut z = code.to_vec();
    z.iter_mut().skip(n).for_each(|v| *v = 0.0);
    clamped(planar_of(&model.pca.decode(&z)))
}

/// Interleaved RGB values (the PCA's layout, a clip frame's) → planar.
fn planar_of(rgb: &[f32]) -> Vec<f32> {
    let hw = rgb.len() / 3;
    let mut out = vec![0f32; 3 * hw];
    for (p, px) in rgb.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * hw + p] = px[c];
        }
    }
    out
}

/// Each value clamped to [0, 1].
fn clamped(mut v: Vec<f32>) -> Vec<f32> {
    v.iter_mut().for_each(|x| *x = x.clamp(0.0, 1.0));
    v
}
