//! Flow distillation: dense optical flow (DIS) between consecutive training frames as a target
//! for the learned step x(z_{i+1}) − x(z_i), so that the field learns the clip's motion rather
//! than whatever lowers the one-pixel L1 of the warp loss.
//!
//! Direction: backward-warping frame i into frame i + 1, f_{i+1}(p) ≈ f_i(p + u(p)), needs the
//! flow from i + 1 to i, `u = dis_flow(f_{i+1}, f_i)`. A pixel is trusted when the
//! forward–backward check passes: with F_f that flow and F_b the flow from i to i + 1,
//! |F_f + F_b(p + F_f)|² < 0.01·(|F_f|² + |F_b(p + F_f)|²) + 0.5 (Sundaram et al. 2010).
//!
//! Targets live at the decoder's native field resolution (the field is smooth by construction):
//! each cell holds the mean of the trusted flows in it and a weight, the trusted fraction. The
//! loss is the robust L1 √(e² + 0.001²) per component, weighted and averaged. Targets are
//! computed once per clip (two threads) and cached beside the checkpoint.

use std::path::{Path, PathBuf};

use candle_core::{Device, Result as CandleResult, Tensor};

use crate::hash::fingerprint;
use crate::image_buf::PlanarRef;
use crate::model::ModelError;
use crate::pixels::planar;
use crate::synth::flow::{consistent, dis_flow_pair, FlowParams};
use crate::video::Clip;

/// Robust L1's ε (pixels).
const EPS: f64 = 0.001;
/// Flows are computed at no more than this resolution: a larger clip is box-averaged down by a
/// power of two first and its flow scaled back up. The targets are means over cells of
/// `res / field_res` pixels (8 × 8 at 256²), which the finer flow does not change, and a 256²
/// pair costs a quarter of the time at 128².
const FLOW_MAX_RES: usize = 128;

/// The resolution flows are computed at for a `res²` clip and `field_res²` targets.
fn flow_res(res: usize, field_res: usize, max_res: usize) -> usize {
    let mut r = res;
    while r > max_res && r.is_multiple_of(2) && (r / 2).is_multiple_of(field_res.max(1)) {
        r /= 2;
    }
    r
}

/// A planar `c × res²` image box-averaged down by `s` (which divides `res`); `s = 1` returns it as is.
fn shrink(img: Vec<f32>, c: usize, res: usize, s: usize) -> Vec<f32> {
    if s == 1 {
        return img;
    }
    let r = res / s;
    let mut out = vec![0f32; c * r * r];
    let k = 1.0 / (s * s) as f32;
    for ch in 0..c {
        let (src, dst) = (&img[ch * res * res..(ch + 1) * res * res], &mut out[ch * r * r..(ch + 1) * r * r]);
        for y in 0..res {
            for x in 0..res {
                dst[(y / s) * r + x / s] += src[y * res + x] * k;
            }
        }
    }
    out
}

/// Flow targets for every consecutive pair `i → i + 1` of a clip, at `field_res²`: `flows` is
/// `(n − 1) × 2 × field_res²` (pixels of the full-resolution frame), `weights` is
/// `(n − 1) × field_res²` in [0, 1] (0 for pairs not trained on or across segments).
#[derive(Debug, Clone, PartialEq)]
pub struct FlowTargets {
    pub field_res: usize,
    pub flows: Vec<f32>,
    pub weights: Vec<f32>,
}

/// Averages a full-resolution flow over the trusted pixels of each `block × block` cell.
/// Returns (flow `2 × cells`, weight = trusted fraction per cell).
fn pool(flow: &[f32], trusted: &[bool], res: usize, field_res: usize) -> (Vec<f32>, Vec<f32>) {
    let block = res / field_res;
    let (hw, cells) = (res * res, field_res * field_res);
    let mut out = vec![0f32; 2 * cells];
    let mut weight = vec![0f32; cells];
    for y in 0..res {
        for x in 0..res {
            let p = y * res + x;
            if trusted[p] {
                let c = (y / block) * field_res + x / block;
                out[c] += flow[p];
                out[cells + c] += flow[hw + p];
                weight[c] += 1.0;
            }
        }
    }
    for c in 0..cells {
        if weight[c] > 0.0 {
            out[c] /= weight[c];
            out[cells + c] /= weight[c];
        }
        weight[c] /= (block * block) as f32;
    }
    (out, weight)
}

/// One pair's index, pooled flow and weights.
type PairTarget = (usize, Vec<f32>, Vec<f32>);

/// The pooled target and weights of pair `i → i + 1`, the flow computed at `r²` (in pixels of
/// the clip's resolution; the forward–backward check at `r²`).
fn pair_target(clip: &Clip, i: usize, field_res: usize, r: usize, params: &FlowParams) -> (Vec<f32>, Vec<f32>) {
    let res = clip.res as usize;
    let s = res / r;
    let (f0, f1) = (shrink(planar(clip.frame(i), res), 3, res, s), shrink(planar(clip.frame(i + 1), res), 3, res, s));
    let (ff, fb) = dis_flow_pair(PlanarRef::new(&f1, 3, r, r), PlanarRef::new(&f0, 3, r, r), params);
    let (mut flow, weight) = pool(&ff, &consistent(&ff, &fb, r, r), r, field_res);
    flow.iter_mut().for_each(|v| *v *= s as f32);
    (flow, weight)
}

impl FlowTargets {
    /// Computes the targets of every pair `i → i + 1` with `used(i) && used(i + 1)` in one
    /// segment, on up to `threads` threads. Pairs that cannot be distilled get weight 0.
    pub fn compute(clip: &Clip, field_res: usize, used: &(dyn Fn(usize) -> bool + Sync), threads: usize) -> Self {
        Self::compute_at(clip, field_res, used, threads, FLOW_MAX_RES)
    }

    fn compute_at(clip: &Clip, field_res: usize, used: &(dyn Fn(usize) -> bool + Sync), threads: usize, max_res: usize) -> Self {
        let (n, cells) = (clip.len(), field_res * field_res);
        let r = flow_res(clip.res as usize, field_res, max_res);
        let pairs = n.saturating_sub(1);
        let mut flows = vec![0f32; pairs * 2 * cells];
        let mut weights = vec![0f32; pairs * cells];
        let wanted: Vec<usize> = (0..pairs).filter(|&i| used(i) && used(i + 1) && clip.segments[i] == clip.segments[i + 1]).collect();
        let params = FlowParams::default();
        let threads = threads.max(1);
        let results: Vec<Vec<PairTarget>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let (wanted, params) = (&wanted, &params);
                    s.spawn(move || {
                        wanted
                            .iter()
                            .skip(t)
                            .step_by(threads)
                            .map(|&i| {
                                let (f, w) = pair_target(clip, i, field_res, r, params);
                                (i, f, w)
                            })
                            .collect()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))).collect()
        });
        for (i, f, w) in results.into_iter().flatten() {
            flows[i * 2 * cells..(i + 1) * 2 * cells].copy_from_slice(&f);
            weights[i * cells..(i + 1) * cells].copy_from_slice(&w);
        }
        Self { field_res, flows, weights }
    }

    /// The targets and weights of the pairs inside a window of frames `start..start + len`, as
    /// tensors `(len − 1, 2, r, r)` and `(len − 1, 1, r, r)`.
    pub fn window(&self, start: usize, len: usize) -> CandleResult<(Tensor, Tensor)> {
        let (r, cells, m) = (self.field_res, self.field_res * self.field_res, len.saturating_sub(1));
        let flows = Tensor::from_slice(&self.flows[start * 2 * cells..(start + m) * 2 * cells], (m, 2, r, r), &Device::Cpu)?;
        let weights = Tensor::from_slice(&self.weights[start * cells..(start + m) * cells], (m, 1, r, r), &Device::Cpu)?;
        Ok((flows, weights))
    }

    /// The share of pairs with any trusted target.
    pub fn coverage(&self) -> f64 {
        let cells = self.field_res * self.field_res;
        let pairs = self.weights.len() / cells.max(1);
        let covered = self.weights.chunks(cells.max(1)).filter(|w| w.iter().any(|&v| v > 0.0)).count();
        covered as f64 / pairs.max(1) as f64
    }

    /// The cache file beside a checkpoint.
    pub fn cache_path(model_path: &Path) -> PathBuf {
        let mut s = model_path.as_os_str().to_owned();
        s.push(".flows");
        PathBuf::from(s)
    }

    /// What identifies the clip and resolution the targets belong to.
    /// (Targets of a clip larger than [`FLOW_MAX_RES`] carry the flow resolution too: caches
    /// written before flows were computed at a reduced size are recomputed.)
    fn key(clip: &Clip, field_res: usize) -> u64 {
        let hashes: Vec<u8> = (0..clip.len()).flat_map(|i| fingerprint(clip.frame(i)).to_le_bytes()).collect();
        let res = clip.res as usize;
        let r = flow_res(res, field_res, FLOW_MAX_RES);
        let reduced = if r == res { 0 } else { (r as u64).rotate_left(48) };
        fingerprint(&hashes) ^ (field_res as u64).rotate_left(32) ^ reduced
    }

    /// Loads cached targets for `clip`, or `None` when the file is missing or belongs to
    /// another clip or resolution.
    pub fn load(path: &Path, clip: &Clip, field_res: usize) -> Option<Self> {
        let bytes = std::fs::read(path).ok()?;
        let (head, rest) = bytes.split_at_checked(MAGIC.len() + 8)?;
        if &head[..MAGIC.len()] != MAGIC || head[MAGIC.len()..] != Self::key(clip, field_res).to_le_bytes() {
            return None;
        }
        let values: Vec<f32> = rest.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        let cells = field_res * field_res;
        let pairs = clip.len().saturating_sub(1);
        if values.len() != pairs * 3 * cells {
            return None;
        }
        let (flows, weights) = values.split_at(pairs * 2 * cells);
        Some(Self { field_res, flows: flows.to_vec(), weights: weights.to_vec() })
    }

    /// Writes the cache atomically.
    pub fn save(&self, path: &Path, clip: &Clip) -> Result<(), ModelError> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend(Self::key(clip, self.field_res).to_le_bytes());
        bytes.extend(self.flows.iter().chain(&self.weights).flat_map(|v| v.to_le_bytes()));
        Ok(crate::fs::write_atomic(path, &bytes)?)
    }
}

const MAGIC: &[u8] = b"CHADFLOW1\n";

/// The distillation loss of a window: `steps` `(m, 2, r, r)` = x(z_{i+1}) − x(z_i) at the
/// native field resolution, against the targets: Σ w·√(e² + ε²) over both components ÷ 2Σ w.
pub fn loss(steps: &Tensor, targets: &Tensor, weights: &Tensor) -> CandleResult<Tensor> {
    let e = (steps - targets)?;
    let robust = (e.sqr()? + EPS * EPS)?.sqrt()?;
    let total = robust.broadcast_mul(weights)?.sum_all()?;
    let norm = (weights.sum_all()? * 2.0)? + 1e-6;
    total / norm?
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_averages_trusted_pixels_only() {
        let res = 4;
        let mut flow = vec![0f32; 2 * res * res];
        flow[0] = 4.0; // x at (0, 0)
        flow[1] = 2.0; // x at (0, 1)
        let mut trusted = vec![true; res * res];
        trusted[4] = false; // (1, 0)
        let (out, weight) = pool(&flow, &trusted, res, 2);
        assert!((out[0] - 2.0).abs() < 1e-6, "{out:?}"); // (4 + 2 + 0) / 3
        assert!((weight[0] - 0.75).abs() < 1e-6 && (weight[1] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn loss_is_robust_l1_and_weighted() {
        let steps = Tensor::from_slice(&[1.0f32, 3.0, 0.0, 0.0], (1, 2, 1, 2), &Device::Cpu).unwrap();
        let target = Tensor::zeros((1, 2, 1, 2), candle_core::DType::F32, &Device::Cpu).unwrap();
        let w = Tensor::from_slice(&[1.0f32, 0.0], (1, 1, 1, 2), &Device::Cpu).unwrap();
        let l = loss(&steps, &target, &w).unwrap().to_scalar::<f32>().unwrap();
        // Only the first cell counts: (√(1 + ε²) + √(0 + ε²)) / 2.
        let want = ((1.0 + EPS * EPS).sqrt() + EPS) / 2.0;
        assert!((f64::from(l) - want).abs() < 1e-5, "{l} vs {want}");
    }

    #[test]
    fn targets_of_a_moving_blob_point_back_along_the_motion_and_cache_round_trips() {
        // A bright square moving 2 px right per frame: backward-warping frame i into i + 1
        // samples 2 px to the left, so the target x component is about −2 where it is trusted.
        let res = 32;
        let frames: Vec<u8> = (0..3)
            .flat_map(|i| {
                let mut px = vec![30u8; res * res * 3];
                for y in 10..22 {
                    for x in 8 + 2 * i..20 + 2 * i {
                        let v = (120 + 10 * ((x - 2 * i) % 4) + 8 * (y % 3)) as u8;
                        px[(y * res + x) * 3..(y * res + x) * 3 + 3].fill(v);
                    }
                }
                px
            })
            .collect();
        let clip = Clip::in_memory(res as u32, frames, "blob");
        let t = FlowTargets::compute(&clip, 8, &|_| true, 2);
        let cells = 64;
        // Cells well inside the square (rows 3–4, columns 3–4 of 8).
        for c in [3 * 8 + 3, 3 * 8 + 4, 4 * 8 + 3, 4 * 8 + 4] {
            assert!(t.weights[c] > 0.5, "cell {c} untrusted: {}", t.weights[c]);
            assert!((t.flows[c] + 2.0).abs() < 0.5, "cell {c}: x {}", t.flows[c]);
            assert!(t.flows[cells + c].abs() < 0.5, "cell {c}: y {}", t.flows[cells + c]);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.chad.flows");
        t.save(&path, &clip).unwrap();
        assert_eq!(FlowTargets::load(&path, &clip, 8).as_ref(), Some(&t));
        assert_eq!(FlowTargets::load(&path, &clip, 16), None);
        // The same clip with its flows computed at half size: targets still in pixels of the
        // clip (≈ −2), and close to the full-size ones where both are trusted.
        let half = FlowTargets::compute_at(&clip, 8, &|_| true, 2, 16);
        for c in [3 * 8 + 3, 3 * 8 + 4, 4 * 8 + 3, 4 * 8 + 4] {
            assert!(half.weights[c] > 0.5, "cell {c} untrusted at half size: {}", half.weights[c]);
            assert!((half.flows[c] + 2.0).abs() < 0.5, "cell {c} at half size: x {}", half.flows[c]);
            assert!(half.flows[cells + c].abs() < 0.5, "cell {c} at half size: y {}", half.flows[cells + c]);
        }
        assert_ne!(half, t);
    }

    #[test]
    fn flows_are_computed_at_most_at_128_by_whole_halvings() {
        assert_eq!(flow_res(128, 32, FLOW_MAX_RES), 128);
        assert_eq!(flow_res(256, 32, FLOW_MAX_RES), 128);
        assert_eq!(flow_res(512, 32, FLOW_MAX_RES), 128);
        // Never below the field, and only by halvings that keep whole cells.
        assert_eq!(flow_res(256, 256, FLOW_MAX_RES), 256);
        assert_eq!(flow_res(96, 32, 32), 96);
        // Box averaging by 2 of a 4² ramp: each output is the mean of its 2 × 2 block.
        let img: Vec<f32> = (0..16).map(|v| v as f32).collect();
        assert_eq!(shrink(img, 1, 4, 2), vec![2.5, 4.5, 10.5, 12.5]);
    }
}
