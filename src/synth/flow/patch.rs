//! The patch stage of DIS (Kroeger et al. 2016, §2.1–2.2): inverse search and densification.
//!
//! Each square patch of the *target* on a regular grid finds the translation `u` that
//! minimises `Σ_x [source(x + u) − target(x)]²` by inverse-compositional Lucas–Kanade: the
//! linearisation is taken on the template (target) side, so its gradients and the 2×2
//! Gauss–Newton Hessian are computed once per patch and every iteration only resamples the
//! source. The overlapping patch flows are then averaged into a dense field, each pixel
//! weighting patch `i` by `1 / max(floor, |source(x + u_i) − target(x)|)`.

use rayon::prelude::*;

use super::{Field, FlowParams, Plane};
use crate::simd::floor_index;

mod avx;
use avx::Avx;

/// Top-left corners of patches of side `ps` covering `0..n` with the given stride; the last
/// one is flush with the far border so every pixel is covered.
fn grid(n: usize, ps: usize, stride: usize) -> Vec<usize> {
    let last = n - ps;
    let mut out: Vec<usize> = (0..=last).step_by(stride.max(1)).collect();
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// A patch of the target with its precomputed template data.
struct Template {
    x0: usize,
    y0: usize,
    ps: usize,
    values: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    /// The Gauss–Newton Hessian `[Σgx², Σgx·gy, Σgy²]` of the (normalised) gradients.
    hessian: [f32; 3],
    /// AVX2, where this CPU has it, for [`Template::moments`].
    avx: Avx,
}

impl Template {
    /// Buffers for patches of side `ps`; [`Template::load`] fills them.
    fn empty(ps: usize) -> Self {
        let n = ps * ps;
        let (values, gx, gy) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        Self { x0: 0, y0: 0, ps, values, gx, gy, hessian: [0.0; 3], avx: Avx::new() }
    }

    /// The patch of `t` at `(x0, y0)`, with the gradients `tx`, `ty`, reusing the buffers.
    #[inline(always)]
    fn load(&mut self, t: &Plane, tx: &Plane, ty: &Plane, x0: usize, y0: usize, normalise: bool) {
        let ps = self.ps;
        let n = ps * ps;
        let Self { values, gx, gy, .. } = self;
        values.clear();
        gx.clear();
        gy.clear();
        for y in y0..y0 + ps {
            let row = y * t.w + x0..y * t.w + x0 + ps;
            values.extend_from_slice(&t.data[row.clone()]);
            gx.extend_from_slice(&tx.data[row.clone()]);
            gy.extend_from_slice(&ty.data[row]);
        }
        if normalise {
            // Residuals get their mean removed; so must the template's gradients.
            let k = 1.0 / n as f32;
            let (mx, my) = (gx.iter().sum::<f32>() * k, gy.iter().sum::<f32>() * k);
            gx.iter_mut().for_each(|g| *g -= mx);
            gy.iter_mut().for_each(|g| *g -= my);
        }
        let mut hess = [0f64; 3];
        for (&a, &b) in gx.iter().zip(gy.iter()) {
            let (a, b) = (f64::from(a), f64::from(b));
            hess[0] += a * a;
            hess[1] += a * b;
            hess[2] += b * b;
        }
        self.hessian = hess.map(|v| v as f32);
        (self.x0, self.y0) = (x0, y0);
    }

    /// Only the patch's values (all that [`Template::residuals`] reads), for the densification.
    fn load_values(&mut self, t: &Plane, x0: usize, y0: usize) {
        let ps = self.ps;
        self.values.clear();
        for y in y0..y0 + ps {
            self.values.extend_from_slice(&t.data[y * t.w + x0..y * t.w + x0 + ps]);
        }
        (self.x0, self.y0) = (x0, y0);
    }

    #[cfg(test)]
    fn new(t: &Plane, tx: &Plane, ty: &Plane, x0: usize, y0: usize, ps: usize, normalise: bool) -> Self {
        let mut tpl = Self::empty(ps);
        tpl.load(t, tx, ty, x0, y0, normalise);
        tpl
    }

    /// Residuals `source(x + u) − target(x)` (mean-normalised if the template is) into `r`;
    /// returns their sum of squares.
    fn residuals(&self, s: &Plane, u: (f32, f32), normalise: bool, r: &mut [f32]) -> f32 {
        let ps = self.ps;
        let (ox, oy) = (self.x0 as f32 + u.0, self.y0 as f32 + u.1);
        // Every sample of the patch shares one fractional offset: where the whole patch lies
        // inside the source (no clamping), its bilinear samples are one 2×2 stencil with fixed
        // weights over contiguous rows, which vectorises; else sample pixel by pixel.
        let inside = |o: f32, n: usize| o >= 0.0 && o + ((ps - 1) as f32) < (n - 1) as f32;
        if ps >= 1 && inside(ox, s.w) && inside(oy, s.h) {
            let (fx, fy) = (floor_index(ox), floor_index(oy));
            let (wx, wy) = (ox - fx as f32, oy - fy as f32);
            let w = s.w;
            for (y, (out, want)) in r.chunks_exact_mut(ps).zip(self.values.chunks_exact(ps)).enumerate() {
                let top = &s.data[(fy + y) * w + fx..(fy + y) * w + fx + ps + 1];
                let bottom = &s.data[(fy + y + 1) * w + fx..(fy + y + 1) * w + fx + ps + 1];
                for x in 0..ps {
                    let t = (1.0 - wx) * top[x] + wx * top[x + 1];
                    let b = (1.0 - wx) * bottom[x] + wx * bottom[x + 1];
                    out[x] = (1.0 - wy) * t + wy * b - want[x];
                }
            }
        } else {
            let mut k = 0;
            for y in 0..ps {
                let sy = (self.y0 + y) as f32 + u.1;
                for x in 0..ps {
                    r[k] = s.sample((self.x0 + x) as f32 + u.0, sy) - self.values[k];
                    k += 1;
                }
            }
        }
        if normalise {
            let m = r.iter().sum::<f32>() / r.len() as f32;
            r.iter_mut().for_each(|v| *v -= m);
        }
        r.iter().map(|v| v * v).sum()
    }

    /// `[Σr, Σr², Σgx·r, Σgy·r]` of the raw residuals `r = source(x + u) − target(x)` in one
    /// pass (no buffer), with the template's (mean-normalised) gradients: the Gauss–Newton
    /// right-hand side needs no mean subtraction, since normalised gradients sum to zero.
    #[inline(always)]
    fn moments(&self, s: &Plane, u: (f32, f32)) -> [f32; 4] {
        const L: usize = 8;
        let ps = self.ps;
        let (ox, oy) = (self.x0 as f32 + u.0, self.y0 as f32 + u.1);
        let inside = |o: f32, n: usize| o >= 0.0 && o + ((ps - 1) as f32) < (n - 1) as f32;
        let mut acc = [[0f32; L]; 4];
        let add = |acc: &mut [[f32; L]; 4], k: usize, r: f32, gx: f32, gy: f32| {
            acc[0][k] += r;
            acc[1][k] += r * r;
            acc[2][k] += gx * r;
            acc[3][k] += gy * r;
        };
        if ps >= 1 && inside(ox, s.w) && inside(oy, s.h) {
            let (fx, fy) = (floor_index(ox), floor_index(oy));
            let (wx, wy) = (ox - fx as f32, oy - fy as f32);
            let (w00, w01, w10, w11) = ((1.0 - wx) * (1.0 - wy), wx * (1.0 - wy), (1.0 - wx) * wy, wx * wy);
            let w = s.w;
            if let Some(acc) = self.avx.moments(self, s, (fx, fy), [w00, w01, w10, w11]) {
                return acc.map(|lanes| lanes.iter().sum());
            }
            for y in 0..ps {
                let top = &s.data[(fy + y) * w + fx..(fy + y) * w + fx + ps + 1];
                let bottom = &s.data[(fy + y + 1) * w + fx..(fy + y + 1) * w + fx + ps + 1];
                let row = y * ps..(y + 1) * ps;
                let (want, gx, gy) = (&self.values[row.clone()], &self.gx[row.clone()], &self.gy[row]);
                // Lanes of L independent sums, so that the loop vectorises without reassociation,
                // over fixed-size chunks, so that no bounds check sits between the lanes.
                let full = ps / L * L;
                for x0 in (0..full).step_by(L) {
                    let (Ok(t), Ok(b)) = (chunk::<{ L + 1 }>(top, x0), chunk::<{ L + 1 }>(bottom, x0)) else {
                        unreachable!("chunks of L + 1 samples")
                    };
                    let (Ok(want), Ok(gx), Ok(gy)) = (chunk::<L>(want, x0), chunk::<L>(gx, x0), chunk::<L>(gy, x0)) else {
                        unreachable!("chunks of L values")
                    };
                    for k in 0..L {
                        let r = w00 * t[k] + w01 * t[k + 1] + w10 * b[k] + w11 * b[k + 1] - want[k];
                        add(&mut acc, k, r, gx[k], gy[k]);
                    }
                }
                for x in full..ps {
                    let r = w00 * top[x] + w01 * top[x + 1] + w10 * bottom[x] + w11 * bottom[x + 1] - want[x];
                    add(&mut acc, 0, r, gx[x], gy[x]);
                }
            }
        } else {
            let mut k = 0;
            for y in 0..ps {
                let sy = (self.y0 + y) as f32 + u.1;
                for x in 0..ps {
                    let r = s.sample((self.x0 + x) as f32 + u.0, sy) - self.values[k];
                    add(&mut acc, 0, r, self.gx[k], self.gy[k]);
                    k += 1;
                }
            }
        }
        acc.map(|lanes| lanes.iter().sum())
    }

    /// The patch's squared residual from its moments (mean-normalised if asked).
    #[inline(always)]
    fn ssd(&self, m: &[f32; 4], normalise: bool) -> f32 {
        if normalise {
            (m[1] - m[0] * m[0] / (self.ps * self.ps) as f32).max(0.0)
        } else {
            m[1]
        }
    }

    /// Squared residual of the patch at flow `u`.
    #[inline(always)]
    fn cost(&self, s: &Plane, u: (f32, f32), normalise: bool) -> f32 {
        self.ssd(&self.moments(s, u), normalise)
    }

    /// Inverse-compositional Gauss–Newton from `init` for at most `iterations` steps, stopping
    /// once a step no longer lowers the patch's squared residual (as OpenCV's DIS) or is tiny;
    /// returns the best flow evaluated, or `init` when the patch has no texture or the best lies
    /// further than a patch side from it.
    #[inline(always)]
    fn search(&self, s: &Plane, init: (f32, f32), p: &FlowParams, iterations: usize) -> (f32, f32) {
        let normalise = p.mean_normalization;
        let [h11, h12, h22] = self.hessian.map(f64::from);
        let det = h11 * h22 - h12 * h12;
        let (half_trace, n) = (0.5 * (h11 + h22), (self.ps * self.ps) as f64);
        let lambda_min = half_trace - (half_trace * half_trace - det).max(0.0).sqrt();
        if lambda_min <= f64::from(p.min_texture) * n || det <= 0.0 {
            return init;
        }
        let (i11, i12, i22) = ((h22 / det) as f32, (-h12 / det) as f32, (h11 / det) as f32);
        let (mut best, mut best_e) = (init, f32::INFINITY);
        let mut u = init;
        for step in 0..=iterations {
            let m = self.moments(s, u);
            let e = self.ssd(&m, normalise);
            if e.is_nan() || e >= best_e {
                break;
            }
            (best, best_e) = (u, e);
            if step == iterations {
                break;
            }
            let (du, dv) = (i11 * m[2] + i12 * m[3], i12 * m[2] + i22 * m[3]);
            u = (u.0 - du, u.1 - dv);
            if du * du + dv * dv < 1e-6 {
                break;
            }
        }
        let limit = self.ps as f32;
        if (best.0 - init.0).abs() > limit || (best.1 - init.1).abs() > limit {
            return init;
        }
        best
    }
}

/// `v[x0..x0 + N]` as an array reference.
#[inline(always)]
fn chunk<const N: usize>(v: &[f32], x0: usize) -> Result<&[f32; N], std::array::TryFromSliceError> {
    <&[f32; N]>::try_from(&v[x0..x0 + N])
}

/// Patch rows per stripe of the spatial propagation: stripes are searched in parallel and
/// flows propagate only within one, so the stripes are a fixed size (not one per thread) and
/// the field does not depend on the number of threads.
const STRIPE_ROWS: usize = 6;

/// One DIS level: inverse search of every grid patch from `init` (sampled at the patch
/// centre), then densification into a field of the level's size.
///
/// With `p.spatial_propagation` (as OpenCV's DIS), the search runs in two passes over each
/// stripe of patch rows, forward (left to right, top to bottom) and backward, each with half the
/// iterations; before its descent a patch starts from whichever of its own flow and that of the
/// neighbour just visited on its row and in the row before explains it best (least squared,
/// mean-normalised residual), so a patch that cannot find the motion on its own (too little
/// texture, too far from its start) takes a neighbour's.
pub(super) fn search_level(t: &Plane, s: &Plane, init: &Field, p: &FlowParams) -> Field {
    let (w, h) = (t.w, t.h);
    let ps = p.patch_size.clamp(1, w.min(h));
    let normalise = p.mean_normalization;
    let (tx, ty) = t.gradients();
    let centre = (ps as f32 - 1.0) * 0.5;
    let floor = p.weight_floor.max(1e-6);
    let (ys, xs) = (grid(h, ps, p.stride), grid(w, ps, p.stride));
    let ws = xs.len();
    let mut flows: Vec<(f32, f32)> =
        ys.iter().flat_map(|&y0| xs.iter().map(move |&x0| init.sample(x0 as f32 + centre, y0 as f32 + centre))).collect();
    // Stripes of patch rows are independent: search them in parallel (each worker with its own
    // template buffers). Rows within a stripe are visited in order, so the field
    // is the same as a serial run's, bit for bit.
    let rows = if p.spatial_propagation { STRIPE_ROWS } else { 1 };
    flows.par_chunks_mut(rows * ws).zip(ys.par_chunks(rows)).for_each_init(
        || Template::empty(ps),
        |tpl, (stripe, y_rows)| {
            crate::simd::wide(
                #[inline(always)]
                || search_stripe(t, s, (&tx, &ty), tpl, stripe, (y_rows, &xs), p),
            );
        },
    );
    // Each patch's per-pixel weights in parallel, then the sums in patch order (as a serial
    // run's, bit for bit).
    let area = ps * ps;
    let mut weights = vec![0f32; flows.len() * area];
    weights.par_chunks_mut(area).zip(flows.par_iter()).enumerate().for_each_init(
        || Template::empty(ps),
        |tpl, (k, (wk, &u))| {
            tpl.load_values(t, xs[k % ws], ys[k / ws]);
            tpl.residuals(s, u, normalise, wk);
            wk.iter_mut().for_each(|r| *r = 1.0 / r.abs().max(floor));
        },
    );
    let mut num_u = vec![0f32; w * h];
    let mut num_v = vec![0f32; w * h];
    let mut den = vec![0f32; w * h];
    for (k, (&u, wk)) in flows.iter().zip(weights.chunks_exact(area)).enumerate() {
        let (x0, y0) = (xs[k % ws], ys[k / ws]);
        let mut q0 = y0 * w + x0;
        for row in wk.chunks_exact(ps) {
            for (x, &wgt) in row.iter().enumerate() {
                let q = q0 + x;
                num_u[q] += wgt * u.0;
                num_v[q] += wgt * u.1;
                den[q] += wgt;
            }
            q0 += w;
        }
    }
    let mut out = init.clone();
    for q in 0..w * h {
        if den[q] > 0.0 {
            out.u[q] = num_u[q] / den[q];
            out.v[q] = num_v[q] / den[q];
        }
    }
    out
}

/// The two-pass (or one-pass) search of one stripe of patch rows, in order (see
/// [`search_level`]).
#[inline(always)]
fn search_stripe(
    t: &Plane,
    s: &Plane,
    (tx, ty): (&Plane, &Plane),
    tpl: &mut Template,
    stripe: &mut [(f32, f32)],
    (y_rows, xs): (&[usize], &[usize]),
    p: &FlowParams,
) {
    let (ws, normalise) = (xs.len(), p.mean_normalization);
    let passes = if p.spatial_propagation { 2 } else { 1 };
    let iterations = (p.iterations / passes).max(1);
    let n_rows = y_rows.len();
    for pass in 0..passes {
        let forward = pass % 2 == 0;
        for i in 0..n_rows {
            let is = if forward { i } else { n_rows - 1 - i };
            for j in 0..ws {
                let js = if forward { j } else { ws - 1 - j };
                tpl.load(t, tx, ty, xs[js], y_rows[is], normalise);
                let k = is * ws + js;
                let mut from = stripe[k];
                if p.spatial_propagation {
                    let mut best = tpl.cost(s, from, normalise);
                    let before_col = if forward { js.checked_sub(1) } else { Some(js + 1).filter(|&c| c < ws) };
                    let before_row = if forward { is.checked_sub(1) } else { Some(is + 1).filter(|&c| c < n_rows) };
                    let neighbours = [before_col.map(|c| is * ws + c), before_row.map(|c| c * ws + js)];
                    for q in neighbours.into_iter().flatten() {
                        let e = tpl.cost(s, stripe[q], normalise);
                        if e < best {
                            best = e;
                            from = stripe[q];
                        }
                    }
                }
                stripe[k] = tpl.search(s, from, p, iterations);
            }
        }
    }
}

#[cfg(test)]
mod tests;
