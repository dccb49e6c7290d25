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
        for y in y0..y1 {
            for x in 0..w {
                let (q, i) = (y * w + x, (y - y0) * w + x);
                let (sx, sy) = (x as f32 + f.u[q], y as f32 + f.v[q]);
                warped[i] = s.sample(sx, sy);
                let inside = (0.0..=(w - 1) as f32).contains(&sx) && (0.0..=(h - 1) as f32).contains(&sy);
                valid[i] = if inside { 1.0 } else { 0.0 };
            }
        }
    });
    let warped = Plane { w, h, data: warped };
    let (wx, wy) = warped.gradients();
    let (tx, ty) = t.gradients();
    let ((wxx, wxy), wyy) = (wx.gradients(), wy.dy());
    let ((txx, txy), tyy) = (tx.gradients(), ty.dy());
    let zeta2 = ZETA * ZETA;
    let mut jd: [Vec<f32>; 6] = std::array::from_fn(|_| vec![0f32; n]);
    let mut jg: [Vec<f32>; 6] = std::array::from_fn(|_| vec![0f32; n]);
    let [d0, d1, d2, d3, d4, d5] = &mut jd;
    let [g0, g1, g2, g3, g4, g5] = &mut jg;
    let planes = [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5].map(|p| &mut p[..]);
    bands(w, h, planes, &|y0, y1, [d0, d1, d2, d3, d4, d5, g0, g1, g2, g3, g4, g5]| {
        for (i, &inside) in valid[y0 * w..y1 * w].iter().enumerate() {
            if inside == 0.0 {
                continue;
            }
            let q = y0 * w + i;
            let avg = |a: &Plane, b: &Plane| 0.5 * (a.data[q] + b.data[q]);
            let (ix, iy, iz) = (avg(&wx, &tx), avg(&wy, &ty), warped.data[q] - t.data[q]);
            let (ixx, ixy, iyy) = (avg(&wxx, &txx), avg(&wxy, &txy), avg(&wyy, &tyy));
            let (ixz, iyz) = (wx.data[q] - tx.data[q], wy.data[q] - ty.data[q]);
            let nd = 1.0 / (ix * ix + iy * iy + zeta2);
            (d0[i], d1[i], d2[i]) = (nd * ix * ix, nd * ix * iy, nd * iy * iy);
            (d3[i], d4[i], d5[i]) = (nd * ix * iz, nd * iy * iz, nd * iz * iz);
            let nx = 1.0 / (ixx * ixx + ixy * ixy + zeta2);
            let ny = 1.0 / (ixy * ixy + iyy * iyy + zeta2);
            g0[i] = nx * ixx * ixx + ny * ixy * ixy;
            g1[i] = nx * ixx * ixy + ny * ixy * iyy;
            g2[i] = nx * ixy * ixy + ny * iyy * iyy;
            g3[i] = nx * ixx * ixz + ny * ixy * iyz;
            g4[i] = nx * ixy * ixz + ny * iyy * iyz;
            g5[i] = nx * ixz * ixz + ny * iyz * iyz;
        }
    });
    (Soa(jd), Soa(jg))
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

/// Motion tensors as six planes (structure of arrays), so that the per-pixel loops vectorise.
struct Soa([Vec<f32>; 6]);

impl Soa {
    #[cfg(test)]
    fn from(j: &[Tensor]) -> Self {
        Self(std::array::from_fn(|k| j.iter().map(|t| t[k]).collect()))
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
        let [j0, j1, j2, j3, j4, j5] = &j.0;
        let (j0, j1, j2) = (&j0[q0..q1], &j1[q0..q1], &j2[q0..q1]);
        let (j3, j4, j5) = (&j3[q0..q1], &j4[q0..q1], &j5[q0..q1]);
        for i in 0..w {
            let (a, b) = (du[i], dv[i]);
            let e = j0[i] * a * a + 2.0 * j1[i] * a * b + j2[i] * b * b + 2.0 * (j3[i] * a + j4[i] * b) + j5[i];
            out[i] = k * psi_prime(e.max(0.0));
        }
    }
    // Neighbour sums: each edge weight times the neighbour's offset difference (zero weights
    // past the borders, where the neighbour index is the pixel itself).
    for x in 0..w {
        let q = q0 + x;
        let (r, o) = (if x + 1 < w { q + 1 } else { q }, if y + 1 < h { q + w } else { q });
        let (l, up) = (if x > 0 { q - 1 } else { q }, if y > 0 { q - w } else { q });
        let (el, eu) = (if x > 0 { eh[l] } else { 0.0 }, if y > 0 { ev[up] } else { 0.0 });
        sw[x] = eh[q] + ev[q] + el + eu;
        su[x] = eh[q] * (fu[r] - fu[q]) + ev[q] * (fu[o] - fu[q]) + el * (fu[l] - fu[q]) + eu * (fu[up] - fu[q]);
        sv[x] = eh[q] * (fv[r] - fv[q]) + ev[q] * (fv[o] - fv[q]) + el * (fv[l] - fv[q]) + eu * (fv[up] - fv[q]);
    }
    let (d, g) = (&jd.0, &jg.0);
    let (d0, d1, d2, d3, d4) = (&d[0][q0..q1], &d[1][q0..q1], &d[2][q0..q1], &d[3][q0..q1], &d[4][q0..q1]);
    let (g0, g1, g2, g3, g4) = (&g[0][q0..q1], &g[1][q0..q1], &g[2][q0..q1], &g[3][q0..q1], &g[4][q0..q1]);
    for i in 0..w {
        a12[i] = wd[i] * d1[i] + wg[i] * g1[i];
        cu[i] = su[i] - (wd[i] * d3[i] + wg[i] * g3[i]);
        cv[i] = sv[i] - (wd[i] * d4[i] + wg[i] * g4[i]);
        inv_u[i] = 1.0 / (wd[i] * d0[i] + wg[i] * g0[i] + sw[i]).max(1e-12);
        inv_v[i] = 1.0 / (wd[i] * d2[i] + wg[i] * g2[i] + sw[i]).max(1e-12);
    }
}

/// The linear system of one fixed-point iteration:
/// `du = inv_u · (cu + Σ_n s_n du_n − a12 dv)` and likewise for `dv`; its interleaved
/// red–black sweep is the reference for the colour-packed one ([`super::sor`]).
#[cfg(test)]
struct System<'a> {
    w: usize,
    h: usize,
    eh: &'a [f32],
    ev: &'a [f32],
    a12: &'a [f32],
    cu: &'a [f32],
    cv: &'a [f32],
    inv_u: &'a [f32],
    inv_v: &'a [f32],
}

#[cfg(test)]
impl System<'_> {
    /// Updates pixel `q` given the weighted sums of its neighbours' increments.
    #[inline(always)]
    fn update(&self, q: usize, nu: f32, nv: f32, du: &mut [f32], dv: &mut [f32], omega: f32) {
        let new_u = (self.cu[q] + nu - self.a12[q] * dv[q]) * self.inv_u[q];
        du[q] += omega * (new_u - du[q]);
        let new_v = (self.cv[q] + nv - self.a12[q] * du[q]) * self.inv_v[q];
        dv[q] += omega * (new_v - dv[q]);
    }

    /// One in-place red–black Gauss–Seidel sweep with over-relaxation `omega`: first the pixels
    /// with x + y even, then the odd ones. A pixel's four neighbours all have the other colour,
    /// so the updates within a colour are independent: no chain of dependent updates along a
    /// row (a raster sweep waits for each left neighbour), which the CPU can overlap. Interior
    /// pixels take a branch-free path, border pixels check their neighbours.
    fn sweep(&self, du: &mut [f32], dv: &mut [f32], omega: f32) {
        for colour in 0..2 {
            self.sweep_colour(du, dv, omega, colour);
        }
    }

    /// The half sweep over the pixels with (x + y) % 2 == `colour`.
    fn sweep_colour(&self, du: &mut [f32], dv: &mut [f32], omega: f32, colour: usize) {
        let (w, h, eh, ev) = (self.w, self.h, self.eh, self.ev);
        let border = |q: usize, x: usize, y: usize, du: &mut [f32], dv: &mut [f32]| {
            let (mut nu, mut nv) = (0f32, 0f32);
            let mut add = |o: usize, s: f32| {
                nu += s * du[o];
                nv += s * dv[o];
            };
            if x > 0 {
                add(q - 1, eh[q - 1]);
            }
            if x + 1 < w {
                add(q + 1, eh[q]);
            }
            if y > 0 {
                add(q - w, ev[q - w]);
            }
            if y + 1 < h {
                add(q + w, ev[q]);
            }
            self.update(q, nu, nv, du, dv, omega);
        };
        for y in 0..h {
            let row = y * w;
            // The first x of this row with the colour.
            let first = (colour + y) % 2;
            if y == 0 || y + 1 == h || w < 3 {
                for x in (first..w).step_by(2) {
                    border(row + x, x, y, du, dv);
                }
                continue;
            }
            if first == 0 {
                border(row, 0, y, du, dv);
            }
            let start = if first == 0 { 2 } else { 1 };
            for x in (start..w - 1).step_by(2) {
                let q = row + x;
                let (l, r, u, d) = (eh[q - 1], eh[q], ev[q - w], ev[q]);
                let nu = l * du[q - 1] + r * du[q + 1] + u * du[q - w] + d * du[q + w];
                let nv = l * dv[q - 1] + r * dv[q + 1] + u * dv[q - w] + d * dv[q + w];
                self.update(q, nu, nv, du, dv, omega);
            }
            if (w - 1) % 2 == first {
                border(row + w - 1, w - 1, y, du, dv);
            }
        }
    }
}

#[cfg(test)]
mod tests;
