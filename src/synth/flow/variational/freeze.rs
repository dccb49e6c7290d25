//! The freeze of one fixed-point iteration of the variational refinement ([`super`]): `Ψ'` at
//! the current increment, and from it the linear system of the SOR sweeps, packed straight
//! into their colour-packed planes ([`super::super::sor`]). Each per-pixel loop is a function of
//! its own with what it writes as arguments, so that the compiler knows the writes alias none
//! of the reads and runs the loop eight lanes wide (inlined into the band's closure, every one
//! of them had stayed scalar).

use super::super::bands::bands;
use super::super::sor::{Packed, Row};
use super::super::{Field, FlowParams};
use super::{psi_prime, span, Soa};

/// The edge weights one fixed-point iteration freezes first (the rest of the frozen system
/// goes straight into the colour-packed planes of the sweeps, see [`Frozen::freeze`]).
pub(super) struct Frozen {
    pub(super) eh: Vec<f32>,
    pub(super) ev: Vec<f32>,
}

/// What one fixed-point iteration freezes: the level's size, motion tensors and flow, the
/// current increments, and the parameters.
#[derive(Clone, Copy)]
pub(super) struct Current<'a> {
    pub(super) w: usize,
    pub(super) h: usize,
    pub(super) jd: &'a Soa,
    pub(super) jg: &'a Soa,
    pub(super) f: &'a Field,
    pub(super) du: &'a [f32],
    pub(super) dv: &'a [f32],
    pub(super) p: &'a FlowParams,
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
    pub(super) fn new(n: usize) -> Self {
        Self { eh: vec![0f32; n], ev: vec![0f32; n] }
    }

    /// Freezes Ψ' at the current increment `(du, dv)` and packs the system of
    /// `(A + Σ s_n) du = b + Σ s_n (u_n − u) + Σ s_n du_n` into `packed`, with the increments:
    /// first the smoothness weights of the edges right of (`eh`) and below (`ev`) each pixel
    /// (0 past the borders), then, a row at a time, the data weights, neighbour sums and
    /// coefficients, packed while the row is still in cache. Each pass runs over bands of rows
    /// in parallel; the arithmetic, and its order, is that of one raster pass that reads its
    /// left and upper neighbours' fresh edge weights.
    pub(super) fn freeze(&mut self, c: &Current<'_>, packed: &mut Packed) {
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
    let plane = |c: usize| span(j.plane(c), q0, w);
    let (j0, j1, j2, j3, j4, j5) = (plane(0), plane(1), plane(2), plane(3), plane(4), plane(5));
    let (du, dv) = (&du[..w], &dv[..w]);
    for i in 0..w {
        let (a, b) = (du[i], dv[i]);
        let e = j0[i] * a * a + 2.0 * j1[i] * a * b + j2[i] * b * b + 2.0 * (j3[i] * a + j4[i] * b) + j5[i];
        out[i] = k * psi_prime(e.max(0.0));
    }
}
