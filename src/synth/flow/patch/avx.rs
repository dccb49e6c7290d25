//! Explicit AVX2 lanes for the hot loop of the patch search (`Template::moments`), where the
//! CPU has AVX2: the compiler vectorised the portable loop's lanes only in part.

use super::Template;
use crate::synth::flow::Plane;

/// The AVX2 token where this CPU has it: [`Template::moments`]' lanes as explicit 8-wide
/// vectors (the compiler vectorised its lanes only in part, with a shuffle per lane).
#[derive(Clone, Copy)]
pub(super) struct Avx(#[cfg(target_arch = "x86_64")] Option<pulp::x86::V3>);

impl Avx {
    pub(super) fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        return Self(pulp::x86::V3::try_new());
        #[cfg(not(target_arch = "x86_64"))]
        Self()
    }

    /// No AVX2, whatever the CPU: the portable loops (the tests' reference).
    #[cfg(test)]
    pub(super) fn none() -> Self {
        #[cfg(target_arch = "x86_64")]
        return Self(None);
        #[cfg(not(target_arch = "x86_64"))]
        Self()
    }

    /// The lanes of [`Template::moments`] for a patch whose side is a multiple of 8 lying inside
    /// the source, its bilinear stencil at `(fx, fy)` with the weights `[w00, w01, w10, w11]`:
    /// lane `k` sums the pixels of columns `k mod 8`, row after row, with the portable loop's
    /// arithmetic in its order, so the sums are the same bit for bit. `None` without AVX2 or
    /// for another side.
    #[inline(always)]
    pub(super) fn moments(self, tpl: &Template, s: &Plane, (fx, fy): (usize, usize), k: [f32; 4]) -> Option<[[f32; 8]; 4]> {
        #[cfg(target_arch = "x86_64")]
        if let Some(v3) = self.0 {
            if tpl.ps.is_multiple_of(8) {
                return Some(v3.vectorize(
                    #[inline(always)]
                    || moments_avx(v3, tpl, s, (fx, fy), k),
                ));
            }
        }
        let _ = (tpl, s, fx, fy, k);
        None
    }
}

/// [`Avx::moments`] with its token.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn moments_avx(v3: pulp::x86::V3, tpl: &Template, s: &Plane, (fx, fy): (usize, usize), k: [f32; 4]) -> [[f32; 8]; 4] {
    use pulp::f32x8;
    let ps = tpl.ps;
    let w = s.w;
    let [w00, w01, w10, w11] = k.map(|v| v3.splat_f32x8(v));
    let load = |v: &[f32], at: usize| -> f32x8 {
        let Ok(chunk) = <[f32; 8]>::try_from(&v[at..at + 8]) else { unreachable!("8 values") };
        pulp::cast(chunk)
    };
    let zero = v3.splat_f32x8(0.0);
    let (mut sr, mut sr2, mut sx, mut sy) = (zero, zero, zero, zero);
    for y in 0..ps {
        let (top, bottom) = ((fy + y) * w + fx, (fy + y + 1) * w + fx);
        for x0 in (0..ps).step_by(8) {
            let q = y * ps + x0;
            let t = v3.add_f32x8(v3.mul_f32x8(w00, load(&s.data, top + x0)), v3.mul_f32x8(w01, load(&s.data, top + x0 + 1)));
            let t = v3.add_f32x8(t, v3.mul_f32x8(w10, load(&s.data, bottom + x0)));
            let t = v3.add_f32x8(t, v3.mul_f32x8(w11, load(&s.data, bottom + x0 + 1)));
            let r = v3.sub_f32x8(t, load(&tpl.values, q));
            sr = v3.add_f32x8(sr, r);
            sr2 = v3.add_f32x8(sr2, v3.mul_f32x8(r, r));
            sx = v3.add_f32x8(sx, v3.mul_f32x8(load(&tpl.gx, q), r));
            sy = v3.add_f32x8(sy, v3.mul_f32x8(load(&tpl.gy, q), r));
        }
    }
    [sr, sr2, sx, sy].map(pulp::cast)
}

#[cfg(test)]
mod tests {
    use super::super::Template;
    use super::*;

    /// The explicit AVX2 lanes of `moments` give the portable loop's sums bit for bit, for
    /// patches of side 8 and 16 inside the source (on a CPU without AVX2 both are the portable
    /// loop, and the test only checks that the token is absent).
    #[test]
    fn avx_moments_equal_the_portable_ones_bit_for_bit() {
        let (w, h) = (41, 37);
        let data: Vec<f32> = (0..w * h).map(|i| ((i * 37 % 101) as f32 / 101.0).sin()).collect();
        let t = Plane { w, h, data: data.iter().map(|v| v * 0.5 + 0.1).collect() };
        let s = Plane { w, h, data };
        let (tx, ty) = t.gradients();
        let avx = Avx::new();
        #[cfg(target_arch = "x86_64")]
        assert_eq!(avx.0.is_some(), pulp::x86::V3::is_available());
        for ps in [8usize, 16] {
            for &(x0, y0, u) in &[(5usize, 4usize, (1.37f32, -2.81f32)), (9, 11, (0.9, 0.4)), (12, 7, (3.0, 2.0)), (3, 3, (0.0, 0.0))] {
                let mut tpl = Template::new(&t, &tx, &ty, x0, y0, ps, true);
                tpl.avx = avx;
                let fast = tpl.moments(&s, u);
                tpl.avx = Avx::none();
                let portable = tpl.moments(&s, u);
                assert_eq!(fast.map(f32::to_bits), portable.map(f32::to_bits), "side {ps} at {x0},{y0} {u:?}");
            }
        }
    }
}
