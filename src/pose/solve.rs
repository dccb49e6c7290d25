//! The pose solver: the code z whose field carries each handle's point where the artist put it,
//! kept near the clip's codes by a soft-minimum prior.
//!
//! Handles go from a point `from` (q) of the reference frame to a target `to` (p). The posed
//! frame is `D(f_ref, u_z)` with `u_z = x(z) − x(z_ref)` and `D(f, u)(p) = f(p + u(p))`, so it
//! shows q at p when `p + u_z(p) = q`. The solver minimises
//! `E(z) = Σ_k ‖p_k + u_z(p_k) − q_k‖² + w · prior(z)` over z, warm-started at z_ref.
//!
//! - The full-resolution field is a fixed linear function of the decoder's low-resolution
//!   output (bilinear upsampling, then bilinear sampling at p_k), so the field at the handles is
//!   one small matrix product with a sampling matrix built once per solve ([`sampling_matrix`]).
//! - `prior(z) = −τ log Σ_j exp(−d_j / τ)`, d_j the squared distance to training code j in
//!   units of the clip's median nearest-neighbour distance: about the squared distance to the
//!   nearest code, smooth, and flat only on the data.
//! - The minimiser is Levenberg–Marquardt on this least-squares problem (the residuals are the
//!   2K handle coordinates): the Jacobian of the residuals comes from candle's autograd, all
//!   2K rows from one forward pass and one batched vector–Jacobian product through the decoder
//!   ([`crate::model::Decoder::vjp_low`]: no weight gradients), and is then kept up to date by Broyden's rank-one updates
//!   from each step's forward pass, recomputed exactly only when a step fails. The prior enters
//!   with its exact gradient and the Gauss–Newton part of its Hessian (2w/σ²·I), and the damped
//!   normal equations are solved in the 2K-dimensional dual (Woodbury), never in |Z|
//!   dimensions. A few exact Jacobians and a few dozen decoder forward passes per solve, where
//!   first-order methods (Adam) needed hundreds of forward and backward passes.

use candle_core::{Device, Tensor};

use super::{Handle, PoseError, MAX_HANDLES};
use crate::image_buf::resample::bilinear_matrix;
use crate::model::Model;

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveParams {
    /// Weight of the prior, in squared pixels per squared nearest-neighbour distance.
    pub prior_weight: f32,
    /// Temperature of the soft minimum (in squared nearest-neighbour distances).
    pub temperature: f32,
    /// Decoder forward passes (steps tried) at most.
    pub max_steps: usize,
    /// The solve has converged when an accepted step lowers E by less than this fraction (or
    /// by less than a thousandth of a squared pixel).
    pub tolerance: f32,
}

impl Default for SolveParams {
    fn default() -> Self {
        Self { prior_weight: 0.3, temperature: 1.0, max_steps: 60, tolerance: 3e-4 }
    }
}

/// A step that lowers E by less than this (squared pixels) ends the solve: a thousandth of a
/// pixel², far below what shows.
const ABS_TOLERANCE: f32 = 1e-3;

/// A solved pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The code (unscaled PCA coordinates, like the model's codes).
    pub code: Vec<f32>,
    /// Distance of each handle's point from its target before (at z_ref) and after, in pixels.
    pub before: Vec<f32>,
    pub after: Vec<f32>,
    /// Steps tried (decoder forward passes after the first).
    pub steps: usize,
    /// Exact Jacobians computed.
    pub jacobians: usize,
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

/// What the solver keeps of a model between solves: the scaled training codes and their
/// typical nearest-neighbour distance.
pub struct Poser<'m> {
    model: &'m Model,
    /// Scaled training codes, row-major (held-out frames excluded).
    codes: Vec<f32>,
    /// Squared typical nearest-neighbour distance of the scaled codes.
    scale2: f32,
}

/// The pieces of one solve: handles' sampling matrix and the constant part of the residuals.
struct Problem<'a> {
    sample: Tensor,
    /// The rows of the Jacobian as cotangents of the low field: `(2K, 2, fr, fr)`.
    cotangents: Tensor,
    /// `p − q − x_ref(p)`, channel-major (2K).
    offset: Vec<f32>,
    n: usize,
    params: &'a SolveParams,
}

impl<'m> Poser<'m> {
    /// Prepares the prior of `model`: its training codes (held-out frames excluded) and the
    /// median distance from a code to its nearest neighbour (over about 64 codes).
    ///
    /// # Errors
    /// [`PoseError::NoCodes`] for a model without training codes; decoder failures.
    pub fn new(model: &'m Model) -> Result<Self, PoseError> {
        let k = model.k();
        let n = model.codes.len() / k.max(1);
        let inv = 1.0 / model.meta.z_scale;
        let kept: Vec<usize> = (0..n).filter(|&i| !model.meta.is_held_out(i)).collect();
        if kept.is_empty() {
            return Err(PoseError::NoCodes);
        }
        let codes: Vec<f32> = kept.iter().flat_map(|&i| model.code(i).iter().map(move |&c| c * inv)).collect();
        let step = (kept.len() / 64).max(1);
        let mut nn: Vec<f32> = (0..kept.len())
            .step_by(step)
            .filter_map(|a| {
                (0..kept.len())
                    .filter(|&b| b != a)
                    .map(|b| sq(&codes[a * k..(a + 1) * k], &codes[b * k..(b + 1) * k]))
                    .min_by(f32::total_cmp)
            })
            .collect();
        nn.sort_by(f32::total_cmp);
        let scale2 = nn.get(nn.len() / 2).copied().filter(|d| *d > 1e-12).unwrap_or(1.0);
        Ok(Self { model, codes, scale2 })
    }

    /// The model this poser solves for.
    pub fn model(&self) -> &'m Model {
        self.model
    }

    /// Solves for the code that moves `handles` from `z_ref`. No handles: `z_ref` itself.
    ///
    /// # Errors
    /// [`PoseError`] for handles outside the frame, a zero-length drag, too many handles, a code
    /// of the wrong length, a non-finite residual, or no convergence within `max_steps`.
    pub fn solve(&self, z_ref: &[f32], handles: &[Handle], params: &SolveParams) -> Result<Solution, PoseError> {
        let model = self.model;
        let k = model.k();
        if z_ref.len() != k {
            return Err(PoseError::CodeLength { found: z_ref.len(), expected: k });
        }
        let res = model.meta.res();
        let handles: Vec<Handle> = handles.iter().map(Handle::solved).collect();
        check_handles(&handles, res)?;
        let before: Vec<f32> = handles.iter().map(Handle::length).collect();
        let scale = model.meta.z_scale;
        let z0: Vec<f32> = z_ref.iter().map(|c| c / scale).collect();
        if handles.is_empty() {
            return Ok(Solution {
                code: z_ref.to_vec(),
                before,
                after: Vec::new(),
                steps: 0,
                jacobians: 0,
                prior: self.prior(&z0, params.temperature).0,
            });
        }
        let fr = model.meta.decoder.field_res;
        let nh = handles.len();
        let s = sampling_matrix(&handles, res, fr);
        let cells = fr * fr;
        let mut rows = vec![0f32; 2 * nh * 2 * cells];
        for i in 0..2 * nh {
            let (c, h) = (i / nh, i % nh);
            for cell in 0..cells {
                rows[(i * 2 + c) * cells + cell] = s[cell * nh + h];
            }
        }
        let cotangents = Tensor::from_vec(rows, (2 * nh, 2, fr, fr), &Device::Cpu)?;
        let sample = Tensor::from_vec(s, (cells, nh), &Device::Cpu)?;
        let mut problem = Problem { sample, cotangents, offset: vec![0.0; 2 * nh], n: 2 * nh, params };
        let reference = self.residuals(&problem, &z0)?;
        problem.offset = (0..2 * nh)
            .map(|i| {
                let (c, h) = (i / nh, i % nh);
                handles[h].to[c] - handles[h].from[c] - reference[i]
            })
            .collect();
        let (z, steps, jacobians) = self.minimise(&problem, z0)?;
        let r = self.residuals(&problem, &z)?;
        let after = (0..nh).map(|h| r[h].hypot(r[nh + h])).collect();
        Ok(Solution {
            code: z.iter().map(|c| c * scale).collect(),
            before,
            after,
            steps,
            jacobians,
            prior: self.prior(&z, params.temperature).0,
        })
    }

    /// Levenberg–Marquardt from `z` (scaled): returns the code, the steps tried and the exact
    /// Jacobians computed.
    fn minimise(&self, pb: &Problem, mut z: Vec<f32>) -> Result<(Vec<f32>, usize, usize), PoseError> {
        let (n, k) = (pb.n, z.len());
        let w = pb.params.prior_weight;
        let tau = pb.params.temperature;
        let energy = |r: &[f32], prior: f32| r.iter().map(|v| v * v).sum::<f32>() + w * prior;
        let (mut r, mut jac) = self.jacobian(pb, &z)?;
        let mut jacobians = 1;
        let (prior, mut prior_grad) = self.prior(&z, tau);
        let mut e = energy(&r, prior);
        let mut mu = 1e-3 * (0..n * k).map(|i| jac[i] * jac[i]).sum::<f32>() / n as f32;
        let mut fresh = true;
        let mut failures = 0;
        for step in 1..=pb.params.max_steps {
            // (JᵀJ + αI) δ = −g, α = w/σ²·(GN part of the prior) + μ, g = Jᵀr + (w/2)∇prior.
            let alpha = w / self.scale2 + mu;
            let g: Vec<f32> = (0..k).map(|c| (0..n).map(|i| jac[i * k + c] * r[i]).sum::<f32>() + 0.5 * w * prior_grad[c]).collect();
            let delta = damped_step(&jac, &g, n, k, alpha);
            // The Gauss–Newton model's predicted decrease, −gᵀδ + μ‖δ‖²: when even the model
            // expects (next to) nothing, this is the minimum.
            let predicted = -g.iter().zip(&delta).map(|(a, b)| a * b).sum::<f32>() + mu * delta.iter().map(|d| d * d).sum::<f32>();
            if predicted < ABS_TOLERANCE.max(pb.params.tolerance * e) {
                return Ok((z, step - 1, jacobians));
            }
            let trial: Vec<f32> = z.iter().zip(&delta).map(|(a, d)| a + d).collect();
            let r_new = self.residuals(pb, &trial)?;
            if r_new.iter().any(|v| !v.is_finite()) {
                return Err(PoseError::NonFinite { step });
            }
            let (p_new, pg_new) = self.prior(&trial, tau);
            let e_new = energy(&r_new, p_new);
            if e_new < e {
                // Broyden: J += (Δr − J δ) δᵀ / ‖δ‖².
                let dd: f32 = delta.iter().map(|d| d * d).sum();
                if dd > 0.0 {
                    for i in 0..n {
                        let jd: f32 = (0..k).map(|c| jac[i * k + c] * delta[c]).sum();
                        let u = (r_new[i] - r[i] - jd) / dd;
                        for c in 0..k {
                            jac[i * k + c] += u * delta[c];
                        }
                    }
                }
                let drop = e - e_new;
                let gain = drop / e.max(1e-12);
                (z, r, prior_grad, e) = (trial, r_new, pg_new, e_new);
                mu = (mu / 3.0).max(1e-12);
                fresh = false;
                if gain < pb.params.tolerance || drop < ABS_TOLERANCE {
                    return Ok((z, step, jacobians));
                }
            } else {
                failures += 1;
                mu *= 4.0;
                if !fresh && failures >= 2 {
                    // The updated Jacobian misled two steps: compute it exactly and retry.
                    (r, jac) = self.jacobian(pb, &z)?;
                    jacobians += 1;
                    fresh = true;
                    failures = 0;
                } else if fresh && alpha > 1e8 {
                    // No step lowers E even in the gradient's direction: a minimum.
                    return Ok((z, step, jacobians));
                }
                continue;
            }
            failures = 0;
        }
        Err(PoseError::NotConverged { steps: pb.params.max_steps, loss: e })
    }

    /// The residuals `x(z)(p) + offset` (2K, channel-major) at scaled code `z`.
    fn residuals(&self, pb: &Problem, z: &[f32]) -> Result<Vec<f32>, PoseError> {
        let zt = Tensor::from_slice(z, (1, z.len()), &Device::Cpu)?;
        let at: Vec<f32> = self.at_handles(&zt, &pb.sample)?.flatten_all()?.to_vec1()?;
        Ok(at.iter().zip(&pb.offset).map(|(a, o)| a + o).collect())
    }

    /// The residuals and their exact Jacobian (2K × |Z|, row-major) at `z`: row i is the
    /// vector–Jacobian product of the low field with residual i's sampling weights.
    fn jacobian(&self, pb: &Problem, z: &[f32]) -> Result<(Vec<f32>, Vec<f32>), PoseError> {
        let zt = Tensor::from_slice(z, (1, z.len()), &Device::Cpu)?;
        let (field, jac) = self.model.decoder.vjp_low(&zt, &pb.cotangents)?;
        let fr = self.model.meta.decoder.field_res;
        let at: Vec<f32> = field.reshape((2, fr * fr))?.matmul(&pb.sample)?.flatten_all()?.to_vec1()?;
        let r = at.iter().zip(&pb.offset).map(|(a, o)| a + o).collect();
        Ok((r, jac.flatten_all()?.to_vec1()?))
    }

    /// The field at the handles for scaled codes `(B, |Z|)`: `(B, 2K)`, channel-major.
    fn at_handles(&self, z: &Tensor, sample: &Tensor) -> candle_core::Result<Tensor> {
        let b = z.dim(0)?;
        let fr = self.model.meta.decoder.field_res;
        let nh = sample.dim(1)?;
        self.model.decoder.forward_low(z)?.reshape((b * 2, fr * fr))?.matmul(sample)?.reshape((b, 2 * nh))
    }

    /// The prior at scaled code `z` and its gradient: `−τ log Σ_j exp(−d_j/τ)`, d_j = ‖z − c_j‖²/σ².
    fn prior(&self, z: &[f32], temperature: f32) -> (f32, Vec<f32>) {
        let k = z.len();
        let tau = temperature.max(1e-3);
        let d: Vec<f32> = self.codes.chunks_exact(k).map(|c| sq(z, c) / self.scale2).collect();
        let m = d.iter().copied().fold(f32::INFINITY, f32::min);
        let weights: Vec<f32> = d.iter().map(|v| (-(v - m) / tau).exp()).collect();
        let sum: f32 = weights.iter().sum();
        let value = m - tau * sum.ln();
        let mut grad = vec![0f32; k];
        for (c, wj) in self.codes.chunks_exact(k).zip(&weights) {
            let f = 2.0 * wj / sum / self.scale2;
            for ((g, zi), ci) in grad.iter_mut().zip(z).zip(c) {
                *g += f * (zi - ci);
            }
        }
        (value, grad)
    }
}

fn sq(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// δ solving `(JᵀJ + αI) δ = −g` for a wide `n × k` Jacobian, through Woodbury's identity:
/// `δ = −(g − Jᵀ (αI + JJᵀ)⁻¹ J g) / α`, an `n × n` solve (Cholesky, in f64).
pub fn damped_step(jac: &[f32], g: &[f32], n: usize, k: usize, alpha: f32) -> Vec<f32> {
    let alpha = f64::from(alpha);
    let mut a = vec![0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let v: f64 = (0..k).map(|c| f64::from(jac[i * k + c]) * f64::from(jac[j * k + c])).sum();
            a[i * n + j] = v + if i == j { alpha } else { 0.0 };
            a[j * n + i] = a[i * n + j];
        }
    }
    let jg: Vec<f64> = (0..n).map(|i| (0..k).map(|c| f64::from(jac[i * k + c]) * f64::from(g[c])).sum()).collect();
    let y = cholesky_solve(&mut a, &jg, n);
    (0..k)
        .map(|c| {
            let jty: f64 = (0..n).map(|i| f64::from(jac[i * k + c]) * y[i]).sum();
            (-(f64::from(g[c]) - jty) / alpha) as f32
        })
        .collect()
}

/// Solves `A x = b` for symmetric positive definite `A` (overwritten by its Cholesky factor).
fn cholesky_solve(a: &mut [f64], b: &[f64], n: usize) -> Vec<f64> {
    for j in 0..n {
        let d = a[j * n + j] - (0..j).map(|c| a[j * n + c] * a[j * n + c]).sum::<f64>();
        a[j * n + j] = d.max(1e-300).sqrt();
        for i in j + 1..n {
            let v = a[i * n + j] - (0..j).map(|c| a[i * n + c] * a[j * n + c]).sum::<f64>();
            a[i * n + j] = v / a[j * n + j];
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        y[i] = (y[i] - (0..i).map(|c| a[i * n + c] * y[c]).sum::<f64>()) / a[i * n + i];
    }
    for i in (0..n).rev() {
        y[i] = (y[i] - (i + 1..n).map(|c| a[c * n + i] * y[c]).sum::<f64>()) / a[i * n + i];
    }
    y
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_damped_step_solves_the_normal_equations() {
        // Against the k × k system solved directly.
        let (n, k) = (3, 5);
        let jac: Vec<f32> = (0..n * k).map(|i| ((i * 7 % 11) as f32 - 5.0) / 3.0).collect();
        let g: Vec<f32> = (0..k).map(|c| (c as f32 - 2.0) * 0.7).collect();
        let alpha = 0.3;
        let d = damped_step(&jac, &g, n, k, alpha);
        for c in 0..k {
            let lhs: f32 = (0..k)
                .map(|e| {
                    let jtj: f32 = (0..n).map(|i| jac[i * k + c] * jac[i * k + e]).sum();
                    (jtj + if c == e { alpha } else { 0.0 }) * d[e]
                })
                .sum();
            assert!((lhs + g[c]).abs() < 1e-4, "row {c}: {lhs} vs {}", -g[c]);
        }
    }
}
