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
use super::sor::{Packed, Row};
use super::{Field, FlowParams, Plane};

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
    let zeta2 = ZETA * ZETA;
    let (mut jd, mut jg) = (Soa::zeros(n), Soa::zeros(n));
    let ([d0, d1, d2, d3, d4, d5], [g0, g1, g2, g3, g4, g5]) = (jd.planes_mut(), jg.planes_mut());
    let planes = [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5];
    bands(w, h, planes, &|y0, y1, [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5]| {
        let (k, n) = (y0 * w, (y1 - y0) * w);
        let (valid, warped, target) = (span(&valid, k, n), span(&warped.data, k, n), span(&t.data, k, n));
        let (wx, wy, tx, ty) = (span(&wx.data, k, n), span(&wy.data, k, n), span(&tx.data, k, n), span(&ty.data, k, n));
        let (wxx, wxy, wyy) = (span(&wxx.data, k, n), span(&wxy.data, k, n), span(&wyy.data, k, n));
        let (txx, txy, tyy) = (span(&txx.data, k, n), span(&txy.data, k, n), span(&tyy.data, k, n));
        let out = [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5].map(|p| &mut p[..n]);
        crate::simd::wide(
            #[inline(always)]
            || {
                let [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5] = out;
                for i in 0..n {
                    // Branch-free (so that the loop vectorises): pixels whose sample fell
                    // outside the source keep zero tensors.
                    let keep = |v: f32| if valid[i] == 0.0 { 0.0 } else { v };
                    let avg = |a: &[f32], b: &[f32]| 0.5 * (a[i] + b[i]);
                    let (ix, iy, iz) = (avg(wx, tx), avg(wy, ty), warped[i] - target[i]);
                    let (ixx, ixy, iyy) = (avg(wxx, txx), avg(wxy, txy), avg(wyy, tyy));
                    let (ixz, iyz) = (wx[i] - tx[i], wy[i] - ty[i]);
                    let nd = 1.0 / (ix * ix + iy * iy + zeta2);
                    (d0[i], d1[i], d2[i]) = (keep(nd * ix * ix), keep(nd * ix * iy), keep(nd * iy * iy));
                    (d3[i], d4[i], d5[i]) = (keep(nd * ix * iz), keep(nd * iy * iz), keep(nd * iz * iz));
                    let nx = 1.0 / (ixx * ixx + ixy * ixy + zeta2);
                    let ny = 1.0 / (ixy * ixy + iyy * iyy + zeta2);
                    g0[i] = keep(nx * ixx * ixx + ny * ixy * ixy);
                    g1[i] = keep(nx * ixx * ixy + ny * ixy * iyy);
                    g2[i] = keep(nx * ixy * ixy + ny * iyy * iyy);
                    g3[i] = keep(nx * ixx * ixz + ny * ixy * iyz);
                    g4[i] = keep(nx * ixy * ixz + ny * iyy * iyz);
                    g5[i] = keep(nx * ixz * ixz + ny * iyz * iyz);
                }
            },
        );
    });
    (jd, jg)
}

/// Refines `f` in place by `p.variational_iterations` fixed-point iterations of
/// `p.sor_iterations` SOR sweeps each. A no-op when either count is 0.
pub(super) fn refine(t: &Plane, s: &Plane, f: &mut Field, p: &FlowParams) {
    if p.variational_iterations == 0 || p.sor_iterations == 0 {
        return;
    }
    // Every loop below, inlined into one copy built for AVX2 where the CPU has it.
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

/// The edge weights one fixed-point iteration freezes first (the rest of the frozen system
/// goes straight into the colour-packed planes of the sweeps, see [`Frozen::freeze`]).
struct Frozen {
    eh: Vec<f32>,
    ev: Vec<f32>,
}

/// What one fixed-point iteration freezes: the level's size, motion tensors and flow, the
/// current increments, and the parameters.
#[derive(Clone, Copy)]
struct Current<'a> {
    w: usize,
    h: usize,
    jd: &'a Soa,
    jg: &'a Soa,
    f: &'a Field,
    du: &'a [f32],
    dv: &'a [f32],
    p: &'a FlowParams,
}

/// One row's scratch of the freeze's second pass.
struct RowScratch {
    wd: Vec<f32>,
    wg: Vec<f32>,
    sw: Vec<f32>,
    su: Vec<f32>,
    sv: Vec<f32>,
    a12: Vec<f32>,
    cu: Vec<f32>,
    cv: Vec<f32>,
    inv_u: Vec<f32>,
    inv_v: Vec<f32>,
}

impl Frozen {
    fn new(n: usize) -> Self {
        Self { eh: vec![0f32; n], ev: vec![0f32; n] }
    }

    /// Freezes Ψ' at the current increment `(du, dv)` and packs the system of
    /// `(A + Σ s_n) du = b + Σ s_n (u_n − u) + Σ s_n du_n` into `packed`, with the increments:
    /// first the smoothness weights of the edges right of (`eh`) and below (`ev`) each pixel
    /// (0 past the borders), then, a row at a time, the data weights, neighbour sums and
    /// coefficients, packed while the row is still in cache. Each pass runs over bands of rows
    /// in parallel; the arithmetic, and its order, is that of one raster pass that reads its
    /// left and upper neighbours' fresh edge weights.
    fn freeze(&mut self, c: &Current<'_>, packed: &mut Packed) {
        let Current { w, h, p, .. } = *c;
        let n = w * h;
        let (du, dv) = (&c.du[..n], &c.dv[..n]);
        let (fu, fv) = (&c.f.u[..n], &c.f.v[..n]);
        // 1. Smoothness weights from the moved field u + du.
        let Self { eh, ev } = self;
        bands(w, h, [&mut eh[..n], &mut ev[..n]], &|y0, y1, [eh, ev]| {
            crate::simd::wide(
                #[inline(always)]
                || {
                    for y in y0..y1 {
                        let row = y * w;
                        let below = if y + 1 < h { w } else { 0 };
                        for x in 0..w {
                            let q = row + x;
                            let (r, o) = (if x + 1 < w { q + 1 } else { q }, q + below);
                            let m = |f: &[f32], d: &[f32], i: usize| f[i] + d[i];
                            let (uq, vq) = (m(fu, du, q), m(fv, dv, q));
                            let (ux, uy) = (m(fu, du, r) - uq, m(fu, du, o) - uq);
                            let (vx, vy) = (m(fv, dv, r) - vq, m(fv, dv, o) - vq);
                            let sm = p.alpha * psi_prime(ux * ux + uy * uy + vx * vx + vy * vy);
                            let i = q - y0 * w;
                            eh[i] = if x + 1 < w { sm } else { 0.0 };
                            ev[i] = if below > 0 { sm } else { 0.0 };
                        }
                    }
                },
            );
        });
        // 2. Data weights, neighbour sums and the system's coefficients, row by row.
        let (eh, ev) = (&eh[..n], &ev[..n]);
        packed.fill_bands(&|mut band| {
            crate::simd::wide(
                #[inline(always)]
                || {
                    let z = || vec![0f32; w];
                    let mut s =
                        RowScratch { wd: z(), wg: z(), sw: z(), su: z(), sv: z(), a12: z(), cu: z(), cv: z(), inv_u: z(), inv_v: z() };
                    let y0 = band.y0();
                    for y in y0..y0 + band.rows() {
                        let (q0, q1) = (y * w, (y + 1) * w);
                        freeze_row(c, y, (eh, ev), &mut s);
                        let up = (y > 0).then(|| &ev[q0 - w..q0]);
                        let row = Row {
                            eh: &eh[q0..q1],
                            ev: &ev[q0..q1],
                            ev_up: up,
                            a12: &s.a12,
                            cu: &s.cu,
                            cv: &s.cv,
                            inv_u: &s.inv_u,
                            inv_v: &s.inv_v,
                            du: &du[q0..q1],
                            dv: &dv[q0..q1],
                        };
                        band.put(y, &row);
                    }
                },
            );
        });
    }
}

/// The second pass of [`Frozen::freeze`] on image row `y`, into `s`: its data weights, its
/// neighbour sums, and the system's coefficients.
#[inline(always)]
fn freeze_row(c: &Current<'_>, y: usize, (eh, ev): (&[f32], &[f32]), s: &mut RowScratch) {
    let Current { w, h, jd, jg, f, p, .. } = *c;
    let (q0, q1) = (y * w, (y + 1) * w);
    let (fu, fv) = (&f.u[..], &f.v[..]);
    let (du, dv) = (&c.du[q0..q1], &c.dv[q0..q1]);
    let RowScratch { wd, wg, sw, su, sv, a12, cu, cv, inv_u, inv_v } = s;
    for (out, j, k) in [(&mut *wd, jd, p.delta), (&mut *wg, jg, p.gamma)] {
        let (j0, j1, j2) = (&j.plane(0)[q0..q1], &j.plane(1)[q0..q1], &j.plane(2)[q0..q1]);
        let (j3, j4, j5) = (&j.plane(3)[q0..q1], &j.plane(4)[q0..q1], &j.plane(5)[q0..q1]);
        for i in 0..w {
            let (a, b) = (du[i], dv[i]);
            let e = j0[i] * a * a + 2.0 * j1[i] * a * b + j2[i] * b * b + 2.0 * (j3[i] * a + j4[i] * b) + j5[i];
            out[i] = k * psi_prime(e.max(0.0));
        }
    }
    // Neighbour sums: each edge weight times the neighbour's offset difference (zero weights
    // past the borders, where the neighbour index is the pixel itself).
    let at = |x: usize, sw: &mut [f32], su: &mut [f32], sv: &mut [f32]| {
        let q = q0 + x;
        let (r, o) = (if x + 1 < w { q + 1 } else { q }, if y + 1 < h { q + w } else { q });
        let (l, up) = (if x > 0 { q - 1 } else { q }, if y > 0 { q - w } else { q });
        let (el, eu) = (if x > 0 { eh[l] } else { 0.0 }, if y > 0 { ev[up] } else { 0.0 });
        sw[x] = eh[q] + ev[q] + el + eu;
        su[x] = eh[q] * (fu[r] - fu[q]) + ev[q] * (fu[o] - fu[q]) + el * (fu[l] - fu[q]) + eu * (fu[up] - fu[q]);
        sv[x] = eh[q] * (fv[r] - fv[q]) + ev[q] * (fv[o] - fv[q]) + el * (fv[l] - fv[q]) + eu * (fv[up] - fv[q]);
    };
    if y == 0 || y + 1 == h || w < 3 {
        (0..w).for_each(|x| at(x, sw, su, sv));
    } else {
        // Inside the image the same sums over shifted rows, with no branch (so they vectorise).
        at(0, sw, su, sv);
        at(w - 1, sw, su, sv);
        let inner = q0 + 1..q1 - 1;
        let n = inner.len();
        let k = inner.start;
        let (e, el, ed, eu) = (span(eh, k, n), span(eh, k - 1, n), span(ev, k, n), span(ev, k - w, n));
        let (sw, su, sv) = (&mut sw[1..w - 1][..n], &mut su[1..w - 1][..n], &mut sv[1..w - 1][..n]);
        let neighbours = |f| [span(f, k, n), span(f, k + 1, n), span(f, k + w, n), span(f, k - 1, n), span(f, k - w, n)];
        let ([u, ur, uo, ul, uu], [v, vr, vo, vl, vu]) = (neighbours(fu), neighbours(fv));
        for i in 0..n {
            sw[i] = e[i] + ed[i] + el[i] + eu[i];
            su[i] = e[i] * (ur[i] - u[i]) + ed[i] * (uo[i] - u[i]) + el[i] * (ul[i] - u[i]) + eu[i] * (uu[i] - u[i]);
            sv[i] = e[i] * (vr[i] - v[i]) + ed[i] * (vo[i] - v[i]) + el[i] * (vl[i] - v[i]) + eu[i] * (vu[i] - v[i]);
        }
    }
    let (d, g) = (|k: usize| &jd.plane(k)[q0..q1], |k: usize| &jg.plane(k)[q0..q1]);
    let (d0, d1, d2, d3, d4) = (d(0), d(1), d(2), d(3), d(4));
    let (g0, g1, g2, g3, g4) = (g(0), g(1), g(2), g(3), g(4));
    for i in 0..w {
        a12[i] = wd[i] * d1[i] + wg[i] * g1[i];
        cu[i] = su[i] - (wd[i] * d3[i] + wg[i] * g3[i]);
        cv[i] = sv[i] - (wd[i] * d4[i] + wg[i] * g4[i]);
        inv_u[i] = 1.0 / (wd[i] * d0[i] + wg[i] * g0[i] + sw[i]).max(1e-12);
        inv_v[i] = 1.0 / (wd[i] * d2[i] + wg[i] * g2[i] + sw[i]).max(1e-12);
    }
}

/// `v[start..start + n]`.
#[inline(always)]
fn span(v: &[f32], start: usize, n: usize) -> &[f32] {
    &v[start..start + n]
}

#[cfg(test)]
mod tests;
