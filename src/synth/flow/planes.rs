//! `K` equal planes of `n` values in one buffer, staggered: each starts a cache line further
//! into a 4 KiB page than the one before. Planes of a power-of-two size allocated one by one
//! all start at the same offset in a page, so a loop that reads a dozen of them at one pixel
//! (the variational refinement's motion tensors, the SOR's colour-packed planes) maps every
//! load to the same few cache sets, and the planes evict each other.

/// `K` planes of `n` values, zero-initialised, in one staggered buffer.
#[cfg_attr(test, derive(Debug, PartialEq))]
pub(super) struct Planes<const K: usize> {
    n: usize,
    /// Distance between the starts of consecutive planes: `n` rounded up to a page (1024
    /// values) and a cache line (16 values) more.
    stride: usize,
    data: Vec<f32>,
}

impl<const K: usize> Planes<K> {
    pub(super) fn zeros(n: usize) -> Self {
        let stride = n.next_multiple_of(1024) + 16;
        Self { n, stride, data: vec![0f32; K * stride] }
    }

    /// Plane `k` (0..K).
    #[inline(always)]
    pub(super) fn plane(&self, k: usize) -> &[f32] {
        &self.data[k * self.stride..k * self.stride + self.n]
    }

    /// Every plane, mutable.
    pub(super) fn planes_mut(&mut self) -> [&mut [f32]; K] {
        let n = self.n;
        let mut planes = self.data.chunks_exact_mut(self.stride).map(|p| &mut p[..n]);
        std::array::from_fn(|_| planes.next().unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The planes are disjoint, `n` long, and each starts a cache line further into its page
    /// than the one before.
    #[test]
    fn planes_are_disjoint_and_staggered() {
        let mut p = Planes::<5>::zeros(4096);
        for (k, plane) in p.planes_mut().into_iter().enumerate() {
            assert_eq!(plane.len(), 4096);
            plane.fill(k as f32 + 1.0);
        }
        let starts: Vec<usize> = (0..5).map(|k| p.plane(k).as_ptr() as usize).collect();
        for (k, pair) in starts.windows(2).enumerate() {
            assert_eq!((pair[1] - pair[0]) % 4096, 64, "planes {k} and {}", k + 1);
        }
        for k in 0..5 {
            assert!(p.plane(k).iter().all(|&v| v == k as f32 + 1.0), "plane {k}");
        }
    }
}
