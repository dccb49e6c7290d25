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

/// One colour's planes, padded.
#[derive(Default)]
#[cfg_attr(test, derive(Debug, PartialEq))]
struct Colour {
    du: Vec<f32>,
    dv: Vec<f32>,
    /// Weights of the edges to the left, right, upper and lower neighbour.
    wl: Vec<f32>,
    wr: Vec<f32>,
    wu: Vec<f32>,
    wd: Vec<f32>,
    a12: Vec<f32>,
    cu: Vec<f32>,
    cv: Vec<f32>,
    inv_u: Vec<f32>,
    inv_v: Vec<f32>,
}

/// The frozen system of one fixed-point iteration in colour-packed form.
#[cfg_attr(test, derive(Debug, PartialEq))]
pub(super) struct Packed {
    w: usize,
    h: usize,
    stride: usize,
    colours: [Colour; 2],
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
        let size = (h + 2) * stride;
        let colour = || {
            let z = || vec![0f32; size];
            Colour { du: z(), dv: z(), wl: z(), wr: z(), wu: z(), wd: z(), a12: z(), cu: z(), cv: z(), inv_u: z(), inv_v: z() }
        };
        Self { w, h, stride, colours: [colour(), colour()] }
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
        let [c0, c1] = &mut self.colours;
        let ([a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10], [b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10]) = (c0.planes(), c1.planes());
        let planes =
            [a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10].map(|v| &mut v[body.clone()]);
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
        self.each(|c, i, q, _, _| {
            du[q] = self.colours[c].du[i];
            dv[q] = self.colours[c].dv[i];
        });
    }

    /// One red–black sweep: colour 0, then colour 1.
    #[inline(always)]
    pub(super) fn sweep(&mut self, omega: f32) {
        for c in 0..2 {
            let [first, second] = &mut self.colours;
            let (me, other) = if c == 0 { (first, &*second) } else { (second, &*first) };
            half_sweep(me, other, self.h, self.stride, c, omega);
        }
    }
}

/// Planes per colour.
const PLANES: usize = 11;

impl Colour {
    /// Every plane, in the order [`Band::put`] fills them.
    fn planes(&mut self) -> [&mut Vec<f32>; PLANES] {
        let Self { du, dv, wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v } = self;
        [du, dv, wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v]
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
    for (k, d) in dst.iter_mut().enumerate() {
        *d = plane[start + 2 * k];
    }
}

/// Updates every entry of colour `c` (`me`) from its neighbours of the other colour, bands of
/// rows in parallel (the entries of one colour are independent of each other).
fn half_sweep(me: &mut Colour, other: &Colour, h: usize, stride: usize, c: usize, omega: f32) {
    let Colour { du, dv, wl, wr, wu, wd, a12, cu, cv, inv_u, inv_v } = me;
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
                    let (ou, ov) = (&other.du, &other.dv);
                    let (lu, ru, uu, du_) = (&ou[left.clone()], &ou[right.clone()], &ou[up.clone()], &ou[down.clone()]);
                    let (lv, rv, uv, dv_) = (&ov[left], &ov[right], &ov[up], &ov[down]);
                    let (wl, wr, wu, wd) = (&wl[span.clone()], &wr[span.clone()], &wu[span.clone()], &wd[span.clone()]);
                    let (a12, cu, cv) = (&a12[span.clone()], &cu[span.clone()], &cv[span.clone()]);
                    let (inv_u, inv_v) = (&inv_u[span.clone()], &inv_v[span.clone()]);
                    // This band's planes start at row y0 (padded row y0 + 1).
                    let local = span.start - (y0 + 1) * stride..span.end - (y0 + 1) * stride;
                    let (du, dv) = (&mut du[local.clone()], &mut dv[local]);
                    for k in 0..n {
                        let nu = wl[k] * lu[k] + wr[k] * ru[k] + wu[k] * uu[k] + wd[k] * du_[k];
                        let nv = wl[k] * lv[k] + wr[k] * rv[k] + wu[k] * uv[k] + wd[k] * dv_[k];
                        let new_u = (cu[k] + nu - a12[k] * dv[k]) * inv_u[k];
                        du[k] += omega * (new_u - du[k]);
                        let new_v = (cv[k] + nv - a12[k] * du[k]) * inv_v[k];
                        dv[k] += omega * (new_v - dv[k]);
                    }
                }
            },
        );
    });
}
