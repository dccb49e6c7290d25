//! The warp loss's inner loops a row at a time, as passes over plain arrays that the compiler
//! vectorises (eight or sixteen lanes under [`crate::simd::wide`]): first every pixel's
//! bilinear tap (the clamped sample position, its top-left source index, the fractional
//! weights, whether the unclamped position was inside), then per channel the four samples, the
//! interpolation and the term's derivative. A pixel at a time, the tap's clamps, truncations
//! and bounds checks sat between every load, and nothing ran in parallel lanes.
//!
//! The taps are [`crate::model::warp_op::tap`]'s, and the rest is the arithmetic of the
//! per-pixel loops these replace: the warped values and the gradients are identical bit for
//! bit; the L1 sums add the same terms in another order (four partial sums a row).

use crate::model::warp_op::{tap, Sample};

/// The taps of one row of the warp, and the row's scratch (reused from row to row).
pub(super) struct Row<T> {
    h: usize,
    w: usize,
    /// Top-left source index `yi·w + xi` of each pixel's 2 × 2 samples.
    q: Vec<usize>,
    wx: Vec<T>,
    wy: Vec<T>,
    inside_x: Vec<bool>,
    inside_y: Vec<bool>,
    /// Per pixel: the interpolated value, then the gradient's two components.
    pub(super) v: Vec<T>,
    pub(super) gx: Vec<T>,
    pub(super) gy: Vec<T>,
}

impl<T: Sample> Row<T> {
    /// Scratch for rows of `w` pixels of an `h × w` image (`h, w ≥ 2`).
    pub(super) fn new(h: usize, w: usize) -> Self {
        let z = vec![T::zero(); w];
        Self {
            h,
            w,
            q: vec![0; w],
            wx: z.clone(),
            wy: z.clone(),
            inside_x: vec![false; w],
            inside_y: vec![false; w],
            v: z.clone(),
            gx: z.clone(),
            gy: z,
        }
    }

    /// The taps of row `i` for the displacement `(ax − bx, ay − by)` (row slices of two fields).
    #[inline(always)]
    pub(super) fn taps(&mut self, i: usize, ax: &[T], bx: &[T], ay: &[T], by: &[T]) {
        let (w, h) = (self.w, self.h);
        let (ax, bx, ay, by) = (&ax[..w], &bx[..w], &ay[..w], &by[..w]);
        for j in 0..w {
            let t = tap(h, w, i, j, ax[j] - bx[j], ay[j] - by[j]);
            self.q[j] = t.q;
            self.wx[j] = t.wx;
            self.wy[j] = t.wy;
            self.inside_x[j] = t.inside_x;
            self.inside_y[j] = t.inside_y;
        }
    }

    /// The warped row of one channel plane `s` (`h·w`) into `v`.
    #[inline(always)]
    pub(super) fn sample(&mut self, s: &[T]) {
        let w = self.w;
        let s = &s[..self.h * w];
        // Every q is at most (h − 2)·w + w − 2: the clamp changes nothing, and bounds the loads.
        let last = self.h * w - w - 2;
        for j in 0..w {
            let q = self.q[j].min(last);
            let (wx, wy) = (self.wx[j], self.wy[j]);
            let (vx, vy) = (T::one() - wx, T::one() - wy);
            self.v[j] = vy * (vx * s[q] + wx * s[q + 1]) + wy * (vx * s[q + w] + wx * s[q + w + 1]);
        }
    }

    /// Σ |v − target| over the row, in `f64`.
    #[inline(always)]
    pub(super) fn l1(&self, target: &[T]) -> f64 {
        let mut acc = [0f64; 4];
        for (k, (&v, &t)) in self.v.iter().zip(&target[..self.w]).enumerate() {
            acc[k % 4] += (v - t).abs().to_f64().unwrap_or(0.0);
        }
        (acc[0] + acc[1]) + (acc[2] + acc[3])
    }

    /// Clears the gradient components before the channels add to them.
    #[inline(always)]
    pub(super) fn clear_gradient(&mut self) {
        self.gx.fill(T::zero());
        self.gy.fill(T::zero());
    }

    /// One channel's share of the gradient with respect to the displacement: with the adjoint
    /// `adj = scale·sign(D − target) + extra` at each pixel (`extra`: the adjoint carried back
    /// from later warps, if any), adds `adj·∂D/∂u` to `gx`, `gy`, and leaves `adj` in `v` (for
    /// the transposed warp).
    #[inline(always)]
    pub(super) fn adjoint(&mut self, s: &[T], target: &[T], scale: T, extra: Option<&[T]>) {
        match extra {
            Some(x) => self.adjoint_with::<false>(s, target, scale, |j| x[j]),
            None => self.adjoint_with::<false>(s, target, scale, |_| T::zero()),
        };
    }

    /// [`Self::adjoint`] at `scale` 1 with nothing carried, returning the row's Σ |D − target|
    /// as [`Self::l1`] adds it: the term's value and its gradient from one pass.
    #[inline(always)]
    pub(super) fn l1_adjoint(&mut self, s: &[T], target: &[T]) -> f64 {
        self.adjoint_with::<true>(s, target, T::one(), |_| T::zero())
    }

    /// The adjoint pass; with `L1`, also Σ |D − target| in four partial sums (else 0).
    #[inline(always)]
    fn adjoint_with<const L1: bool>(&mut self, s: &[T], target: &[T], scale: T, extra: impl Fn(usize) -> T) -> f64 {
        let mut acc = [0f64; 4];
        let w = self.w;
        let s = &s[..self.h * w];
        let last = self.h * w - w - 2;
        for (j, &t) in target[..w].iter().enumerate() {
            let q = self.q[j].min(last);
            let (wx, wy) = (self.wx[j], self.wy[j]);
            let (vx, vy) = (T::one() - wx, T::one() - wy);
            let (a, b, c, e) = (s[q], s[q + 1], s[q + w], s[q + w + 1]);
            let v = vy * (vx * a + wx * b) + wy * (vx * c + wx * e);
            if L1 {
                acc[j % 4] += (v - t).abs().to_f64().unwrap_or(0.0);
            }
            let adj = if v - t >= T::zero() { scale } else { -scale } + extra(j);
            self.v[j] = adj;
            self.gx[j] = self.gx[j] + adj * (vy * (b - a) + wy * (e - c));
            self.gy[j] = self.gy[j] + adj * ((vx * c + wx * e) - (vx * a + wx * b));
        }
        (acc[0] + acc[1]) + (acc[2] + acc[3])
    }

    /// Adds the row's gradient into the field gradient rows `gx_out`, `gy_out`, where the
    /// unclamped sample was inside (the clamp has no derivative outside).
    #[inline(always)]
    pub(super) fn add_gradient(&self, gx_out: &mut [T], gy_out: &mut [T]) {
        let w = self.w;
        for (j, (o, &g)) in gx_out[..w].iter_mut().zip(&self.gx).enumerate() {
            if self.inside_x[j] {
                *o = *o + g;
            }
        }
        for (j, (o, &g)) in gy_out[..w].iter_mut().zip(&self.gy).enumerate() {
            if self.inside_y[j] {
                *o = *o + g;
            }
        }
    }

    /// The transposed warp of the adjoint left in `v` into the source plane's gradient `back`.
    #[inline(always)]
    pub(super) fn scatter(&self, back: &mut [T]) {
        let w = self.w;
        let back = &mut back[..self.h * w];
        let last = self.h * w - w - 2;
        for j in 0..w {
            let q = self.q[j].min(last);
            let adj = self.v[j];
            let (wx, wy) = (self.wx[j], self.wy[j]);
            let (vx, vy) = (T::one() - wx, T::one() - wy);
            back[q] = back[q] + adj * vx * vy;
            back[q + 1] = back[q + 1] + adj * wx * vy;
            back[q + w] = back[q + w] + adj * vx * wy;
            back[q + w + 1] = back[q + w + 1] + adj * wx * wy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A field pushing samples past every border, and NaN at one pixel.
    fn case(h: usize, w: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let img: Vec<f32> = (0..h * w).map(|k| ((k * 37 + 11) % 101) as f32 / 101.0).collect();
        let target: Vec<f32> = (0..h * w).map(|k| ((k * 53 + 5) % 97) as f32 / 97.0).collect();
        let mut a: Vec<f32> = (0..2 * h * w).map(|k| ((k * 53 + 7) % 89) as f32 / 89.0 * 9.0 - 4.5 + 0.0137).collect();
        a[5] = f32::NAN;
        let b: Vec<f32> = (0..2 * h * w).map(|k| ((k * 29 + 3) % 31) as f32 / 31.0 - 0.5).collect();
        (img, target, a, b)
    }

    /// The row kernels compute what the per-pixel loops with [`tap`] computed, bit for bit:
    /// the warped values, both gradient components (where inside) and the transposed warp,
    /// with and without a carried adjoint, for odd and even sizes.
    #[test]
    fn rows_equal_the_per_pixel_loops_bit_for_bit() {
        for (h, w) in [(2, 2), (7, 9), (6, 16)] {
            let hw = h * w;
            let (img, target, a, b) = case(h, w);
            let extra: Vec<f32> = (0..hw).map(|k| (k % 7) as f32 * 0.01 - 0.03).collect();
            for carried in [None, Some(&extra[..])] {
                let scale = 0.37f32;
                let (mut vals, mut g, mut back) = (vec![0f32; hw], vec![0f32; 2 * hw], vec![0f32; hw]);
                for i in 0..h {
                    for j in 0..w {
                        let p = i * w + j;
                        let t = tap(h, w, i, j, a[p] - b[p], a[hw + p] - b[hw + p]);
                        let (vx, vy) = (1.0 - t.wx, 1.0 - t.wy);
                        let (s0, s1, s2, s3) = (img[t.q], img[t.q + 1], img[t.q + w], img[t.q + w + 1]);
                        let v = vy * (vx * s0 + t.wx * s1) + t.wy * (vx * s2 + t.wx * s3);
                        vals[p] = v;
                        let mut adj = scale * if v - target[p] >= 0.0 { 1.0 } else { -1.0 };
                        if let Some(x) = carried {
                            adj += x[p];
                        }
                        let gx = 0.0 + adj * (vy * (s1 - s0) + t.wy * (s3 - s2));
                        let gy = 0.0 + adj * ((vx * s2 + t.wx * s3) - (vx * s0 + t.wx * s1));
                        if t.inside_x {
                            g[p] += gx;
                        }
                        if t.inside_y {
                            g[hw + p] += gy;
                        }
                        back[t.q] += adj * vx * vy;
                        back[t.q + 1] += adj * t.wx * vy;
                        back[t.q + w] += adj * vx * t.wy;
                        back[t.q + w + 1] += adj * t.wx * t.wy;
                    }
                }
                let mut row = Row::new(h, w);
                let (mut got_g, mut got_back) = (vec![0f32; 2 * hw], vec![0f32; hw]);
                for i in 0..h {
                    let r = i * w..(i + 1) * w;
                    row.taps(i, &a[r.clone()], &b[r.clone()], &a[hw + r.start..], &b[hw + r.start..]);
                    row.sample(&img);
                    let want: Vec<u32> = vals[r.clone()].iter().map(|v| v.to_bits()).collect();
                    assert_eq!(row.v.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), want, "{h}x{w} row {i}: values");
                    row.clear_gradient();
                    row.adjoint(&img, &target[r.start..], scale, carried.map(|x| &x[r.start..]));
                    row.scatter(&mut got_back);
                    let (gx, gy) = got_g.split_at_mut(hw);
                    row.add_gradient(&mut gx[r.clone()], &mut gy[r]);
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got_g), bits(&g), "{h}x{w} {}: gradient", carried.is_some());
                assert_eq!(bits(&got_back), bits(&back), "{h}x{w} {}: transposed warp", carried.is_some());
            }
        }
    }

    /// `l1_adjoint` is `sample` then `l1` for the value and `adjoint` at scale 1 for the
    /// gradient, bit for bit, with the gradient components added to what they held.
    #[test]
    fn l1_adjoint_is_the_value_and_the_unit_adjoint() {
        let (h, w) = (6, 13);
        let (img, target, a, b) = case(h, w);
        for i in [0, 2, h - 1] {
            let r = i * w..(i + 1) * w;
            let mut want = Row::new(h, w);
            want.taps(i, &a[r.clone()], &b[r.clone()], &a[h * w + r.start..], &b[h * w + r.start..]);
            let mut got = Row::new(h, w);
            got.taps(i, &a[r.clone()], &b[r.clone()], &a[h * w + r.start..], &b[h * w + r.start..]);
            want.sample(&img);
            let value = want.l1(&target[r.start..]);
            want.clear_gradient();
            got.clear_gradient();
            for _ in 0..2 {
                want.adjoint(&img, &target[r.start..], 1.0, None);
                assert_eq!(got.l1_adjoint(&img, &target[r.start..]).to_bits(), value.to_bits(), "row {i}: value");
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&got.gx), bits(&got.gy)), (bits(&want.gx), bits(&want.gy)), "row {i}: gradient");
        }
    }

    /// The row's L1 is the sum of |v − target| (in another order: equal to rounding).
    #[test]
    fn l1_is_the_sum_of_absolute_differences() {
        let (h, w) = (3, 11);
        let (img, target, a, b) = case(h, w);
        let mut row = Row::new(h, w);
        row.taps(1, &a[w..2 * w], &b[w..2 * w], &a[h * w + w..], &b[h * w + w..]);
        row.sample(&img);
        let want: f64 = row.v.iter().zip(&target[w..2 * w]).map(|(&v, &t)| f64::from((v - t).abs())).sum();
        assert!((row.l1(&target[w..]) - want).abs() < 1e-12, "{} vs {want}", row.l1(&target[w..]));
    }
}
