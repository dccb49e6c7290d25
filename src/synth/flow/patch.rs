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
}

impl Template {
    fn new(t: &Plane, tx: &Plane, ty: &Plane, x0: usize, y0: usize, ps: usize, normalise: bool) -> Self {
        let n = ps * ps;
        let (mut values, mut gx, mut gy) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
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
        Self { x0, y0, ps, values, gx, gy }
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
            let (fx, fy) = (ox as usize, oy as usize);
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

    /// Inverse-compositional Gauss–Newton from `init`; falls back to `init` when the patch
    /// has no texture, the error grew, or the search ran further than a patch side.
    fn search(&self, s: &Plane, init: (f32, f32), p: &FlowParams, r: &mut [f32]) -> (f32, f32) {
        let normalise = p.mean_normalization;
        let (mut h11, mut h12, mut h22) = (0f64, 0f64, 0f64);
        for (&gx, &gy) in self.gx.iter().zip(&self.gy) {
            let (gx, gy) = (f64::from(gx), f64::from(gy));
            h11 += gx * gx;
            h12 += gx * gy;
            h22 += gy * gy;
        }
        let det = h11 * h22 - h12 * h12;
        let (half_trace, n) = (0.5 * (h11 + h22), (self.ps * self.ps) as f64);
        let lambda_min = half_trace - (half_trace * half_trace - det).max(0.0).sqrt();
        if lambda_min <= f64::from(p.min_texture) * n || det <= 0.0 {
            return init;
        }
        let e0 = self.residuals(s, init, normalise, r);
        let mut u = init;
        for _ in 0..p.iterations {
            self.residuals(s, u, normalise, r);
            let (mut b1, mut b2) = (0f64, 0f64);
            for ((&gx, &gy), &rv) in self.gx.iter().zip(&self.gy).zip(r.iter()) {
                b1 += f64::from(gx * rv);
                b2 += f64::from(gy * rv);
            }
            let du = ((h22 * b1 - h12 * b2) / det) as f32;
            let dv = ((h11 * b2 - h12 * b1) / det) as f32;
            u = (u.0 - du, u.1 - dv);
            if du * du + dv * dv < 1e-6 {
                break;
            }
        }
        let e1 = self.residuals(s, u, normalise, r);
        let limit = self.ps as f32;
        let worse = e1.is_nan() || e1 > e0;
        if worse || (u.0 - init.0).abs() > limit || (u.1 - init.1).abs() > limit {
            return init;
        }
        u
    }
}

/// One DIS level: inverse search of every grid patch from `init` (sampled at the patch
/// centre), then densification into a field of the level's size.
pub(super) fn search_level(t: &Plane, s: &Plane, init: &Field, p: &FlowParams) -> Field {
    let (w, h) = (t.w, t.h);
    let ps = p.patch_size.clamp(1, w.min(h));
    let normalise = p.mean_normalization;
    let (tx, ty) = t.gradients();
    let mut num_u = vec![0f32; w * h];
    let mut num_v = vec![0f32; w * h];
    let mut den = vec![0f32; w * h];
    let centre = (ps as f32 - 1.0) * 0.5;
    let floor = p.weight_floor.max(1e-6);
    // The patches are independent: search them in parallel (each worker with its own residual
    // buffer), keeping each one's flow and densification weights; then add them up in grid
    // order, so the field is the same as a serial run's, bit for bit.
    let corners: Vec<(usize, usize)> =
        grid(h, ps, p.stride).into_iter().flat_map(|y0| grid(w, ps, p.stride).into_iter().map(move |x0| (x0, y0))).collect();
    let solved: Vec<((f32, f32), Vec<f32>)> = corners
        .par_iter()
        .map_init(
            || vec![0f32; ps * ps],
            |r, &(x0, y0)| {
                let tpl = Template::new(t, &tx, &ty, x0, y0, ps, normalise);
                let start = init.sample(x0 as f32 + centre, y0 as f32 + centre);
                let u = tpl.search(s, start, p, r);
                tpl.residuals(s, u, normalise, r);
                (u, r.iter().map(|v| 1.0 / v.abs().max(floor)).collect())
            },
        )
        .collect();
    for (&(x0, y0), (u, weights)) in corners.iter().zip(&solved) {
        let mut k = 0;
        for y in y0..y0 + ps {
            for x in x0..x0 + ps {
                let wgt = weights[k];
                let q = y * w + x;
                num_u[q] += wgt * u.0;
                num_v[q] += wgt * u.1;
                den[q] += wgt;
                k += 1;
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The stencil path of `residuals` (patch inside the source) gives the per-pixel bilinear
    /// samples of `Plane::sample`, and the clamped path is taken at the border.
    #[test]
    fn residuals_match_pixel_by_pixel_sampling() {
        let (w, h) = (23, 19);
        let data: Vec<f32> = (0..w * h).map(|i| ((i * 37 % 101) as f32 / 101.0).sin()).collect();
        let t = Plane { w, h, data: data.iter().map(|v| v * 0.5).collect() };
        let s = Plane { w, h, data };
        let (tx, ty) = t.gradients();
        for &(x0, y0, u) in &[(5usize, 4usize, (1.37f32, -2.81f32)), (0, 0, (-0.6, 0.25)), (15, 11, (0.9, 0.4)), (7, 3, (3.0, 2.0))] {
            let tpl = Template::new(&t, &tx, &ty, x0, y0, 8, false);
            let mut r = vec![0f32; 64];
            let e = tpl.residuals(&s, u, false, &mut r);
            let mut want = 0f32;
            for y in 0..8 {
                for x in 0..8 {
                    let v = s.sample((x0 + x) as f32 + u.0, (y0 + y) as f32 + u.1) - t.at(x0 + x, y0 + y);
                    assert!((r[y * 8 + x] - v).abs() < 1e-5, "{x0},{y0} {u:?} at ({x},{y}): {} vs {v}", r[y * 8 + x]);
                    want += v * v;
                }
            }
            assert!((e - want).abs() < 1e-4 * want.max(1.0));
        }
    }
}
