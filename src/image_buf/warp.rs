//! The bilinear warp D(f, u) on the CPU (the convention of `model::warp`: every output pixel
//! samples the source at its own position plus the offset, clamped to the image), the plain
//! loop used for inference and as the reference the candle and GPU warps are tested against.

use super::{Planar, PlanarRef};

/// The bilinear warp (CPU reference of `crate::model::warp::warp`) of one planar image `c × h × w` and a field `2 × h × w`.
pub fn warp_cpu(image: PlanarRef<'_>, field: &[f32]) -> Planar {
    use rayon::prelude::*;
    let (c, h, w) = (image.c(), image.h(), image.w());
    let image = image.data();
    assert_eq!(field.len(), 2 * h * w, "warp_cpu: field size");
    let hw = h * w;
    let mut out = Planar::zeros(c, h, w);
    if hw == 0 || c == 0 {
        return out;
    }
    // Image row `i` of every plane: the taps and weights of the row's pixels computed first
    // (a loop that vectorises), then each channel sampled with them.
    let wide = |taps: &mut Taps, i: usize, dst: &mut [&mut [f32]]| {
        crate::simd::wide(
            #[inline(always)]
            || {
                let (fx, fy) = (&field[i * w..(i + 1) * w], &field[hw + i * w..hw + (i + 1) * w]);
                for (j, (((q, wx), wy), (&dx, &dy))) in
                    taps.q.iter_mut().zip(&mut taps.wx).zip(&mut taps.wy).zip(fx.iter().zip(fy)).enumerate()
                {
                    let px = (j as f32 + dx).clamp(0.0, (w - 1) as f32);
                    let py = (i as f32 + dy).clamp(0.0, (h - 1) as f32);
                    // Non-negative after the clamp, so truncation is the floor (and much
                    // cheaper than `floor`, a libm call without SSE4.1); through u32, which
                    // vectorises.
                    let x0 = ((px as u32) as f32).clamp(0.0, (w - 2) as f32);
                    let y0 = ((py as u32) as f32).clamp(0.0, (h - 2) as f32);
                    (*wx, *wy) = (px - x0, py - y0);
                    *q = y0 as u32 * w as u32 + x0 as u32;
                }
                for (ch, row) in dst.iter_mut().enumerate() {
                    let s = &image[ch * hw..(ch + 1) * hw];
                    for (((o, &q), &wx), &wy) in row.iter_mut().zip(&taps.q).zip(&taps.wx).zip(&taps.wy) {
                        let q = q as usize;
                        let (t, b) = (&s[q..q + 2], &s[q + w..q + w + 2]);
                        let top = (1.0 - wx) * t[0] + wx * t[1];
                        let bottom = (1.0 - wx) * b[0] + wx * b[1];
                        *o = (1.0 - wy) * top + wy * bottom;
                    }
                }
            },
        );
    };
    let mut rows = plane_rows(out.data_mut(), c, h, w);
    // Rows are independent: in parallel where there are enough of them to pay for it.
    if c * hw >= 1 << 14 {
        rows.par_iter_mut().enumerate().for_each_init(|| Taps::new(w), |taps, (i, dst)| wide(taps, i, dst));
    } else {
        let mut taps = Taps::new(w);
        rows.iter_mut().enumerate().for_each(|(i, dst)| wide(&mut taps, i, dst));
    }
    out
}

/// One row's bilinear taps: the top-left neighbour's index and the two weights per pixel.
struct Taps {
    q: Vec<u32>,
    wx: Vec<f32>,
    wy: Vec<f32>,
}

impl Taps {
    fn new(w: usize) -> Self {
        Self { q: vec![0; w], wx: vec![0.0; w], wy: vec![0.0; w] }
    }
}

/// The rows of the planes `c × h × w` in `out`, by image row: entry `i` holds row `i` of every
/// plane, channel by channel (so that one task can fill a pixel's channels together).
pub(crate) fn plane_rows(out: &mut [f32], c: usize, h: usize, w: usize) -> Vec<Vec<&mut [f32]>> {
    let mut rows: Vec<Vec<&mut [f32]>> = (0..h).map(|_| Vec::with_capacity(c)).collect();
    for plane in out.chunks_mut(h * w) {
        for (r, row) in rows.iter_mut().zip(plane.chunks_mut(w)) {
            r.push(row);
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each output pixel is the bilinear mix of the four source pixels around its sample
    /// position, by hand.
    #[test]
    fn a_fractional_offset_mixes_the_four_neighbours() {
        let (h, w) = (3, 4);
        let img: Vec<f32> = (0..h * w).map(|k| k as f32).collect();
        let mut field = vec![0.25f32; h * w];
        field.extend(vec![0.5f32; h * w]);
        let out = warp_cpu(PlanarRef::new(&img, 1, h, w), &field).into_vec();
        // (i, j) samples (i + 0.5, j + 0.25): a plane linear in both axes gives 4(i + 0.5) + j + 0.25.
        assert!((out[w + 1] - (4.0 * 1.5 + 1.25)).abs() < 1e-6, "{}", out[w + 1]);
        assert!((out[0] - (4.0 * 0.5 + 0.25)).abs() < 1e-6, "{}", out[0]);
    }
}
