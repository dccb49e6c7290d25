//! Bands of rows run in parallel: the per-pixel passes of the variational refinement and the
//! SOR half sweeps ([`super::variational`], [`super::sor`]) split their planes by rows.

/// Runs `f(y0, y1, rows)` over bands of the rows `0..h` of `w`-wide planes, in parallel where
/// there are enough pixels, `rows` being each plane's rows `y0..y1`. Every pixel's result
/// depends only on its position, so the split does not change it.
pub(super) fn bands<const K: usize>(w: usize, h: usize, planes: [&mut [f32]; K], f: &(impl Fn(usize, usize, [&mut [f32]; K]) + Sync)) {
    split_bands(w, 0, h, planes, f);
}

/// Pixels below which a band is not split further (about a tenth of a millisecond of work).
const BAND_PIXELS: usize = 4096;

fn split_bands<const K: usize>(
    w: usize,
    y0: usize,
    y1: usize,
    planes: [&mut [f32]; K],
    f: &(impl Fn(usize, usize, [&mut [f32]; K]) + Sync),
) {
    if y1 - y0 < 2 || (y1 - y0) * w < 2 * BAND_PIXELS {
        f(y0, y1, planes);
        return;
    }
    let mid = (y0 + y1) / 2;
    let (lo, hi): (Vec<&mut [f32]>, Vec<&mut [f32]>) = planes.into_iter().map(|p| p.split_at_mut((mid - y0) * w)).unzip();
    let (Ok(lo), Ok(hi)) = (<[&mut [f32]; K]>::try_from(lo), <[&mut [f32]; K]>::try_from(hi)) else {
        unreachable!("K planes split into K halves")
    };
    rayon::join(|| split_bands(w, y0, mid, lo, f), || split_bands(w, mid, y1, hi, f));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bands hand each call its own rows of every plane, and together they cover the planes
    /// once, split or not.
    #[test]
    fn bands_cover_every_row_once() {
        for (w, h) in [(100usize, 100usize), (3, 5000), (64, 1), (1, 1)] {
            let (mut a, mut b) = (vec![0f32; w * h], vec![0f32; w * h]);
            let calls = std::sync::atomic::AtomicUsize::new(0);
            bands(w, h, [&mut a[..], &mut b[..]], &|y0, y1, [a, b]| {
                calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                assert_eq!((a.len(), b.len()), ((y1 - y0) * w, (y1 - y0) * w));
                for (i, (a, b)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
                    *a += (y0 * w + i) as f32;
                    *b += 1.0;
                }
            });
            assert!(a.iter().enumerate().all(|(q, &v)| v == q as f32), "{w}×{h}");
            assert!(b.iter().all(|&v| v == 1.0), "{w}×{h}");
            let calls = calls.into_inner();
            assert_eq!(calls > 1, w * h >= 2 * BAND_PIXELS && h >= 2, "{w}×{h}: {calls} bands");
        }
    }
}
