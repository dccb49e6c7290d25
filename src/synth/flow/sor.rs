//! Red–black SOR on colour-packed planes: the sweeps of the variational refinement
//! ([`super::variational`]) with each colour's pixels (x + y even, odd) stored contiguously, so
//! that a half sweep is plain loops over rows of slices that vectorise.
//!
//! Colour c of row y holds the pixels x = s + 2k, s = (c + y) % 2, at column k + 1 of a plane of
//! `(h + 2) × (half + 2)` (a zero border all round). All four neighbours of such a pixel have
//! the other colour: the pixels above and below sit at the same column, left and right at
//! columns k + s and k + s + 1 of the other colour's row. Edge weights past the image are
//! zero, and unused entries have zero values and a zero inverse diagonal, so every entry takes
//! the same branch-free update — bit for bit the arithmetic of the interleaved sweep.

use super::planes::Planes;

/// The planes of one colour, in this order: the increments `du`, `dv`; the weights of the edges
/// to the left, right, upper and lower neighbour `wl`, `wr`, `wu`, `wd`; `a12`, `cu`, `cv`,
/// `inv_u`, `inv_v`.
const PLANES: usize = 11;
const DU: usize = 0;
const DV: usize = 1;

/// The frozen system of one fixed-point iteration in colour-packed form: both colours' planes,
/// padded (`(h + 2) × stride` values each), [`PLANES`] of colour 0 then [`PLANES`] of colour 1,
/// staggered in one buffer (a half sweep reads thirteen of them at the same position).
#[cfg_attr(test, derive(Debug, PartialEq))]
pub(super) struct Packed {
    w: usize,
    h: usize,
    stride: usize,
    planes: Planes<{ 2 * PLANES }>,
}

/// The interleaved coefficients of the whole image (the reference layout the tests pack).
#[cfg(test)]
pub(super) struct Coefficients<'a> {
    pub eh: &'a [f32],
    pub ev: &'a [f32],
    pub a12: &'a [f32],
    pub cu: &'a [f32],
    pub cv: &'a [f32],
    pub inv_u: &'a [f32],
    pub inv_v: &'a [f32],
}

impl Packed {
    pub(super) fn new(w: usize, h: usize) -> Self {
        let stride = w.div_ceil(2) + 2;
        Self { w, h, stride, planes: Planes::zeros((h + 2) * stride) }
    }

    /// Plane `k` of colour `c`.
    #[inline(always)]
    fn plane(&self, c: usize, k: usize) -> &[f32] {
        self.planes.plane(c * PLANES + k)
    }

    /// Visits every pixel: `f(colour, packed index, pixel index, x, y)`.
    #[inline(always)]
    fn each(&self, mut f: impl FnMut(usize, usize, usize, usize, usize)) {
        for y in 0..self.h {
            for c in 0..2 {
                let s = (c + y) % 2;
                for (k, x) in (s..self.w).step_by(2).enumerate() {
                    f(c, (y + 1) * self.stride + k + 1, y * self.w + x, x, y);
                }
            }
        }
    }

    /// Runs `f` over bands of rows in parallel, each [`Band`] the rows `y0..y1` of both colours'
    /// planes, which it fills a row at a time ([`Band::put`]).
    pub(super) fn fill_bands(&mut self, f: &(impl Fn(Band<'_>) + Sync)) {
        let (w, h, stride) = (self.w, self.h, self.stride);
        let body = stride..(h + 1) * stride;
        let planes = self.planes.planes_mut().map(|v| &mut v[body.clone()]);
        super::bands::bands(stride, h, planes, &|y0, _, planes| f(Band { w, stride, y0, planes }));
    }

    /// Packs the coefficients of the whole image and the current increments, row by row through
    /// [`Band::put`] (what the freeze does a band at a time): the tests' way in.
    #[cfg(test)]
    pub(super) fn load(&mut self, k: &Coefficients<'_>, du: &[f32], dv: &[f32]) {
        let w = self.w;
        self.fill_bands(&|mut band| {
            let y0 = band.y0();
            for y in y0..y0 + band.rows() {
                let r = y * w..(y + 1) * w;
                let row = Row {
                    eh: &k.eh[r.clone()],
                    ev: &k.ev[r.clone()],
                    ev_up: (y > 0).then(|| &k.ev[r.start - w..r.start]),
                    a12: &k.a12[r.clone()],
                    cu: &k.cu[r.clone()],
                    cv: &k.cv[r.clone()],
                    inv_u: &k.inv_u[r.clone()],
                    inv_v: &k.inv_v[r.clone()],
                    du: &du[r.clone()],
                    dv: &dv[r],
                };
                band.put(y, &row);
            }
        });
    }

    /// Writes the increments back to interleaved planes.
    #[inline(always)]
    pub(super) fn store(&self, du: &mut [f32], dv: &mut [f32]) {
        let ([du0, dv0], [du1, dv1]) = ([self.plane(0, DU), self.plane(0, DV)], [self.plane(1, DU), self.plane(1, DV)]);
        self.each(|c, i, q, _, _| {
            let (u, v) = if c == 0 { (du0, dv0) } else { (du1, dv1) };
            du[q] = u[i];
            dv[q] = v[i];
        });
    }

    /// One red–black sweep: colour 0, then colour 1.
    #[inline(always)]
    pub(super) fn sweep(&mut self, omega: f32) {
        let (h, stride) = (self.h, self.stride);
        for c in 0..2 {
            let mut planes = self.planes.planes_mut();
            let (first, second) = planes.split_at_mut(PLANES);
            let (me, other) = if c == 0 { (first, &*second) } else { (second, &*first) };
            half_sweep(me, (other[DU], other[DV]), h, stride, c, omega);
        }
    }
}

/// One image row of the frozen system, interleaved (each slice `w` long), as the variational
/// refinement's freeze computes it.
pub(super) struct Row<'a> {
    /// Weights of the edges right of and below each pixel.
    pub eh: &'a [f32],
    pub ev: &'a [f32],
    /// The row above's `ev` (its lower edges are this row's upper ones); `None` in the first row.
    pub ev_up: Option<&'a [f32]>,
    pub a12: &'a [f32],
    pub cu: &'a [f32],
    pub cv: &'a [f32],
    pub inv_u: &'a [f32],
    pub inv_v: &'a [f32],
    pub du: &'a [f32],
    pub dv: &'a [f32],
}

/// The rows `y0..` of both colours' padded planes that one band of [`Packed::fill_bands`] owns.
pub(super) struct Band<'a> {
    w: usize,
    stride: usize,
    y0: usize,
    planes: [&'a mut [f32]; 2 * PLANES],
}

impl Band<'_> {
    /// The first image row of the band.
    pub(super) fn y0(&self) -> usize {
        self.y0
    }

    /// The image rows of the band.
    pub(super) fn rows(&self) -> usize {
        self.planes[0].len() / self.stride
    }

    /// Packs image row `y` (one of the band's) into both colours (strided copies; the left and
    /// upper edge weights are the neighbours' right and lower ones, zero at the image border).
    #[inline(always)]
    pub(super) fn put(&mut self, y: usize, row: &Row<'_>) {
        let w = self.w;
        let at = (y - self.y0) * self.stride + 1;
        for c in 0..2 {
            let s = (c + y) % 2;
            if s >= w {
                continue;
            }
            let span = at..at + (w - s).div_ceil(2);
            let [du, dv, wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v] = &mut self.planes[c * PLANES..(c + 1) * PLANES] else {
                unreachable!("PLANES planes per colour")
            };
            for (dst, src) in [
                (du, row.du),
                (dv, row.dv),
                (wr, row.eh),
                (wd, row.ev),
                (a12, row.a12),
                (cu, row.cu),
                (cv, row.cv),
                (inv_u, row.inv_u),
                (inv_v, row.inv_v),
            ] {
                gather(&mut dst[span.clone()], src, s);
            }
            let wl = &mut wl[span.clone()];
            if s == 0 {
                wl[0] = 0.0;
                gather(&mut wl[1..], row.eh, 1);
            } else {
                gather(wl, row.eh, 0);
            }
            match row.ev_up {
                None => wu[span].fill(0.0),
                Some(up) => gather(&mut wu[span], up, s),
            }
        }
    }
}

/// `dst[k] = plane[start + 2k]`.
#[inline(always)]
fn gather(dst: &mut [f32], plane: &[f32], start: usize) {
    let pairs = plane[start..].chunks(2);
    assert!(pairs.len() >= dst.len(), "gather: {} values from {} pairs", dst.len(), pairs.len());
    for (d, pair) in dst.iter_mut().zip(pairs) {
        *d = pair[0];
    }
}

/// Updates every entry of colour `c` (`me`) from its neighbours of the other colour, bands of
/// rows in parallel (the entries of one colour are independent of each other).
fn half_sweep(me: &mut [&mut [f32]], (ou, ov): (&[f32], &[f32]), h: usize, stride: usize, c: usize, omega: f32) {
    let [du, dv, wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v] = me else { unreachable!("PLANES planes per colour") };
    let (wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v) = (&*wl, &*wr, &*wu, &*wd, &*a12, &*cu, &*cv, &*inv_u, &*inv_v);
    let body = stride..(h + 1) * stride;
    super::bands::bands(stride, h, [&mut du[body.clone()], &mut dv[body]], &|y0, y1, [du, dv]| {
        crate::simd::wide(
            #[inline(always)]
            || {
                for y in y0..y1 {
                    let s = (c + y) % 2;
                    let row = (y + 1) * stride;
                    let span = row + 1..row + stride - 1;
                    let n = span.len();
                    let (up, down) = (row - stride + 1..row - stride + 1 + n, row + stride + 1..row + stride + 1 + n);
                    let (left, right) = (row + s..row + s + n, row + s + 1..row + s + 1 + n);
                    let (lu, ru, uu, du_) = (&ou[left.clone()], &ou[right.clone()], &ou[up.clone()], &ou[down.clone()]);
                    let (lv, rv, uv, dv_) = (&ov[left], &ov[right], &ov[up], &ov[down]);
                    let (wl, wr, wu, wd) = (&wl[span.clone()], &wr[span.clone()], &wu[span.clone()], &wd[span.clone()]);
                    let (a12, cu, cv) = (&a12[span.clone()], &cu[span.clone()], &cv[span.clone()]);
                    let (inv_u, inv_v) = (&inv_u[span.clone()], &inv_v[span.clone()]);
                    // This band's planes start at row y0 (padded row y0 + 1).
                    let local = span.start - (y0 + 1) * stride..span.end - (y0 + 1) * stride;
                    let (du, dv) = (&mut du[local.clone()], &mut dv[local]);
                    update_row(
                        du,
                        dv,
                        Neighbours { lu, ru, uu, du: du_, lv, rv, uv, dv: dv_ },
                        RowCoefficients { wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v },
                        omega,
                    );
                }
            },
        );
    });
}

/// The other colour's increments around one row's entries of a half sweep (left, right, up,
/// down), each as long as the row.
#[derive(Clone, Copy)]
struct Neighbours<'a> {
    lu: &'a [f32],
    ru: &'a [f32],
    uu: &'a [f32],
    du: &'a [f32],
    lv: &'a [f32],
    rv: &'a [f32],
    uv: &'a [f32],
    dv: &'a [f32],
}

/// One row's coefficients of the frozen system, each as long as the row.
#[derive(Clone, Copy)]
struct RowCoefficients<'a> {
    wl: &'a [f32],
    wr: &'a [f32],
    wu: &'a [f32],
    wd: &'a [f32],
    a12: &'a [f32],
    cu: &'a [f32],
    cv: &'a [f32],
    inv_u: &'a [f32],
    inv_v: &'a [f32],
}

/// The SOR update of one row's entries of a colour. A function of its own so that the
/// increments it writes are known not to alias anything it reads: inlined into the band's loop,
/// the compiler could not tell, checked the overlap of every pair of slices at run time and
/// fell back to a scalar loop for part of the rows.
#[inline(always)]
fn update_row(du: &mut [f32], dv: &mut [f32], o: Neighbours<'_>, k: RowCoefficients<'_>, omega: f32) {
    let n = du.len().min(dv.len());
    let (du, dv) = (&mut du[..n], &mut dv[..n]);
    let (lu, ru, uu, du_, lv, rv, uv, dv_) =
        (&o.lu[..n], &o.ru[..n], &o.uu[..n], &o.du[..n], &o.lv[..n], &o.rv[..n], &o.uv[..n], &o.dv[..n]);
    let (wl, wr, wu, wd, a12) = (&k.wl[..n], &k.wr[..n], &k.wu[..n], &k.wd[..n], &k.a12[..n]);
    let (cu, cv, inv_u, inv_v) = (&k.cu[..n], &k.cv[..n], &k.inv_u[..n], &k.inv_v[..n]);
    for k in 0..n {
        let nu = wl[k] * lu[k] + wr[k] * ru[k] + wu[k] * uu[k] + wd[k] * du_[k];
        let nv = wl[k] * lv[k] + wr[k] * rv[k] + wu[k] * uv[k] + wd[k] * dv_[k];
        let new_u = (cu[k] + nu - a12[k] * dv[k]) * inv_u[k];
        du[k] += omega * (new_u - du[k]);
        let new_v = (cv[k] + nv - a12[k] * du[k]) * inv_v[k];
        dv[k] += omega * (new_v - dv[k]);
    }
}
