//! Wider vectors where the CPU has them, without building for one CPU.
//!
//! The release build targets baseline x86-64 (SSE2), so the compiler vectorises loops four
//! `f32` lanes wide. [`wide`] runs a closure compiled again for x86-64-v4 (AVX-512) and for
//! x86-64-v3 (AVX2, FMA) and picks the widest copy this CPU supports at run time (`pulp`'s
//! dispatch, its `x86-v4` feature on; the detection is cached), so the hot numeric loops of
//! the flow and the warp run eight or sixteen lanes wide on the machines that can. The
//! arithmetic is the same IEEE operations in the same order either way (Rust never fuses a
//! multiply and an add on its own), so results are identical bit for bit.
//!
//! Only code inlined into the closure gets the wider copy: mark the closure and the small
//! helpers it calls `#[inline(always)]`.

/// Runs `f`, compiled for AVX-512 or for AVX2 + FMA when this CPU has them, else for the
/// baseline.
#[inline(always)]
pub fn wide<R>(f: impl FnOnce() -> R) -> R {
    pulp::Arch::new().dispatch(f)
}

/// The floor of a non-negative `f32` below 2³², as an index: plain truncation through u32, a
/// single conversion instruction (`f32 as usize` is a saturating sequence of about a dozen on
/// x86-64, a large share of the 4×4 sampler's instructions). The caller clamps first.
#[inline(always)]
pub fn floor_index(v: f32) -> usize {
    v as u32 as usize
}

#[cfg(test)]
mod tests {
    use super::wide;

    /// The dispatched copy computes what the baseline computes, bit for bit (a loop the
    /// compiler vectorises: element-wise products, divisions and square roots).
    #[test]
    fn wide_equals_the_baseline_bit_for_bit() {
        let a: Vec<f32> = (0..1003).map(|i| ((i * 37 % 101) as f32 / 7.0).sin()).collect();
        let b: Vec<f32> = (0..1003).map(|i| 0.5 + ((i * 13 % 97) as f32 / 11.0).cos().abs()).collect();
        let f = |a: &[f32], b: &[f32]| -> Vec<f32> { a.iter().zip(b).map(|(x, y)| (x * y + 0.25) / (x * x + y).sqrt()).collect() };
        let want = f(&a, &b);
        let got = wide(
            #[inline(always)]
            || f(&a, &b),
        );
        assert_eq!(got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), want.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    }
}
