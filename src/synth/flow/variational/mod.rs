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
                        let i = (y - y0) * w..(y - y0 + 1) * w;
                        edge_weights(&mut eh[i.clone()], &mut ev[i], &Moved { fu, du, fv, dv }, y, h, p.alpha);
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

/// The field `(fu, fv)` and its increment `(du, dv)`, whole planes.
#[derive(Clone, Copy)]
struct Moved<'a> {
    fu: &'a [f32],
    du: &'a [f32],
    fv: &'a [f32],
    dv: &'a [f32],
}

/// The smoothness weights of row `y`'s edges to the right (`eh`) and below (`ev`), from the
/// moved field `u + du` (0 past the borders; rows `eh.len()` long, `h` of them). What it writes
/// are arguments, so that its loop vectorises (see [`freeze_row`]); the last column, whose
/// right neighbour is itself, apart, so that the loop has no branch.
#[inline(always)]
fn edge_weights(eh: &mut [f32], ev: &mut [f32], m: &Moved<'_>, y: usize, h: usize, alpha: f32) {
    let Moved { fu, du, fv, dv } = *m;
    let w = eh.len();
    let ev = &mut ev[..w];
    let (q0, below) = (y * w, if y + 1 < h { w } else { 0 });
    let weight = |q: usize, r: usize, o: usize| {
        let m = |f: &[f32], d: &[f32], i: usize| f[i] + d[i];
        let (uq, vq) = (m(fu, du, q), m(fv, dv, q));
        let (ux, uy) = (m(fu, du, r) - uq, m(fu, du, o) - uq);
        let (vx, vy) = (m(fv, dv, r) - vq, m(fv, dv, o) - vq);
        alpha * psi_prime(ux * ux + uy * uy + vx * vx + vy * vy)
    };
    if w > 1 {
        let n = w - 1;
        let (fu0, fu1, fu2) = (span(fu, q0, n), span(fu, q0 + 1, n), span(fu, q0 + below, n));
        let (du0, du1, du2) = (span(du, q0, n), span(du, q0 + 1, n), span(du, q0 + below, n));
        let (fv0, fv1, fv2) = (span(fv, q0, n), span(fv, q0 + 1, n), span(fv, q0 + below, n));
        let (dv0, dv1, dv2) = (span(dv, q0, n), span(dv, q0 + 1, n), span(dv, q0 + below, n));
        let (eh, ev) = (&mut eh[..n], &mut ev[..n]);
        for x in 0..n {
            let (uq, vq) = (fu0[x] + du0[x], fv0[x] + dv0[x]);
            let (ux, uy) = (fu1[x] + du1[x] - uq, fu2[x] + du2[x] - uq);
            let (vx, vy) = (fv1[x] + dv1[x] - vq, fv2[x] + dv2[x] - vq);
            let sm = alpha * psi_prime(ux * ux + uy * uy + vx * vx + vy * vy);
            eh[x] = sm;
            ev[x] = if below > 0 { sm } else { 0.0 };
        }
    }
    let q = q0 + w - 1;
    eh[w - 1] = 0.0;
    ev[w - 1] = if below > 0 { weight(q, q, q + below) } else { 0.0 };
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
    // Each loop is a function of its own with what it writes as arguments: inlined here, the
    // compiler could not tell that the scratch rows alias nothing they read, and every one of
    // them stayed a scalar loop.
    let (wd, wg, sw, su, sv) = (&mut wd[..w], &mut wg[..w], &mut sw[..w], &mut su[..w], &mut sv[..w]);
    let (a12, cu, cv, inv_u, inv_v) = (&mut a12[..w], &mut cu[..w], &mut cv[..w], &mut inv_u[..w], &mut inv_v[..w]);
    data_weights(wd, du, dv, jd, q0, p.delta);
    data_weights(wg, du, dv, jg, q0, p.gamma);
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
        let inner = 1..w - 1;
        neighbour_sums(&mut sw[inner.clone()], &mut su[inner.clone()], &mut sv[inner], (eh, ev), (fu, fv), q0 + 1, w);
    }
    let weights = RowWeights { wd, wg, sw, su, sv };
    coupling(a12, cu, cv, &weights, (jd, jg), q0);
    diagonals(inv_u, inv_v, &weights, (jd, jg), q0);
}

/// The neighbour sums of [`freeze_row`] for the pixels `k..k + sw.len()` inside the image
/// (every neighbour exists), rows `w` long. The sums it writes are arguments, so the compiler
/// knows they alias nothing the loop reads and vectorises it (inlined into the row's code, it
/// could not tell, and the loop stayed scalar).
#[inline(always)]
fn neighbour_sums(
    sw: &mut [f32],
    su: &mut [f32],
    sv: &mut [f32],
    (eh, ev): (&[f32], &[f32]),
    (fu, fv): (&[f32], &[f32]),
    k: usize,
    w: usize,
) {
    let n = sw.len();
    let (su, sv) = (&mut su[..n], &mut sv[..n]);
    let (e, el, ed, eu) = (span(eh, k, n), span(eh, k - 1, n), span(ev, k, n), span(ev, k - w, n));
    let (u, ur, uo, ul, uu) = (span(fu, k, n), span(fu, k + 1, n), span(fu, k + w, n), span(fu, k - 1, n), span(fu, k - w, n));
    let (v, vr, vo, vl, vu) = (span(fv, k, n), span(fv, k + 1, n), span(fv, k + w, n), span(fv, k - 1, n), span(fv, k - w, n));
    for i in 0..n {
        sw[i] = e[i] + ed[i] + el[i] + eu[i];
        su[i] = e[i] * (ur[i] - u[i]) + ed[i] * (uo[i] - u[i]) + el[i] * (ul[i] - u[i]) + eu[i] * (uu[i] - u[i]);
        sv[i] = e[i] * (vr[i] - v[i]) + ed[i] * (vo[i] - v[i]) + el[i] * (vl[i] - v[i]) + eu[i] * (vu[i] - v[i]);
    }
}

/// One row's data weights and neighbour sums, the inputs of its coefficients.
struct RowWeights<'a> {
    wd: &'a [f32],
    wg: &'a [f32],
    sw: &'a [f32],
    su: &'a [f32],
    sv: &'a [f32],
}

/// The off-diagonal `a12` and right-hand sides `cu`, `cv` of a row from index `q0` (a function
/// of its own, with what it writes as arguments, so that its loop vectorises).
#[inline(always)]
fn coupling(a12: &mut [f32], cu: &mut [f32], cv: &mut [f32], r: &RowWeights<'_>, (jd, jg): (&Soa, &Soa), q0: usize) {
    let w = a12.len();
    let (cu, cv) = (&mut cu[..w], &mut cv[..w]);
    let (wd, wg, su, sv) = (&r.wd[..w], &r.wg[..w], &r.su[..w], &r.sv[..w]);
    let (d1, d3, d4) = (span(jd.plane(1), q0, w), span(jd.plane(3), q0, w), span(jd.plane(4), q0, w));
    let (g1, g3, g4) = (span(jg.plane(1), q0, w), span(jg.plane(3), q0, w), span(jg.plane(4), q0, w));
    for i in 0..w {
        a12[i] = wd[i] * d1[i] + wg[i] * g1[i];
        cu[i] = su[i] - (wd[i] * d3[i] + wg[i] * g3[i]);
        cv[i] = sv[i] - (wd[i] * d4[i] + wg[i] * g4[i]);
    }
}

/// The inverse diagonals `inv_u`, `inv_v` of a row from index `q0` (as [`coupling`]).
#[inline(always)]
fn diagonals(inv_u: &mut [f32], inv_v: &mut [f32], r: &RowWeights<'_>, (jd, jg): (&Soa, &Soa), q0: usize) {
    let w = inv_u.len();
    let inv_v = &mut inv_v[..w];
    let (wd, wg, sw) = (&r.wd[..w], &r.wg[..w], &r.sw[..w]);
    let (d0, d2, g0, g2) = (span(jd.plane(0), q0, w), span(jd.plane(2), q0, w), span(jg.plane(0), q0, w), span(jg.plane(2), q0, w));
    for i in 0..w {
        inv_u[i] = 1.0 / (wd[i] * d0[i] + wg[i] * g0[i] + sw[i]).max(1e-12);
        inv_v[i] = 1.0 / (wd[i] * d2[i] + wg[i] * g2[i] + sw[i]).max(1e-12);
    }
}

/// One data term's weights `k Ψ'(e)` along a row (`out.len()` pixels from index `q0`), `e`
/// its squared residual at the increment `(du, dv)`. A function of its own so that `out`, an
/// argument, is known not to alias what the loop reads: the loop vectorises.
#[inline(always)]
fn data_weights(out: &mut [f32], du: &[f32], dv: &[f32], j: &Soa, q0: usize, k: f32) {
    let w = out.len();
    let plane = |c: usize| &j.plane(c)[q0..q0 + w];
    let (j0, j1, j2, j3, j4, j5) = (plane(0), plane(1), plane(2), plane(3), plane(4), plane(5));
    let (du, dv) = (&du[..w], &dv[..w]);
    for i in 0..w {
        let (a, b) = (du[i], dv[i]);
        let e = j0[i] * a * a + 2.0 * j1[i] * a * b + j2[i] * b * b + 2.0 * (j3[i] * a + j4[i] * b) + j5[i];
        out[i] = k * psi_prime(e.max(0.0));
    }
}

/// `v[start..start + n]`.
#[inline(always)]
fn span(v: &[f32], start: usize, n: usize) -> &[f32] {
    &v[start..start + n]
}

#[cfg(test)]
mod tests;
