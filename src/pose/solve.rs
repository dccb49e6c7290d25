//! The pose solver: the code z whose field carries each handle's point where the artist put it,
//! kept near the clip's codes by a soft-minimum prior.
//!
//! Handles go from a point `from` (q) of the reference frame to a target `to` (p). The posed
//! frame is `D(f_ref, u_z)` with `u_z = x(z) − x(z_ref)` and `D(f, u)(p) = f(p + u(p))`, so it
//! shows q at p when `p + u_z(p) = q`. The solver minimises
//! `Σ_k ‖p_k + u_z(p_k) − q_k‖² + w · prior(z)` over z (Adam on z only, warm-started at z_ref,
//! through candle's autograd). The full-resolution field is a fixed linear function of the
//! decoder's low-resolution output (bilinear upsampling, then bilinear sampling at p_k), so
//! the field at the handles is one small matrix product with a sampling matrix built once per
//! solve, never the whole upsampled field. `prior(z) = −τ log Σ_j exp(−d_j / τ)`, with d_j the
//! squared distance to training code j in units of the clip's typical nearest-neighbour
//! distance: about the distance to the nearest code, smooth, and zero gradient only on the data.

use candle_core::{Device, Tensor, Var};

use super::{Handle, PoseError, MAX_HANDLES};
use crate::model::upsample::bilinear_matrix;
use crate::model::Model;

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveParams {
    /// Weight of the prior, in squared pixels per squared nearest-neighbour distance.
    pub prior_weight: f32,
    /// Temperature of the soft minimum (in squared nearest-neighbour distances).
    pub temperature: f32,
    /// Adam steps at most.
    pub max_steps: usize,
    /// Adam's learning rate on the scaled code (components of unit scale).
    pub lr: f64,
    /// The solve has converged when the loss fell by less than this fraction over the last
    /// [`WINDOW`] steps.
    pub tolerance: f32,
}

impl Default for SolveParams {
    fn default() -> Self {
        Self { prior_weight: 1.0, temperature: 1.0, max_steps: 300, lr: 0.05, tolerance: 2e-3 }
    }
}

/// Steps over which convergence is judged.
pub const WINDOW: usize = 10;

/// A solved pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The code (unscaled PCA coordinates, like the model's codes).
    pub code: Vec<f32>,
    /// Distance of each handle's point from its target before (at z_ref) and after, in pixels.
    pub before: Vec<f32>,
    pub after: Vec<f32>,
    /// Adam steps taken.
    pub steps: usize,
    /// The prior at the solution (squared nearest-neighbour distances, soft minimum).
    pub prior: f32,
}

impl Solution {
    pub fn mean_before(&self) -> f32 {
        mean(&self.before)
    }
    pub fn mean_after(&self) -> f32 {
        mean(&self.after)
    }
}

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

/// What the solver keeps of a model between solves: the scaled training codes and their typical
/// nearest-neighbour distance.
pub struct Poser<'m> {
    model: &'m Model,
    codes: Tensor,
    /// Squared typical nearest-neighbour distance of the scaled codes.
    scale2: f32,
}

impl<'m> Poser<'m> {
    /// Prepares the prior of `model`: its training codes (held-out frames excluded) and the
    /// median distance from a code to its nearest neighbour (over up to 256 codes).
    pub fn new(model: &'m Model) -> Result<Self, PoseError> {
        let k = model.k();
        let n = model.codes.len() / k.max(1);
        let inv = 1.0 / model.meta.z_scale;
        let kept: Vec<usize> = (0..n).filter(|&i| !model.meta.is_held_out(i)).collect();
        if kept.is_empty() {
            return Err(PoseError::NoCodes);
        }
        let scaled: Vec<f32> = kept.iter().flat_map(|&i| model.code(i).iter().map(move |&c| c * inv)).collect();
        let step = (kept.len() / 256).max(1);
        let mut nn: Vec<f32> = (0..kept.len())
            .step_by(step)
            .filter_map(|a| {
                let za = &scaled[a * k..(a + 1) * k];
                (0..kept.len())
                    .filter(|&b| b != a)
                    .map(|b| za.iter().zip(&scaled[b * k..(b + 1) * k]).map(|(x, y)| (x - y) * (x - y)).sum::<f32>())
                    .min_by(f32::total_cmp)
            })
            .collect();
        nn.sort_by(f32::total_cmp);
        let scale2 = nn.get(nn.len() / 2).copied().filter(|d| *d > 1e-12).unwrap_or(1.0);
        let codes = Tensor::from_vec(scaled, (kept.len(), k), &Device::Cpu)?;
        Ok(Self { model, codes, scale2 })
    }

    /// Solves for the code that moves `handles` from `z_ref`. No handles: `z_ref` itself.
    ///
    /// # Errors
    /// [`PoseError`] for handles outside the frame, a zero-length drag, too many handles, a code
    /// of the wrong length, a non-finite loss, or no convergence within `max_steps`.
    pub fn solve(&self, z_ref: &[f32], handles: &[Handle], params: &SolveParams) -> Result<Solution, PoseError> {
        let model = self.model;
        let k = model.k();
        if z_ref.len() != k {
            return Err(PoseError::CodeLength { found: z_ref.len(), expected: k });
        }
        let res = model.meta.res();
        let handles: Vec<Handle> = handles.iter().map(Handle::solved).collect();
        let handles = &handles[..];
        check_handles(handles, res)?;
        let before: Vec<f32> = handles.iter().map(|h| h.length()).collect();
        if handles.is_empty() {
            return Ok(Solution { code: z_ref.to_vec(), before, after: Vec::new(), steps: 0, prior: self.prior_value(z_ref)? });
        }
        let dev = Device::Cpu;
        let fr = model.meta.decoder.field_res;
        let sample = Tensor::from_vec(sampling_matrix(handles, res, fr), (fr * fr, handles.len()), &dev)?;
        let scale = f64::from(model.meta.z_scale);
        let z0 = (Tensor::from_slice(z_ref, (1, k), &dev)? / scale)?;
        // Field at the handles: (2, K) = low field (2, fr²) · S (fr², K).
        let at_handles = |z: &Tensor| -> candle_core::Result<Tensor> { model.decoder.forward_low(z)?.reshape((2, fr * fr))?.matmul(&sample) };
        let reference = at_handles(&z0)?;
        // c_k = p_k − x_ref(p_k) − q_k, so the residual is x(z)(p_k) + c_k.
        let (p, q): (Vec<f32>, Vec<f32>) = (
            [handles.iter().map(|h| h.to[0]).collect::<Vec<_>>(), handles.iter().map(|h| h.to[1]).collect()].concat(),
            [handles.iter().map(|h| h.from[0]).collect::<Vec<_>>(), handles.iter().map(|h| h.from[1]).collect()].concat(),
        );
        let offset = ((Tensor::from_vec(p, (2, handles.len()), &dev)? - Tensor::from_vec(q, (2, handles.len()), &dev)?)? - &reference)?;
        let z = Var::from_tensor(&z0)?;
        let mut adam = crate::model::adam::Adam::new(vec![("z".into(), z.clone())], params.lr)?;
        let w = f64::from(params.prior_weight);
        let mut losses: Vec<f32> = Vec::with_capacity(params.max_steps);
        let mut converged = false;
        for step in 0..params.max_steps {
            let residual = (at_handles(z.as_tensor())? + &offset)?;
            let data = residual.sqr()?.sum_all()?;
            let loss = (data + (self.prior(z.as_tensor(), params.temperature)? * w)?)?;
            let value = loss.to_scalar::<f32>()?;
            if !value.is_finite() {
                return Err(PoseError::NonFinite { step });
            }
            losses.push(value);
            if losses.len() > WINDOW {
                let old = losses[losses.len() - 1 - WINDOW];
                if old - value <= params.tolerance * old.abs().max(1e-6) {
                    converged = true;
                    break;
                }
            }
            // Linear decay to a tenth over the step limit, so the last steps settle.
            adam.lr = params.lr * (1.0 - 0.9 * step as f64 / params.max_steps as f64);
            adam.apply(&loss.backward()?)?;
        }
        if !converged {
            return Err(PoseError::NotConverged { steps: params.max_steps, loss: losses.last().copied().unwrap_or(f32::NAN) });
        }
        let residual: Vec<Vec<f32>> = (at_handles(z.as_tensor())? + &offset)?.to_vec2()?;
        let after = (0..handles.len()).map(|i| residual[0][i].hypot(residual[1][i])).collect();
        let code: Vec<f32> = (z.as_tensor() * scale)?.flatten_all()?.to_vec1()?;
        let prior = self.prior_value(&code)?;
        Ok(Solution { code, before, after, steps: losses.len(), prior })
    }

    /// Soft minimum of the squared distances from scaled code `z` (1, k) to the training codes,
    /// in squared nearest-neighbour distances.
    fn prior(&self, z: &Tensor, temperature: f32) -> candle_core::Result<Tensor> {
        let tau = f64::from(temperature.max(1e-3));
        let d = (self.codes.broadcast_sub(z)?.sqr()?.sum(1)? / f64::from(self.scale2))?;
        // −τ log Σ exp(−d/τ), shifted by the (constant) minimum for stability.
        let m = d.min(0)?.detach();
        let soft = ((d.broadcast_sub(&m)? / -tau)?.exp()?.sum_all()?.log()? * -tau)?;
        soft + m
    }

    fn prior_value(&self, code: &[f32]) -> Result<f32, PoseError> {
        let z = (Tensor::from_slice(code, (1, code.len()), &Device::Cpu)? / f64::from(self.model.meta.z_scale))?;
        Ok(self.prior(&z, SolveParams::default().temperature)?.to_scalar::<f32>()?)
    }
}

/// Checks handles against the frame and the limits.
pub fn check_handles(handles: &[Handle], res: usize) -> Result<(), PoseError> {
    if handles.len() > MAX_HANDLES {
        return Err(PoseError::TooMany { count: handles.len() });
    }
    let inside = |v: [f32; 2]| v.iter().all(|c| c.is_finite() && *c >= 0.0 && *c <= (res - 1) as f32);
    for (i, h) in handles.iter().enumerate() {
        for v in [h.from, h.to] {
            if !inside(v) {
                return Err(PoseError::Outside { index: i, x: v[0], y: v[1], res });
            }
        }
        if !h.pinned && h.length() < 1e-3 {
            return Err(PoseError::ZeroLength { index: i, x: h.from[0], y: h.from[1] });
        }
    }
    Ok(())
}

/// `(fr², K)`: column k samples the full-resolution field at handle k's target the way the warp
/// samples (bilinear, positions clamped) after the decoder's bilinear upsampling from `fr²`.
pub fn sampling_matrix(handles: &[Handle], res: usize, fr: usize) -> Vec<f32> {
    let up = bilinear_matrix(res, fr);
    let n = handles.len();
    let mut s = vec![0f32; fr * fr * n];
    for (k, h) in handles.iter().enumerate() {
        let px = h.to[0].clamp(0.0, (res - 1) as f32);
        let py = h.to[1].clamp(0.0, (res - 1) as f32);
        let x0 = px.floor().clamp(0.0, (res - 2) as f32);
        let y0 = py.floor().clamp(0.0, (res - 2) as f32);
        let (wx, wy) = (px - x0, py - y0);
        let (x0, y0) = (x0 as usize, y0 as usize);
        for (i, wi) in [(y0, 1.0 - wy), (y0 + 1, wy)] {
            for (j, wj) in [(x0, 1.0 - wx), (x0 + 1, wx)] {
                for a in 0..fr {
                    let ra = up[i * fr + a];
                    if ra == 0.0 {
                        continue;
                    }
                    for b in 0..fr {
                        s[(a * fr + b) * n + k] += wi * wj * ra * up[j * fr + b];
                    }
                }
            }
        }
    }
    s
}
