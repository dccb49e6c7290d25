//! `detail`: detail transfer (paper §3.3.1). For each in-between a *structure* frame (the
//! screened-Poisson target) and candidates that carry real detail: the k nearest training
//! frames in Z, each aligned onto the structure (by dense optical flow, or by the manifold's
//! own field x(z) − x(z_s)), and both keys: on the warp's structure as the warp placed them, on
//! γ's aligned onto it as the training frames are (γ's frames near a key are not the key); a
//! min-cost path through those candidates from key A to key B (α·data + β·smoothness); where
//! the chosen candidate changes, its detail dissolves over a few frames instead of switching;
//! and a screened-Poisson blend of the chosen detail (source) with the structure (target),
//! weighted by λ. Where a candidate's alignment is not trusted (its low-pass residual from the
//! structure is large) the source falls back to the structure itself, so no misplaced edge is
//! transferred there.

use std::borrow::Cow;

use super::warp::{self, WarpPart};
use super::{gan, split, timed, Render, Span, StageTimes, SynthError};
use crate::image_buf::warp_cpu;
use crate::image_buf::{Planar, PlanarRef};
use crate::model::Model;
use crate::pixels::planar_image;
use crate::synth::texture::box_blur;
use crate::synth::{flow, knn, select};
use crate::video::Clip;

mod sized;
pub use sized::DetailAtSize;

/// How detail-transfer candidates are aligned with the structure frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Align {
    /// Dense optical flow (DIS) from the structure frame to the candidate.
    Flow,
    /// The manifold's own displacement x(z) − x(z_s).
    Manifold,
}

/// What detail is transferred onto: the screened-Poisson target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Structure {
    /// The warp in-between (the warp method's frame): real colours and shapes. Needs no
    /// generator.
    #[default]
    Warp,
    /// The generator's frame γ(x(z)) (the paper).
    Gan,
}

impl Structure {
    /// The command-line (and file) name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Warp => "warp",
            Self::Gan => "gan",
        }
    }
}

/// Detail-transfer settings.
#[derive(Debug, Clone)]
pub struct DetailParams {
    /// Nearest training frames per in-between (besides the keys).
    pub k: usize,
    pub alpha: f32,
    pub beta: f32,
    pub lambda: f32,
    pub align: Align,
    pub flow: flow::FlowParams,
    pub structure: Structure,
    /// Fall back to the structure where a candidate's alignment is not trusted.
    pub trust: bool,
    /// Frames over which a change of the chosen candidate dissolves (≤ 1: switch at once).
    pub dissolve: usize,
}

impl DetailParams {
    /// The artist's settings (the number of candidates, the path's weights, λ, the alignment
    /// and the structure), the rest as the defaults.
    pub fn chosen(k: usize, (alpha, beta, lambda): (f32, f32, f32), align: Align, structure: Structure) -> Self {
        Self { k, alpha, beta, lambda, align, structure, ..Self::default() }
    }
}

impl Default for DetailParams {
    fn default() -> Self {
        Self {
            k: 4,
            alpha: 1.0,
            beta: 1.0,
            lambda: 0.2,
            align: Align::Manifold,
            flow: flow::FlowParams::default(),
            structure: Structure::Warp,
            trust: true,
            dissolve: 4,
        }
    }
}

/// A blend's source (the chosen real detail, aligned) and target (the structure frame).
pub type BlendPair = (Vec<f32>, Vec<f32>);

/// Where a candidate's detail comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    /// Key A or B as the warp placed it.
    KeyA,
    KeyB,
    /// A training frame aligned onto the structure.
    Frame(usize),
}

/// Detail transfer up to the blend: for each in-between, the chosen real detail aligned with
/// the structure frame (the blend's source) and the structure frame (its target), so that a
/// caller can keep their spectra and re-blend at any λ. Uses `how.detail`, `how.warp` (the
/// warp's structure), `how.backend` and the training clip `how.clip`.
///
/// # Errors
/// [`SynthError::NoGenerator`] on γ's structure for a model without γ,
/// [`SynthError::NeedsFrames`] without the training clip, decoder failures.
pub fn detail_parts(model: &Model, how: &Render, span: &Span, times: &mut StageTimes) -> Result<Vec<BlendPair>, SynthError> {
    let clip = how.clip.ok_or(SynthError::NeedsFrames)?;
    let params = &how.detail;
    let res = model.meta.res();
    let c = choose(model, how, span, times)?;
    let mut out = Vec::with_capacity(c.targets.len());
    for (i, target) in c.targets.iter().enumerate() {
        let source = carried(&c.chosen, i, params, target, (res, res), &mut |from| {
            Ok(match (c.sources[i].iter().position(|s| *s == from), from) {
                (Some(j), _) => Cow::Borrowed(&c.images[i][j][..]),
                // A neighbour's choice that is not among this frame's candidates: align it here.
                (None, Source::Frame(s)) => {
                    Cow::Owned(align_frames(model, clip, &[s], &span.codes[i], target, params, times)?.0.swap_remove(0))
                }
                // (The keys are candidates of every frame.)
                (None, Source::KeyA | Source::KeyB) => Cow::Borrowed(&target[..]),
            })
        })?;
        out.push((source, target.clone()));
    }
    Ok(out)
}

/// In-between `i`'s blend source: the detail of each source the path chose around it (by its
/// dissolve weight, [`dissolve_weights`]), its candidate `image(source)`, taken where its
/// alignment with `target` (`(h, w)`) is trusted ([`trusted_sized`]) and the target's elsewhere.
fn carried<'a>(
    chosen: &[Source],
    i: usize,
    params: &DetailParams,
    target: &[f32],
    size: (usize, usize),
    image: &mut dyn FnMut(Source) -> Result<Cow<'a, [f32]>, SynthError>,
) -> Result<Vec<f32>, SynthError> {
    let mut source = vec![0.0f32; target.len()];
    for (from, w) in dissolve_weights(chosen, i, params.dissolve) {
        let image = image(from)?;
        let masked = params.trust.then(|| trusted_sized(&image, target, size));
        source.iter_mut().zip(masked.as_deref().unwrap_or(&image)).for_each(|(o, v)| *o += w * v);
    }
    Ok(source)
}

/// Detail transfer's choices for a span at the model's size: each in-between's structure
/// frame, its candidates (where each comes from, aligned onto it, and a training frame's
/// alignment field), and the candidate the min-cost path chose.
struct Choice {
    targets: Vec<Vec<f32>>,
    sources: Vec<Vec<Source>>,
    images: Vec<Vec<Vec<f32>>>,
    /// Per in-between, per candidate: the field that aligned it (training frames, and the keys
    /// on γ's structure; the warp's keys are its own parts).
    fields: Vec<Vec<Option<Vec<f32>>>>,
    chosen: Vec<Source>,
}

/// The structure frames, the candidates aligned onto them, and the path's choice among them.
fn choose(model: &Model, how: &Render, span: &Span, times: &mut StageTimes) -> Result<Choice, SynthError> {
    let clip = how.clip.ok_or(SynthError::NeedsFrames)?;
    let params = &how.detail;
    let res = model.meta.res();
    let (targets, keyed): (Vec<Vec<f32>>, Option<Vec<WarpPart>>) = match params.structure {
        Structure::Gan => (gan::between(model, span, times)?, None),
        Structure::Warp => {
            let parts = timed(&mut times.warp, || warp::parts(model, span, how.backend(), &how.warp, &how.warp.flow_params()))?;
            (parts.iter().map(WarpPart::blend).collect(), Some(parts))
        }
    };
    let neighbours = nearest(model, span, params, times);
    let keys = span.planar_keys(res);
    // For in-between i: where each candidate comes from, and the candidate aligned onto it.
    let n = targets.len();
    let (mut sources, mut images, mut fields) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    let mut keyed = keyed.map(Vec::into_iter);
    for (i, near) in neighbours.iter().enumerate() {
        let frames: Vec<Planar> = near.iter().map(|&s| planar_image(clip.frame(s), res)).collect();
        let mut imgs = Vec::with_capacity(near.len() + 2);
        let mut to_align: Vec<(PlanarRef, &[f32])> = Vec::with_capacity(near.len() + 2);
        match keyed.as_mut().and_then(Iterator::next) {
            Some(part) => imgs.extend([part.a.into_vec(), part.b.into_vec()]),
            // On γ's structure the keys are aligned onto it with the training frames, in one pass.
            None => to_align.extend([(keys.0.view(), &span.a.code[..]), (keys.1.view(), &span.b.code[..])]),
        }
        let aligned_keys = to_align.len();
        to_align.extend(frames.iter().zip(near).map(|(im, &s)| (im.view(), model.code(s))));
        let (aligned, by) = align_images(model, &to_align, &span.codes[i], &targets[i], params, times)?;
        imgs.extend(aligned);
        // The keys' fields where they were aligned here (on γ's structure), the frames' always.
        let mut us: Vec<Option<Vec<f32>>> = vec![None; 2 - aligned_keys];
        us.extend(by.into_iter().map(Some));
        let mut from = vec![Source::KeyA, Source::KeyB];
        from.extend(near.iter().map(|&s| Source::Frame(s)));
        sources.push(from);
        images.push(imgs);
        fields.push(us);
    }
    let (fa, fb) = span.planar_keys(res);
    let choice = timed(&mut times.path, || select::select_candidates(&targets, &images, &fa, &fb, params.alpha, params.beta));
    let chosen: Vec<Source> = choice.iter().zip(&sources).map(|(&j, from)| from[j]).collect();
    Ok(Choice { targets, sources, images, fields, chosen })
}

/// The k nearest training frames in Z of each in-between, held-out frames excluded, and the
/// keys' own frames too (the keys are candidates already).
fn nearest(model: &Model, span: &Span, params: &DetailParams, times: &mut StageTimes) -> Vec<Vec<usize>> {
    let k = model.k();
    let is_key = |i: usize| model.code(i) == span.a.code.as_slice() || model.code(i) == span.b.code.as_slice();
    timed(&mut times.knn, || {
        span.codes
            .iter()
            .map(|z| {
                if params.k == 0 {
                    return Vec::new();
                }
                knn::knn_excluding(&model.codes, k, z, params.k, |i| model.meta.is_held_out(i) || is_key(i))
                    .into_iter()
                    .map(|(i, _)| i)
                    .collect()
            })
            .collect()
    })
}

/// Training frames aligned onto a structure frame, and the displacement fields that aligned
/// them (planar, one per frame).
type Aligned = (Vec<Vec<f32>>, Vec<Vec<f32>>);

/// Training frames `sources` aligned onto `target` (the structure of the in-between with code
/// `code`), by flow or by the manifold's field, and the fields that aligned them.
fn align_frames(
    model: &Model,
    clip: &Clip,
    sources: &[usize],
    code: &[f32],
    target: &[f32],
    params: &DetailParams,
    times: &mut StageTimes,
) -> Result<Aligned, SynthError> {
    let res = model.meta.res();
    let images: Vec<Planar> = sources.iter().map(|&s| planar_image(clip.frame(s), res)).collect();
    let images: Vec<(PlanarRef, &[f32])> = images.iter().zip(sources).map(|(im, &s)| (im.view(), model.code(s))).collect();
    align_images(model, &images, code, target, params, times)
}

/// Frames (each with its code) aligned onto `target` (the structure of the in-between with
/// code `code`), by flow or by the manifold's field, and the fields that aligned them.
fn align_images(
    model: &Model,
    images: &[(PlanarRef, &[f32])],
    code: &[f32],
    target: &[f32],
    params: &DetailParams,
    times: &mut StageTimes,
) -> Result<Aligned, SynthError> {
    if images.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    let res = model.meta.res();
    let fields: Vec<Vec<f32>> = match params.align {
        Align::Flow => {
            let target = PlanarRef::new(target, 3, res, res);
            timed(&mut times.flow, || images.iter().map(|(src, _)| flow::dis_flow(target, *src, &params.flow)).collect())
        }
        Align::Manifold => {
            let mut all = code.to_vec();
            for (_, z) in images {
                all.extend_from_slice(z);
            }
            let f = timed(&mut times.decoder, || model.fields(&all).and_then(|f| split(&f, images.len() + 1)))?;
            f[1..].iter().map(|xs| f[0].iter().zip(xs).map(|(p, q)| p - q).collect()).collect()
        }
    };
    let aligned = timed(&mut times.warp, || images.iter().zip(&fields).map(|((src, _), u)| warp_cpu(*src, u).into_vec()).collect());
    Ok((aligned, fields))
}

/// The sources whose detail in-between `i` carries, with their weights (summing to 1): the
/// share of each chosen source over a window of `width` frames around `i` (clipped at the
/// segment's ends), so a change of source dissolves over `width` frames.
fn dissolve_weights(chosen: &[Source], i: usize, width: usize) -> Vec<(Source, f32)> {
    let width = width.max(1);
    let lo = i.saturating_sub(width / 2);
    let hi = (lo + width).min(chosen.len());
    let lo = hi.saturating_sub(width).min(lo);
    let mut out: Vec<(Source, f32)> = Vec::new();
    for s in &chosen[lo..hi] {
        match out.iter_mut().find(|(o, _)| o == s) {
            Some((_, w)) => *w += 1.0,
            None => out.push((*s, 1.0)),
        }
    }
    let n = (hi - lo) as f32;
    out.iter_mut().for_each(|(_, w)| *w /= n);
    out
}

/// Low-pass residual (mean over channels of |G∗c − G∗t|) below which an alignment is trusted
/// fully, and above which not at all; linear between.
const TRUST: (f32, f32) = (0.03, 0.08);

/// `candidate` where its alignment with `target` is trusted, `target` where it is not, mixed
/// smoothly between: the trust is 1 below `TRUST.0` of low-pass residual and 0 above
/// `TRUST.1`, the low pass a Gaussian of about res/64 pixels.
pub fn trusted(candidate: &[f32], target: &[f32], res: usize) -> Vec<f32> {
    trusted_sized(candidate, target, (res, res))
}

/// [`trusted`] for frames of `(h, w)`, the low pass about min(h, w)/64 pixels.
pub fn trusted_sized(candidate: &[f32], target: &[f32], (h, w): (usize, usize)) -> Vec<f32> {
    let hw = h * w;
    let radius = (h.min(w) / 64).max(1);
    let mut residual = vec![0.0f32; hw];
    for ch in 0..3 {
        let d: Vec<f32> = candidate[ch * hw..(ch + 1) * hw].iter().zip(&target[ch * hw..(ch + 1) * hw]).map(|(c, t)| c - t).collect();
        let low = box_blur(&box_blur(&d, h, w, radius), h, w, radius);
        residual.iter_mut().zip(&low).for_each(|(r, l)| *r += l.abs() / 3.0);
    }
    let (lo, hi) = TRUST;
    let trust: Vec<f32> = residual.iter().map(|r| ((hi - r) / (hi - lo)).clamp(0.0, 1.0)).collect();
    candidate.iter().zip(target).enumerate().map(|(q, (c, t))| trust[q % hw] * c + (1.0 - trust[q % hw]) * t).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trust_keeps_aligned_detail_and_drops_a_misplaced_patch() {
        let res = 64;
        let hw = res * res;
        // Fine checkerboard detail on grey: the candidate equals the target but for a bright
        // 16×16 patch (a misaligned object) in one corner.
        let target: Vec<f32> = (0..3 * hw).map(|q| 0.5 + if (q % res + q / res) % 2 == 0 { 0.02 } else { -0.02 }).collect();
        let mut candidate = target.clone();
        for ch in 0..3 {
            for y in 0..16 {
                for x in 0..16 {
                    candidate[ch * hw + y * res + x] = 0.9;
                }
            }
        }
        let out = trusted(&candidate, &target, res);
        // Far from the patch: the candidate (= target) exactly; inside it: the target.
        assert_eq!(out[40 * res + 40], candidate[40 * res + 40]);
        assert!((out[8 * res + 8] - target[8 * res + 8]).abs() < 1e-6, "patch kept: {}", out[8 * res + 8]);
    }

    #[test]
    fn a_change_of_source_dissolves_over_the_window() {
        let (a, b) = (Source::KeyA, Source::KeyB);
        let chosen = [a, a, a, a, b, b, b, b];
        let w = |i: usize| dissolve_weights(&chosen, i, 4).iter().find(|(s, _)| *s == b).map_or(0.0, |(_, w)| *w);
        let ramp: Vec<f32> = (0..8).map(w).collect();
        assert_eq!(ramp, vec![0.0, 0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0]);
        // Weights sum to one everywhere, and width 1 switches at once.
        for i in 0..8 {
            let s: f32 = dissolve_weights(&chosen, i, 4).iter().map(|(_, w)| w).sum();
            assert!((s - 1.0).abs() < 1e-6);
        }
        assert_eq!(dissolve_weights(&chosen, 4, 1), vec![(b, 1.0)]);
    }
}
