//! Dense optical flow by Dense Inverse Search (DIS; Kroeger, Timofte, Dai & Van Gool, "Fast
//! Optical Flow using Dense Inverse Search", ECCV 2016).
//!
//! Detail transfer (paper §3.3.1) warps nearby real frames onto a generated frame along a
//! dense flow; the paper used DeepFlow, we use DIS, which is accurate enough for the small,
//! smooth motions between neighbouring face frames and costs a few milliseconds per 128² pair.
//!
//! Coarse to fine over a ×2 area pyramid: at every level, square patches on a grid with
//! overlap are each aligned by inverse-compositional Lucas–Kanade (`patch`), initialised
//! from the upsampled coarser flow or, where that explains the patch better, a neighbouring
//! patch's flow (spatial propagation, as OpenCV's DIS); the patch flows are averaged into a dense field, weighted
//! by how well each explains each pixel; then a few fixed-point/SOR iterations of a
//! variational energy (brightness and gradient constancy plus smoothness, `variational`)
//! polish it.
//!
//! Convention (that of [`crate::image_buf::warp_cpu`]): the flow `u` returned by
//! [`dis_flow`]`(target, source, …)` is a `2 × h × w` field, channel 0 = x and channel 1 = y
//! offsets in pixels, such that `target(p) ≈ source(p + u(p))`, i.e.
//! `warp_cpu(source, &u) ≈ target`. Flow is computed on the grey image (mean of
//! the channels). [`dis_flow_pair`] computes the flows both ways, [`consistent`] checks one
//! against the other.

use rayon::prelude::*;

use crate::image_buf::PlanarRef;
use crate::simd::floor_index;

mod bands;
mod pair;
mod patch;
mod planes;
mod sor;
mod variational;

pub use pair::{consistent, dis_flow_pair};

/// Parameters of [`dis_flow`]. The defaults were tuned on 128² and 256² frames of the demo
/// face clip (see `tests/flow.rs`): close to OpenCV's "medium" DIS preset (spatial propagation
/// included), but down to the full-resolution level.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowParams {
    /// Side of the square patches, in pixels.
    pub patch_size: usize,
    /// Distance between neighbouring patches (smaller than `patch_size` for overlap).
    pub stride: usize,
    /// Gauss–Newton iterations of the inverse search per patch.
    pub iterations: usize,
    /// The pyramid is halved while its smaller side stays at least this large.
    pub min_size: usize,
    /// Upper bound on the number of pyramid levels (1 = full resolution only).
    pub max_levels: usize,
    /// The finest level searched and refined (0 = full resolution; 1 = half, as OpenCV's
    /// "medium" preset): the flow of that level is upsampled bilinearly to full resolution.
    pub finest_level: usize,
    /// Patches whose structure tensor's smaller eigenvalue, per pixel, is below this (squared
    /// intensity per pixel², on the [0, 1] scale) are too flat to align and keep their
    /// initial flow: without it, sensor noise on plain walls yields random flows of pixels.
    pub min_texture: f32,
    /// Compare patches after subtracting their means (robust to brightness changes).
    pub mean_normalization: bool,
    /// Let each patch start from a neighbour's flow where that explains it better (two passes,
    /// forward and backward, over stripes of patch rows, each with half the iterations), as
    /// OpenCV's DIS does.
    pub spatial_propagation: bool,
    /// Floor on the photometric error in the densification weights `1 / max(floor, |d|)`
    /// (the paper's floor of 1 on a 0–255 scale is 1/255 here).
    pub weight_floor: f32,
    /// Fixed-point (outer) iterations of the variational refinement per level; 0 disables it.
    pub variational_iterations: usize,
    /// SOR sweeps per fixed-point iteration.
    pub sor_iterations: usize,
    /// SOR over-relaxation factor, in (0, 2).
    pub sor_omega: f32,
    /// Smoothness weight of the variational energy.
    pub alpha: f32,
    /// Brightness-constancy weight.
    pub delta: f32,
    /// Gradient-constancy weight.
    pub gamma: f32,
}

impl Default for FlowParams {
    fn default() -> Self {
        Self {
            patch_size: 8,
            stride: 4,
            iterations: 16,
            min_size: 16,
            max_levels: 8,
            finest_level: 0,
            min_texture: 1e-5,
            mean_normalization: true,
            spatial_propagation: true,
            weight_floor: 1.0 / 255.0,
            variational_iterations: 10,
            sor_iterations: 5,
            sor_omega: 1.9,
            alpha: 5.0,
            delta: 5.0,
            gamma: 10.0,
        }
    }
}

impl FlowParams {
    /// The parameters of OpenCV's DIS "medium" preset (`DISOPTICAL_FLOW_PRESET_MEDIUM`,
    /// OpenCV 4–5: finest scale 1, patch 8, stride 3, 25 gradient-descent iterations, 5
    /// variational iterations of 5 SOR sweeps, α = 20, δ = 5, γ = 10, coarsest level the one
    /// whose side is about 4 patches), for timing this implementation against OpenCV's on the
    /// same work (`chad bench flow`, `benches/opencv_flow.py`), spatial propagation included.
    pub fn opencv_medium() -> Self {
        Self {
            patch_size: 8,
            stride: 3,
            iterations: 25,
            min_size: 32,
            finest_level: 1,
            variational_iterations: 5,
            sor_iterations: 5,
            alpha: 20.0,
            spatial_propagation: true,
            ..Self::default()
        }
    }

    /// The flow between the warp method's keys: OpenCV's medium preset ([`Self::opencv_medium`],
    /// the flow searched and refined at half resolution, then upsampled) with the default's
    /// smoothness weight α = 5. Searched on a quarter of the default's pixels; on the held-out
    /// gaps of three recordings its in-betweens score as well as or better than the default's,
    /// where the medium preset's stronger smoothing (α = 20) at half resolution lost on the clip
    /// with the most motion (`docs/methods.md`, key flow).
    pub fn between_keys() -> Self {
        Self { alpha: 5.0, ..Self::opencv_medium() }
    }
}

/// A single-channel image, row-major.
#[derive(Debug, Clone)]
struct Plane {
    w: usize,
    h: usize,
    data: Vec<f32>,
}

impl Plane {
    /// Mean of the channels of a planar `c × h × w` image.
    fn grey(image: PlanarRef<'_>) -> Self {
        let (c, h, w, hw) = (image.c(), image.h(), image.w(), image.hw());
        let image = image.data();
        let mut data = vec![0f32; hw];
        for ch in image.chunks_exact(hw).take(c) {
            for (d, &v) in data.iter_mut().zip(ch) {
                *d += v;
            }
        }
        let k = 1.0 / c.max(1) as f32;
        data.iter_mut().for_each(|d| *d *= k);
        Self { w, h, data }
    }

    fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.w + x]
    }

    /// Bilinear sample at `(x, y)`, clamped to the image exactly as `warp_cpu` does.
    #[inline(always)]
    fn sample(&self, x: f32, y: f32) -> f32 {
        let (w, h) = (self.w, self.h);
        let px = x.clamp(0.0, (w - 1) as f32);
        let py = y.clamp(0.0, (h - 1) as f32);
        // Non-negative after the clamp, so truncation is the floor (and much cheaper than
        // `floor`, a libm call without SSE4.1).
        let x0 = (floor_index(px) as f32).min((w - 2) as f32);
        let y0 = (floor_index(py) as f32).min((h - 2) as f32);
        let (wx, wy) = (px - x0, py - y0);
        let q = floor_index(y0) * w + floor_index(x0);
        let s = &self.data;
        let top = (1.0 - wx) * s[q] + wx * s[q + 1];
        let bottom = (1.0 - wx) * s[q + w] + wx * s[q + w + 1];
        (1.0 - wy) * top + wy * bottom
    }

    /// Half size by 2×2 averaging (an odd last row or column is dropped).
    fn downsample(&self) -> Self {
        let (w, h) = (self.w / 2, self.h / 2);
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let s = self.at(2 * x, 2 * y) + self.at(2 * x + 1, 2 * y) + self.at(2 * x, 2 * y + 1) + self.at(2 * x + 1, 2 * y + 1);
                data.push(0.25 * s);
            }
        }
        Self { w, h, data }
    }

    /// Central differences (one-sided at the borders): `(∂x, ∂y)`. Bands of rows in parallel.
    #[inline(always)]
    fn gradients(&self) -> (Self, Self) {
        let (w, h) = (self.w, self.h);
        let (mut gx, mut gy) = (vec![0f32; w * h], vec![0f32; w * h]);
        bands::bands(w, h, [&mut gx[..], &mut gy[..]], &|y0, y1, [gx, gy]| {
            crate::simd::wide(
                #[inline(always)]
                || {
                    for y in y0..y1 {
                        let out = (y - y0) * w..(y - y0 + 1) * w;
                        self.dx_row(y, &mut gx[out.clone()]);
                        self.dy_row(y, &mut gy[out]);
                    }
                },
            );
        });
        (Self { w, h, data: gx }, Self { w, h, data: gy })
    }

    /// The ∂y of [`Plane::gradients`] alone.
    #[inline(always)]
    fn dy(&self) -> Self {
        let (w, h) = (self.w, self.h);
        let mut gy = vec![0f32; w * h];
        bands::bands(w, h, [&mut gy[..]], &|y0, y1, [gy]| {
            crate::simd::wide(
                #[inline(always)]
                || (y0..y1).for_each(|y| self.dy_row(y, &mut gy[(y - y0) * w..(y - y0 + 1) * w])),
            );
        });
        Self { w, h, data: gy }
    }

    /// Row `y` of ∂x: `(v[x + 1] − v[x − 1]) / 2` inside, one-sided differences at the ends
    /// (the half is exact, so this is the division by the span bit for bit).
    #[inline(always)]
    fn dx_row(&self, y: usize, out: &mut [f32]) {
        let w = self.w;
        let r = &self.data[y * w..(y + 1) * w];
        if w < 2 {
            out.fill(0.0);
            return;
        }
        out[0] = r[1] - r[0];
        out[w - 1] = r[w - 1] - r[w - 2];
        for ((o, a), b) in out[1..w - 1].iter_mut().zip(&r[..w - 2]).zip(&r[2..]) {
            *o = (b - a) * 0.5;
        }
    }

    /// Row `y` of ∂y, as [`Plane::dx_row`] down the columns.
    #[inline(always)]
    fn dy_row(&self, y: usize, out: &mut [f32]) {
        let (w, h) = (self.w, self.h);
        let row = |k: usize| &self.data[k * w..(k + 1) * w];
        if h < 2 {
            out.fill(0.0);
            return;
        }
        let (a, b, k) = match y {
            0 => (row(0), row(1), 1.0),
            y if y + 1 == h => (row(h - 2), row(h - 1), 1.0),
            y => (row(y - 1), row(y + 1), 0.5),
        };
        for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
            *o = (b - a) * k;
        }
    }
}

/// A flow field at one pyramid level: `u` = x offsets, `v` = y offsets, row-major.
#[derive(Debug, Clone)]
struct Field {
    w: usize,
    h: usize,
    u: Vec<f32>,
    v: Vec<f32>,
}

impl Field {
    fn zeros(w: usize, h: usize) -> Self {
        Self { w, h, u: vec![0.0; w * h], v: vec![0.0; w * h] }
    }

    /// Bilinear interpolation of the field at a (clamped) position.
    #[inline(always)]
    fn sample(&self, x: f32, y: f32) -> (f32, f32) {
        let px = x.clamp(0.0, (self.w - 1) as f32);
        let py = y.clamp(0.0, (self.h - 1) as f32);
        let (x0, y0) = (floor_index(px), floor_index(py));
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (wx, wy) = (px - x0 as f32, py - y0 as f32);
        let lerp = |f: &[f32]| {
            let top = (1.0 - wx) * f[y0 * self.w + x0] + wx * f[y0 * self.w + x1];
            let bottom = (1.0 - wx) * f[y1 * self.w + x0] + wx * f[y1 * self.w + x1];
            (1.0 - wy) * top + wy * bottom
        };
        (lerp(&self.u), lerp(&self.v))
    }

    /// The field on a level twice as fine (`w × h`), offsets doubled. Coarse pixel `i`
    /// averages fine pixels `2i` and `2i + 1`, so fine `x` sits at coarse `(x − ½) / 2`.
    /// [`Field::sample`]'s arithmetic with the taps of each column and row computed once; rows in
    /// parallel.
    fn upsample(&self, w: usize, h: usize) -> Self {
        // Bilinear taps `(i0, i1, weight of i1)` of fine position `i` on a coarse axis of `n`.
        let taps = |i: usize, n: usize| {
            let p = ((i as f32 - 0.5) * 0.5).clamp(0.0, (n - 1) as f32);
            let i0 = floor_index(p);
            (i0, (i0 + 1).min(n - 1), p - i0 as f32)
        };
        let cols: Vec<(usize, usize, f32)> = (0..w).map(|x| taps(x, self.w)).collect();
        let mut out = Self::zeros(w, h);
        let lerp = |f: &[f32], (y0, y1, wy): (usize, usize, f32), (x0, x1, wx): (usize, usize, f32)| {
            let top = (1.0 - wx) * f[y0 * self.w + x0] + wx * f[y0 * self.w + x1];
            let bottom = (1.0 - wx) * f[y1 * self.w + x0] + wx * f[y1 * self.w + x1];
            (1.0 - wy) * top + wy * bottom
        };
        out.u.par_chunks_mut(w).zip(out.v.par_chunks_mut(w)).enumerate().for_each(|(y, (ru, rv))| {
            let ty = taps(y, self.h);
            for ((u, v), &tx) in ru.iter_mut().zip(rv.iter_mut()).zip(&cols) {
                *u = 2.0 * lerp(&self.u, ty, tx);
                *v = 2.0 * lerp(&self.v, ty, tx);
            }
        });
        out
    }
}

/// Dense flow `u` (`2 × h × w`, channel 0 = x, 1 = y, in pixels) such that
/// `warp_cpu(source, &u) ≈ target`, i.e. `target(p) ≈ source(p + u(p))`.
///
/// Both images are planar `c × h × w` in [0, 1], of the same shape; the flow is computed on
/// their channel mean. Images smaller than 2×2 get a zero field.
pub fn dis_flow(target: PlanarRef<'_>, source: PlanarRef<'_>, params: &FlowParams) -> Vec<f32> {
    assert!(target.same_size(source) && target.c() == source.c(), "dis_flow: target and source differ in shape");
    let (c, h, w) = (target.c(), target.h(), target.w());
    if h < 2 || w < 2 || c == 0 {
        return vec![0.0; 2 * h * w];
    }
    // The levels fork a few hundred small parallel jobs (bands of rows, stripes of patches):
    // run from inside the thread pool, each fork is a push onto the worker's own queue, where
    // from outside it every one would be a hand-over to the pool and a wait on a lock.
    if rayon::current_thread_index().is_none() {
        return rayon::scope(|_| flow_levels(target, source, params));
    }
    flow_levels(target, source, params)
}

fn flow_levels(target: PlanarRef<'_>, source: PlanarRef<'_>, params: &FlowParams) -> Vec<f32> {
    let mut targets = vec![Plane::grey(target)];
    let mut sources = vec![Plane::grey(source)];
    let floor = params.min_size.max(2);
    while targets.len() < params.max_levels.max(1) {
        let last = &targets[targets.len() - 1];
        if last.w / 2 < floor || last.h / 2 < floor {
            break;
        }
        let (t, s) = (last.downsample(), sources[sources.len() - 1].downsample());
        targets.push(t);
        sources.push(s);
    }
    let mut field: Option<Field> = None;
    let finest = params.finest_level.min(targets.len() - 1);
    for (level, (t, s)) in targets.iter().zip(&sources).enumerate().rev() {
        let init = match field {
            Some(f) => f.upsample(t.w, t.h),
            None => Field::zeros(t.w, t.h),
        };
        if level < finest {
            // Below the finest level searched: only carry the flow up to full resolution.
            field = Some(init);
            continue;
        }
        let mut f = patch::search_level(t, s, &init, params);
        variational::refine(t, s, &mut f, params);
        field = Some(f);
    }
    match field {
        Some(f) => [f.u, f.v].concat(),
        None => vec![0.0; 2 * target.hw()],
    }
}

/// Mean end-point error `‖a(p) − b(p)‖` between two `2 × h × w` fields over the pixels at
/// least `margin` from every border. NaN when that region is empty.
pub fn mean_epe(a: &[f32], b: &[f32], h: usize, w: usize, margin: usize) -> f32 {
    assert_eq!(a.len(), 2 * h * w, "mean_epe: a size");
    assert_eq!(b.len(), 2 * h * w, "mean_epe: b size");
    let hw = h * w;
    let (mut sum, mut n) = (0f64, 0usize);
    for y in margin..h.saturating_sub(margin) {
        for x in margin..w.saturating_sub(margin) {
            let p = y * w + x;
            let (du, dv) = (a[p] - b[p], a[hw + p] - b[hw + p]);
            sum += f64::from((du * du + dv * dv).sqrt());
            n += 1;
        }
    }
    if n == 0 {
        f32::NAN
    } else {
        (sum / n as f64) as f32
    }
}

#[cfg(test)]
mod tests;
