//! `chad eval`'s figure: the one-step L1 of the learned steps against the no-warp baseline, on
//! pairs seen in training and on held-out ones (the validation split measures the same).

use crate::image_buf::warp_cpu;
use crate::model::{Model, ModelError};
use crate::pixels::planar_image;
use crate::video::Clip;

/// The mean L1 of D(f_a, x_b − x_a) against f_b and of f_a against f_b, for training frames
/// `a`, `b` of `clip` with decoded fields `xa`, `xb` (`2 × res²`).
pub(super) fn one_step_l1(clip: &Clip, a: usize, b: usize, xa: &[f32], xb: &[f32]) -> (f64, f64) {
    let res = clip.res as usize;
    let step: Vec<f32> = xb.iter().zip(xa).map(|(q, p)| q - p).collect();
    let (fa, fb) = (planar_image(clip.frame(a), res), planar_image(clip.frame(b), res));
    let l1 = |p: &[f32], q: &[f32]| p.iter().zip(q).map(|(x, y)| f64::from((x - y).abs())).sum::<f64>() / p.len() as f64;
    (l1(&warp_cpu(fa.view(), &step), &fb), l1(&fa, &fb))
}

/// Mean L1 of one-step reconstructions D(fᵢ, xᵢ₊₁ − xᵢ) vs fᵢ₊₁ and of the no-warp baseline
/// fᵢ vs fᵢ₊₁, over consecutive pairs in one segment, split by whether the pair was seen in
/// training. Returns `(seen, held_out)`, each `(pairs, warp_l1, baseline_l1)`.
pub fn evaluate_pairs(model: &Model, clip: &Clip) -> Result<[(usize, f64, f64); 2], ModelError> {
    let res = clip.res as usize;
    let mut acc = [(0usize, 0f64, 0f64); 2];
    let (n, k, hw2) = (clip.len(), model.k(), 2 * res * res);
    // Fields are decoded a chunk of frames at a time (plus the next chunk's first frame), so
    // each frame's field is computed once rather than once per pair it is in.
    const CHUNK: usize = 32;
    let mut fields: Vec<f32> = Vec::new();
    for i in 0..n.saturating_sub(1) {
        if i % CHUNK == 0 {
            let end = (i + CHUNK + 1).min(n);
            fields = model.fields(&model.codes[i * k..end * k])?.flatten_all()?.to_vec1()?;
        }
        if model.meta.segments[i] != model.meta.segments[i + 1] {
            continue;
        }
        if model.meta.is_validation(i) || model.meta.is_validation(i + 1) {
            continue; // picked the decoder: neither seen in training nor a fair held-out pair
        }
        let unseen = model.meta.is_held_out(i) || model.meta.is_held_out(i + 1);
        let j = i % CHUNK;
        let (warp_l1, base_l1) = one_step_l1(clip, i, i + 1, &fields[j * hw2..(j + 1) * hw2], &fields[(j + 1) * hw2..(j + 2) * hw2]);
        let slot = &mut acc[usize::from(unseen)];
        slot.0 += 1;
        slot.1 += warp_l1;
        slot.2 += base_l1;
    }
    for slot in &mut acc {
        if slot.0 > 0 {
            slot.1 /= slot.0 as f64;
            slot.2 /= slot.0 as f64;
        }
    }
    Ok(acc)
}
