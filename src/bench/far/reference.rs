//! `chad bench far`'s reference: the clip's training frames in a PCA space of 64² frames, its
//! scales (the ghost median, the nearest-neighbour distance, the steps), and one sequence's
//! figures against them ([`Scores`]).

use anyhow::Context;
use rayon::prelude::*;

use chad::image_buf::warp_cpu;
use chad::model::pca::Pca;
use chad::pixels;
use chad::synth::flow::{dis_flow, FlowParams};
use chad::synth::metrics;
use chad::video::{mean_abs_diff, Clip};

use super::super::stats::{mean, percentile};

/// The middle value.
pub(super) fn median(v: &[f64]) -> f64 {
    percentile(v, 0.5)
}

/// Side of the frames the PCA space is fitted on.
pub(super) const SMALL: usize = 64;
/// Components of that space.
pub(super) const COMPONENTS: usize = 50;
/// Training frames each in-between is compared with.
pub(super) const CANDIDATES: usize = 4;
/// Real frames are scored against frames at least this many kept frames away.
pub(super) const GHOST_APART: usize = 4;
/// Real frames scored for the clip's ghost median (evenly spaced).
pub(super) const GHOST_SAMPLES: usize = 200;
/// An in-between this close to a real frame (× the median leave-one-out distance) is a near copy.
pub(super) const NEAR_COPY: f64 = 0.5;

/// The clip's reference: every training frame in the PCA space, and the clip's scales.
pub(super) struct Reference<'a> {
    pub(super) clip: &'a Clip,
    pub(super) res: usize,
    pub(super) pca: Pca,
    pub(super) codes: Vec<Vec<f32>>,
    /// Median leave-one-out nearest-neighbour distance in the PCA space.
    pub(super) nn: f64,
    /// Median best aligned MAD of real frames against frames [`GHOST_APART`] away.
    pub(super) ghost: f64,
    pub(super) mean_step: f64,
    pub(super) p99_step: f64,
}

impl<'a> Reference<'a> {
    pub(super) fn new(clip: &'a Clip, res: usize) -> anyhow::Result<Self> {
        let small: Vec<u8> = (0..clip.len()).flat_map(|i| shrink(clip.frame(i), res)).collect();
        let pca = Pca::fit(&small, SMALL * SMALL * 3, COMPONENTS, 1).context("fitting the PCA of 64² frames")?;
        let codes: Vec<Vec<f32>> = small.chunks_exact(SMALL * SMALL * 3).map(|f| pca.encode_u8(f)).collect();
        let n = clip.len();
        let nn: Vec<f64> = (0..n).into_par_iter().map(|i| nearest(&codes, &codes[i], |j| j == i, 1)[0].0).collect();
        let steps: Vec<f64> = (1..n)
            .filter(|&i| clip.segments[i] == clip.segments[i - 1])
            .map(|i| f64::from(mean_abs_diff(clip.frame(i - 1), clip.frame(i))))
            .collect();
        let mut me =
            Self { clip, res, pca, codes, nn: median(&nn), ghost: 1.0, mean_step: mean(&steps), p99_step: percentile(&steps, 0.99) };
        let every = n.div_ceil(GHOST_SAMPLES).max(1);
        let ghosts: Vec<f64> = (0..n)
            .step_by(every)
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|i| me.aligned(clip.frame(i), &|j: usize| j.abs_diff(i) < GHOST_APART).0)
            .collect();
        me.ghost = median(&ghosts);
        Ok(me)
    }

    /// The frame's smallest aligned MAD against its nearest training frames, and its PCA
    /// distance to the nearest, with the training frames `skip` says left out.
    pub(super) fn aligned(&self, frame: &[u8], skip: &(dyn Fn(usize) -> bool + Sync)) -> (f64, f64) {
        let q = self.pca.encode_u8(&shrink(frame, self.res));
        let near = nearest(&self.codes, &q, skip, CANDIDATES);
        let target = pixels::planar_image(frame, self.res);
        let params = FlowParams::opencv_medium();
        let best = near
            .iter()
            .map(|&(_, j)| {
                let source = pixels::planar_image(self.clip.frame(j), self.res);
                let warped = warp_cpu(source.view(), &dis_flow(target.view(), source.view(), &params));
                255.0 * warped.iter().zip(&target).map(|(a, b)| f64::from((a - b).abs())).sum::<f64>() / target.len() as f64
            })
            .fold(f64::INFINITY, f64::min);
        (best, near.first().map_or(f64::INFINITY, |n| n.0))
    }

    /// One sequence's figures (keys at both ends), with the training frames `skip` says left out.
    pub(super) fn score(&self, frames: &[Vec<u8>], skip: &(dyn Fn(usize) -> bool + Sync)) -> Scores {
        let inb = &frames[1..frames.len() - 1];
        let each: Vec<(f64, f64)> = inb.par_iter().map(|f| self.aligned(f, skip)).collect();
        let steps: Vec<f64> = frames.windows(2).map(|w| f64::from(mean_abs_diff(&w[0], &w[1]))).collect();
        let sharp = |f: &[u8]| metrics::sharpness(&pixels::planar(f, self.res), 3, self.res, self.res);
        let keys_sharp = 0.5 * (sharp(&frames[0]) + sharp(&frames[frames.len() - 1]));
        let step = mean(&steps);
        Scores {
            ghost: mean(&each.iter().map(|e| e.0).collect::<Vec<_>>()) / self.ghost,
            realism: mean(&each.iter().map(|e| e.1).collect::<Vec<_>>()) / self.nn,
            near_copy: 100.0 * each.iter().filter(|e| e.1 <= NEAR_COPY * self.nn).count() as f64 / each.len().max(1) as f64,
            step: step / self.mean_step,
            jump: steps.iter().copied().fold(0.0, f64::max) / self.p99_step,
            seam: 0.5 * (steps[0] + steps[steps.len() - 1]) / step.max(1e-9),
            pop: steps[0].max(steps[steps.len() - 1]) / step.max(1e-9),
            sharpness: mean(&inb.iter().map(|f| sharp(f)).collect::<Vec<_>>()) / keys_sharp.max(1e-12),
            ms: 0.0,
        }
    }
}

/// One sequence's figures.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Scores {
    pub(super) ghost: f64,
    pub(super) realism: f64,
    pub(super) near_copy: f64,
    pub(super) step: f64,
    pub(super) jump: f64,
    pub(super) seam: f64,
    pub(super) pop: f64,
    pub(super) sharpness: f64,
    pub(super) ms: f64,
}

pub(super) const COLUMNS: [(&str, &str); 9] = [
    ("ghost", "× clip median"),
    ("realism", "× clip NN distance"),
    ("near_copy", "%"),
    ("step", "× clip mean step"),
    ("jump", "× clip p99 step"),
    ("seam", "× mean step"),
    ("pop", "× mean step"),
    ("sharpness", "ratio to keys"),
    ("ms_per_inbetween", "ms"),
];

impl Scores {
    pub(super) fn values(&self) -> [f64; 9] {
        [self.ghost, self.realism, self.near_copy, self.step, self.jump, self.seam, self.pop, self.sharpness, self.ms]
    }
}

/// An interleaved RGB `res²` frame box-filtered to [`SMALL`]² (nearest pixel when `res` is no
/// multiple of it).
pub(super) fn shrink(frame: &[u8], res: usize) -> Vec<u8> {
    let f = (res / SMALL).max(1);
    let mut out = Vec::with_capacity(SMALL * SMALL * 3);
    for y in 0..SMALL {
        for x in 0..SMALL {
            let (y0, x0) = (y * res / SMALL, x * res / SMALL);
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..f {
                    for dx in 0..f {
                        sum += u32::from(frame[((y0 + dy).min(res - 1) * res + (x0 + dx).min(res - 1)) * 3 + c]);
                    }
                }
                out.push(((sum + (f * f / 2) as u32) / (f * f) as u32) as u8);
            }
        }
    }
    out
}

/// The `count` nearest of `codes` to `q` (distance, index), nearest first, skipping those
/// `skip` says.
pub(super) fn nearest(codes: &[Vec<f32>], q: &[f32], skip: impl Fn(usize) -> bool, count: usize) -> Vec<(f64, usize)> {
    let mut d: Vec<(f64, usize)> = codes
        .iter()
        .enumerate()
        .filter(|(j, _)| !skip(*j))
        .map(|(j, c)| (c.iter().zip(q).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>().sqrt(), j))
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0));
    d.truncate(count);
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shrinking_a_constant_frame_keeps_it_and_averages_blocks() {
        let res = 128;
        let flat = vec![77u8; res * res * 3];
        assert!(shrink(&flat, res).iter().all(|&v| v == 77));
        // Alternating columns of 0 and 200 average to 100 in each 2×2 block.
        let stripes: Vec<u8> = (0..res * res).flat_map(|p| [if p % 2 == 0 { 0 } else { 200 }; 3]).collect();
        assert!(shrink(&stripes, res).iter().all(|&v| v == 100));
    }

    #[test]
    fn nearest_codes_skip_what_they_are_told_and_come_nearest_first() {
        assert_eq!(
            nearest(&[vec![0.0], vec![3.0], vec![1.0]], &[0.9], |j| j == 2, 2),
            vec![(0.9f32 as f64, 0), ((3.0 - 0.9f32) as f64, 1)]
        );
    }
}
