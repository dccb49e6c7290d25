//! Variational refinement of a dense flow (Kroeger et al. 2016, §2.3, after Brox et al. 2004
//! and as in OpenCV's `VariationalRefinement`).
//!
//! DIS's densified field is piecewise blurry at patch scale; a few iterations of a classic
//! energy sharpen it. With `I_z = source(x + u) − target(x)` and the increment `du`:
//!
//! `E(du) = Σ δ Ψ(n_d (I_z + ∇I·du)²) + γ Ψ(n_x (I_xz + ∇I_x·du)² + n_y (I_yz + ∇I_y·du)²)
//!        + α Ψ(|∇(u + du)|² + |∇(v + dv)|²)`,
//!
//! with the Charbonnier penaliser `Ψ(s²) = √(s² + ε²)` and the normalisations
//! `n_d = 1 / (|∇I|² + ζ²)` (and likewise for the gradient terms) of Zimmer et al., which make
//! the weights independent of image contrast. Each fixed-point iteration freezes `Ψ'` at the
//! current increment, which leaves a linear system solved by a few SOR sweeps.

use super::bands::bands;
use super::planes::Planes;
#[cfg(test)]
use super::sor::Coefficients;
use super::sor::Packed;
use super::{Field, FlowParams, Plane};

mod freeze;
use freeze::{Current, Frozen};

/// Charbonnier ε (pixels for the smoothness term, normalised units for the data terms).
const EPS: f32 = 1e-3;
/// Gradient normalisation ζ, on the [0, 1] intensity scale (≈ 2.5 grey levels).
const ZETA: f32 = 0.01;

/// `Ψ'(s²)` for the Charbonnier penaliser, as the weight of the squared residual.
#[inline(always)]
fn psi_prime(s2: f32) -> f32 {
    0.5 / (s2 + EPS * EPS).sqrt()
}

/// A normalised motion tensor: the quadratic form `[du dv 1] J [du dv 1]ᵀ` of one data
/// term's squared residual, stored as `[j11, j12, j22, j13, j23, j33]`.
#[cfg(test)]
type Tensor = [f32; 6];

#[cfg(test)]
fn quadratic(j: &Tensor, du: f32, dv: f32) -> f32 {
    let e = j[0] * du * du + 2.0 * j[1] * du * dv + j[2] * dv * dv + 2.0 * (j[3] * du + j[4] * dv) + j[5];
    e.max(0.0)
}

/// Brightness- and gradient-constancy tensors at every pixel, from the target and the source
/// warped by the current flow (spatial derivatives averaged over both), as six planes each.
/// Pixels whose `x + u` falls outside the source get zero tensors: clamping would fake their
/// data. Bands of rows in parallel.
#[inline(always)]
fn tensors(t: &Plane, s: &Plane, f: &Field) -> (Soa, Soa) {
    let (w, h) = (t.w, t.h);
    let n = w * h;
    // The source warped by the flow, and whether each pixel's sample lies inside it (1 or 0).
    let (mut warped, mut valid) = (vec![0f32; n], vec![0f32; n]);
    bands(w, h, [&mut warped[..], &mut valid[..]], &|y0, y1, [warped, valid]| {
        crate::simd::wide(
            #[inline(always)]
            || {
                for y in y0..y1 {
                    for x in 0..w {
                        let (q, i) = (y * w + x, (y - y0) * w + x);
                        let (sx, sy) = (x as f32 + f.u[q], y as f32 + f.v[q]);
                        warped[i] = s.sample(sx, sy);
                        let inside = (0.0..=(w - 1) as f32).contains(&sx) && (0.0..=(h - 1) as f32).contains(&sy);
                        valid[i] = if inside { 1.0 } else { 0.0 };
                    }
                }
            },
        );
    });
    let warped = Plane { w, h, data: warped };
    let (wx, wy) = warped.gradients();
    let (tx, ty) = t.gradients();
    let ((wxx, wxy), wyy) = (wx.gradients(), wy.dy());
    let ((txx, txy), tyy) = (tx.gradients(), ty.dy());
    let (mut jd, mut jg) = (Soa::zeros(n), Soa::zeros(n));
    let ([d0, d1, d2, d3, d4, d5], [g0, g1, g2, g3, g4, g5]) = (jd.planes_mut(), jg.planes_mut());
    let planes = [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5];
    bands(w, h, planes, &|y0, y1, [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5]| {
        let (k, n) = (y0 * w, (y1 - y0) * w);
        let (valid, warped, target) = (span(&valid, k, n), span(&warped.data, k, n), span(&t.data, k, n));
        let (wx, wy, tx, ty) = (span(&wx.data, k, n), span(&wy.data, k, n), span(&tx.data, k, n), span(&ty.data, k, n));
        let (wxx, wxy, wyy) = (span(&wxx.data, k, n), span(&wxy.data, k, n), span(&wyy.data, k, n));
        let (txx, txy, tyy) = (span(&txx.data, k, n), span(&txy.data, k, n), span(&tyy.data, k, n));
        let inputs = Derivatives { valid, warped, target, wx, wy, tx, ty, wxx, wxy, wyy, txx, txy, tyy };
        crate::simd::wide(
            #[inline(always)]
            || {
                data_tensors([d0, d1, d2, d3, d4, d5].map(|p| &mut p[..n]), &inputs);
                gradient_tensors([g0, g1, g2, g3, g4, g5].map(|p| &mut p[..n]), &inputs);
            },
        );
    });
    (jd, jg)
}

/// The derivatives the motion tensors are made of, over one band's pixels (each slice as long).
struct Derivatives<'a> {
    valid: &'a [f32],
    warped: &'a [f32],
    target: &'a [f32],
    wx: &'a [f32],
    wy: &'a [f32],
    tx: &'a [f32],
    ty: &'a [f32],
    wxx: &'a [f32],
    wxy: &'a [f32],
    wyy: &'a [f32],
    txx: &'a [f32],
    txy: &'a [f32],
    tyy: &'a [f32],
}

/// Zero where the pixel's sample fell outside the source (`valid` 0), else `v`; branch-free.
#[inline(always)]
fn keep(valid: f32, v: f32) -> f32 {
    if valid == 0.0 {
        0.0
    } else {
        v
    }
}

/// The brightness-constancy tensors of [`tensors`] into six planes. The planes are the
/// arguments (`noalias`) of a function of its own, so that the loop vectorises.
#[inline(always)]
fn data_tensors([d0, d1, d2, d3, d4, d5]: [&mut [f32]; 6], i: &Derivatives<'_>) {
    let n = d0.len();
    let (d1, d2, d3, d4, d5) = (&mut d1[..n], &mut d2[..n], &mut d3[..n], &mut d4[..n], &mut d5[..n]);
    let (valid, warped, target) = (&i.valid[..n], &i.warped[..n], &i.target[..n]);
    let (wx, wy, tx, ty) = (&i.wx[..n], &i.wy[..n], &i.tx[..n], &i.ty[..n]);
    for q in 0..n {
        let (ix, iy, iz) = (0.5 * (wx[q] + tx[q]), 0.5 * (wy[q] + ty[q]), warped[q] - target[q]);
        let nd = 1.0 / (ix * ix + iy * iy + ZETA * ZETA);
        let k = |v: f32| keep(valid[q], v);
        (d0[q], d1[q], d2[q]) = (k(nd * ix * ix), k(nd * ix * iy), k(nd * iy * iy));
        (d3[q], d4[q], d5[q]) = (k(nd * ix * iz), k(nd * iy * iz), k(nd * iz * iz));
    }
}

/// The gradient-constancy tensors of [`tensors`] into six planes (as [`data_tensors`]).
#[inline(always)]
fn gradient_tensors([g0, g1, g2, g3, g4, g5]: [&mut [f32]; 6], i: &Derivatives<'_>) {
    let n = g0.len();
    let (g1, g2, g3, g4, g5) = (&mut g1[..n], &mut g2[..n], &mut g3[..n], &mut g4[..n], &mut g5[..n]);
    let valid = &i.valid[..n];
    let (wx, wy, tx, ty) = (&i.wx[..n], &i.wy[..n], &i.tx[..n], &i.ty[..n]);
    let (wxx, wxy, wyy, txx, txy, tyy) = (&i.wxx[..n], &i.wxy[..n], &i.wyy[..n], &i.txx[..n], &i.txy[..n], &i.tyy[..n]);
    for q in 0..n {
        let (ixx, ixy, iyy) = (0.5 * (wxx[q] + txx[q]), 0.5 * (wxy[q] + txy[q]), 0.5 * (wyy[q] + tyy[q]));
        let (ixz, iyz) = (wx[q] - tx[q], wy[q] - ty[q]);
        let nx = 1.0 / (ixx * ixx + ixy * ixy + ZETA * ZETA);
        let ny = 1.0 / (ixy * ixy + iyy * iyy + ZETA * ZETA);
        let k = |v: f32| keep(valid[q], v);
        g0[q] = k(nx * ixx * ixx + ny * ixy * ixy);
        g1[q] = k(nx * ixx * ixy + ny * ixy * iyy);
        g2[q] = k(nx * ixy * ixy + ny * iyy * iyy);
        g3[q] = k(nx * ixx * ixz + ny * ixy * iyz);
        g4[q] = k(nx * ixy * ixz + ny * iyy * iyz);
        g5[q] = k(nx * ixz * ixz + ny * iyz * iyz);
    }
}

/// Refines `f` in place by `p.variational_iterations` fixed-point iterations of
/// `p.sor_iterations` SOR sweeps each. A no-op when either count is 0.
pub(super) fn refine(t: &Plane, s: &Plane, f: &mut Field, p: &FlowParams) {
    if p.variational_iterations == 0 || p.sor_iterations == 0 {
        return;
    }
    // Every loop below, inlined into one copy built for AVX-512 or AVX2 where the CPU has it.
    crate::simd::wide(
        #[inline(always)]
        || refine_wide(t, s, f, p),
    );
}

#[inline(always)]
fn refine_wide(t: &Plane, s: &Plane, f: &mut Field, p: &FlowParams) {
    let (w, h) = (t.w, t.h);
    let n = w * h;
    let (jd, jg) = tensors(t, s, f);
    let (mut du, mut dv) = (vec![0f32; n], vec![0f32; n]);
    let mut fz = Frozen::new(n);
    let mut packed = Packed::new(w, h);
    for _ in 0..p.variational_iterations {
        fz.freeze(&Current { w, h, jd: &jd, jg: &jg, f, du: &du, dv: &dv, p }, &mut packed);
        for _ in 0..p.sor_iterations {
            packed.sweep(p.sor_omega);
        }
        packed.store(&mut du, &mut dv);
    }
    for q in 0..n {
        f.u[q] += du[q];
        f.v[q] += dv[q];
    }
}

/// Motion tensors as six planes (structure of arrays), so that the per-pixel loops vectorise;
/// staggered in one buffer, as they are read beside each other.
type Soa = Planes<6>;

#[cfg(test)]
impl Soa {
    fn from(j: &[Tensor]) -> Self {
        let mut soa = Self::zeros(j.len());
        for (k, plane) in soa.planes_mut().into_iter().enumerate() {
            for (v, t) in plane.iter_mut().zip(j) {
                *v = t[k];
            }
        }
        soa
    }
}

/// `v[start..start + n]`.
#[inline(always)]
fn span(v: &[f32], start: usize, n: usize) -> &[f32] {
    &v[start..start + n]
}

#[cfg(test)]
mod tests;
