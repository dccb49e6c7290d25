//! Blending two aligned frames without washing out their texture.
//!
//! A (1 − w, w) blend of two images keeps their low frequencies but not their fine detail
//! where the two disagree: two uncorrelated textures of equal variance v blend to
//! ((1 − w)² + w²)·v, half of it at w = ½ (skin, hair and sensor grain turn to wax, the
//! in-between looks softer than the footage). [`preserving_blend`] rescales the blend's fine
//! band, pixel by pixel, so that its local energy is the keys' interpolated energy, the
//! variance-preserving blend of by-example texture synthesis (Heitz & Neyret 2018) made
//! local: where the two frames agree the blend already has that energy and nothing changes;
//! where their detail is uncorrelated it is brought back. The interpolation is geometric,
//! v_A^(1 − w)·v_B^w: where both frames carry texture it is the arithmetic one, but where only
//! one has energy there (an edge that the other frame has elsewhere: a ghost) it asks for
//! little, so a double edge is not amplified.

use crate::image_buf::{Planar, PlanarRef};

/// Radius of the box mean that splits a frame into its low pass and its fine band.
pub const BAND_RADIUS: usize = 1;
/// Radius of the window over which the fine band's local energy and correlation are measured.
pub const STATS_RADIUS: usize = 2;
/// The largest gain applied to the blend's fine band (√2 restores uncorrelated detail at
/// w = ½; anticorrelated detail could ask for more, which would only amplify a misalignment).
pub const MAX_GAIN: f32 = 1.5;

/// (1 − w)·a + w·b for planar `c × h × w` images, with w = `weight_b(p)` at pixel p, and the
/// fine band of the blend scaled by g = √(v_a^(1 − w)·v_b^w ÷ v_blend) ∈ [1, [`MAX_GAIN`]]:
/// v_a, v_b the local energies of a's and b's fine bands (summed over channels, one gain per
/// pixel so that colours do not shift), v_blend that of the plain blend's. Values clamped to
/// [0, 1]. A weight of 0 or 1 gives that image.
pub fn preserving_blend(a: PlanarRef<'_>, b: PlanarRef<'_>, weight_b: &(dyn Fn(usize) -> f32 + Sync)) -> Planar {
    preserving_blend_to(a, b, weight_b, None)
}

/// The local energy of `img`'s fine band (planar `c × h × w`), summed over channels, over the
/// window [`preserving_blend`] measures: its v_a for `a = img`.
pub fn fine_energy(img: PlanarRef<'_>) -> Vec<f32> {
    let (h, w) = (img.h(), img.w());
    let mut v = vec![0.0f32; h * w];
    for ch in 0..img.c() {
        for (e, d) in v.iter_mut().zip(fine_band(img.plane(ch), h, w)) {
            *e += d * d;
        }
    }
    box_blur(&v, h, w, STATS_RADIUS)
}

/// One channel (`h × w`) minus its box mean of radius [`BAND_RADIUS`]: the fine band.
fn fine_band(plane: &[f32], h: usize, w: usize) -> Vec<f32> {
    // In the low pass's own buffer (one image less to allocate and zero).
    let mut band = box_blur(plane, h, w, BAND_RADIUS);
    band.iter_mut().zip(plane).for_each(|(low, &v)| *low = v - *low);
    band
}

/// [`preserving_blend`] with the energies to interpolate given: `targets = (e_a, e_b)`, per
/// pixel, instead of those of `a` and `b` themselves. For two frames that were resampled (warped
/// keys), the keys' own [`fine_energy`] carried along by the same motion: resampling between
/// pixels loses fine detail (a cubic interpolator keeps 0.7–0.8 of the Laplacian energy at half a
/// pixel), which `a`'s own energy does not know of, so that loss is given back too.
///
/// # Panics
/// If `a` and `b` differ in shape.
pub fn preserving_blend_to(
    a: PlanarRef<'_>,
    b: PlanarRef<'_>,
    weight_b: &(dyn Fn(usize) -> f32 + Sync),
    targets: Option<(&[f32], &[f32])>,
) -> Planar {
    use rayon::prelude::*;
    assert!(a.same_size(b) && a.c() == b.c(), "preserving_blend: a and b differ in shape");
    let (c, h, w) = (a.c(), a.h(), a.w());
    let (a, b) = (a.data(), b.data());
    let hw = h * w;
    let band = |img: &[f32], ch: usize| fine_band(&img[ch * hw..(ch + 1) * hw], h, w);
    // The 2c bands, then the three local energies, each an independent blur: on the thread pool.
    let bands: Vec<(Vec<f32>, Vec<f32>)> = (0..c).into_par_iter().map(|ch| rayon::join(|| band(a, ch), || band(b, ch))).collect();
    let (mut va, mut vb, mut cab) = (vec![0.0f32; hw], vec![0.0f32; hw], vec![0.0f32; hw]);
    // Summed over the channels in order, in runs of pixels on the thread pool.
    let run = 1 << 13;
    va.par_chunks_mut(run).zip(vb.par_chunks_mut(run)).zip(cab.par_chunks_mut(run)).enumerate().for_each(|(i, ((va, vb), cab))| {
        let at = i * run;
        for (ha, hb) in &bands {
            let (ha, hb) = (&ha[at..at + va.len()], &hb[at..at + va.len()]);
            for p in 0..va.len() {
                va[p] += ha[p] * ha[p];
                vb[p] += hb[p] * hb[p];
                cab[p] += ha[p] * hb[p];
            }
        }
    });
    let blur = |v: &[f32]| box_blur(v, h, w, STATS_RADIUS);
    let (va, (vb, cab)) = rayon::join(|| blur(&va), || rayon::join(|| blur(&vb), || blur(&cab)));
    let gains: Vec<(f32, f32)> = (0..hw)
        .into_par_iter()
        .map(|p| {
            let wb = weight_b(p);
            let wa = 1.0 - wb;
            let blended = wa * wa * va[p] + wb * wb * vb[p] + 2.0 * wa * wb * cab[p];
            let (ea, eb) = targets.map_or((va[p], vb[p]), |(ea, eb)| (ea[p], eb[p]));
            let wanted = ea.max(0.0).powf(wa) * eb.max(0.0).powf(wb);
            (wb, if blended > 1e-12 { (wanted / blended).sqrt().clamp(1.0, MAX_GAIN) } else { 1.0 })
        })
        .collect();
    let mut out = Planar::zeros(c, h, w);
    out.data_mut().par_chunks_mut(hw.max(1)).zip(&bands).enumerate().for_each(|(ch, (plane, (ha, hb)))| {
        let (pa, pb) = (&a[ch * hw..(ch + 1) * hw], &b[ch * hw..(ch + 1) * hw]);
        for (p, o) in plane.iter_mut().enumerate() {
            let (wb, gain) = gains[p];
            let wa = 1.0 - wb;
            let plain = wa * pa[p] + wb * pb[p];
            *o = (plain + (gain - 1.0) * (wa * ha[p] + wb * hb[p])).clamp(0.0, 1.0);
        }
    });
    out
}

/// Separable box blur of one channel (`h × w`) with radius `r`, the window clipped at the
/// borders (each output the mean of the pixels inside).
pub fn box_blur(img: &[f32], h: usize, w: usize, r: usize) -> Vec<f32> {
    if h == 0 || w == 0 {
        return Vec::new();
    }
    if r <= SMALL_RADIUS && 2 * r < w && 2 * r < h {
        return box_blur_small(img, h, w, r);
    }
    // Rows: a running window sum along each row.
    let mut rows = vec![0.0f32; h * w];
    let mut prefix = vec![0.0f64; w + 1];
    for (src, dst) in img.chunks_exact(w.max(1)).zip(rows.chunks_exact_mut(w.max(1))) {
        for k in 0..w {
            prefix[k + 1] = prefix[k] + f64::from(src[k]);
        }
        for (k, d) in dst.iter_mut().enumerate() {
            let (a, b) = (k.saturating_sub(r), (k + r + 1).min(w));
            *d = ((prefix[b] - prefix[a]) / (b - a) as f64) as f32;
        }
    }
    // Columns: the sums of the rows inside the window, kept per column as the window slides
    // down (whole rows at a time, contiguous), instead of a strided pass per column.
    let mut out = vec![0.0f32; h * w];
    let mut acc = vec![0.0f64; w];
    let add = |acc: &mut [f64], row: &[f32], sign: f64| acc.iter_mut().zip(row).for_each(|(a, &v)| *a += sign * f64::from(v));
    for y in 0..r.min(h.saturating_sub(1)) + 1 {
        add(&mut acc, &rows[y * w..(y + 1) * w], 1.0);
    }
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(r), (y + r).min(h - 1));
        let n = (hi - lo + 1) as f64;
        out[y * w..(y + 1) * w].iter_mut().zip(&acc).for_each(|(o, &a)| *o = (a / n) as f32);
        if y + r + 1 < h {
            add(&mut acc, &rows[(y + r + 1) * w..(y + r + 2) * w], 1.0);
        }
        if y >= r {
            add(&mut acc, &rows[(y - r) * w..(y - r + 1) * w], -1.0);
        }
    }
    out
}

/// Windows up to this radius are summed directly ([`box_blur_small`]); wider ones by running
/// sums.
const SMALL_RADIUS: usize = 8;

/// [`box_blur`] for a small radius (the window narrower than the image): each window summed
/// directly, in f32, as whole-row additions that vectorise (at most 17 terms, so the rounding
/// stays at the level of f32's own); the clipped windows at the borders likewise.
fn box_blur_small(img: &[f32], h: usize, w: usize, r: usize) -> Vec<f32> {
    let inv: Vec<f32> = (0..=2 * r + 1).map(|n| if n == 0 { 0.0 } else { 1.0 / n as f32 }).collect();
    // Rows.
    let mut rows = vec![0.0f32; h * w];
    for (src, dst) in img.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        let inner = r..w - r;
        for k in 0..=2 * r {
            let from = &src[k..k + inner.len()];
            dst[inner.clone()].iter_mut().zip(from).for_each(|(d, &v)| *d += v);
        }
        dst[inner].iter_mut().for_each(|d| *d *= inv[2 * r + 1]);
        for x in (0..r).chain(w - r..w) {
            let (a, b) = (x.saturating_sub(r), (x + r + 1).min(w));
            dst[x] = src[a..b].iter().sum::<f32>() * inv[b - a];
        }
    }
    // Columns: each output row the mean of the rows inside its (clipped) window.
    let mut out = vec![0.0f32; h * w];
    for (y, dst) in out.chunks_exact_mut(w).enumerate() {
        let (a, b) = (y.saturating_sub(r), (y + r + 1).min(h));
        for row in rows[a * w..b * w].chunks_exact(w) {
            dst.iter_mut().zip(row).for_each(|(d, &v)| *d += v);
        }
        let k = inv[b - a];
        dst.iter_mut().for_each(|d| *d *= k);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::metrics::sharpness;

    #[test]
    fn box_blur_is_the_brute_force_window_mean() {
        // Windows inside, clipped at both ends, wider than the image, and one-pixel images.
        for (h, w, r) in [(5, 7, 2), (9, 6, 1), (3, 4, 5), (6, 1, 1), (1, 5, 2), (40, 37, 8), (20, 23, 9), (5, 5, 2), (12, 30, 0)] {
            let img: Vec<f32> = (0..h * w).map(|i| ((i * 37) % 11) as f32).collect();
            let got = box_blur(&img, h, w, r);
            for y in 0..h {
                for x in 0..w {
                    // Separable clipped windows: the mean over rows of the row means.
                    let ys = y.saturating_sub(r)..(y + r + 1).min(h);
                    let xs = x.saturating_sub(r)..(x + r + 1).min(w);
                    let rows: Vec<f32> = ys.map(|yy| xs.clone().map(|xx| img[yy * w + xx]).sum::<f32>() / xs.len() as f32).collect();
                    let want = rows.iter().sum::<f32>() / rows.len() as f32;
                    assert!((got[y * w + x] - want).abs() < 1e-4, "{h}×{w} r {r} ({y}, {x}): {} vs {want}", got[y * w + x]);
                }
            }
        }
        assert!(box_blur(&[], 0, 4, 1).is_empty());
    }

    /// Grey 0.5 plus independent uniform noise of amplitude `amp` (a texture), 3 channels.
    fn grain(seed: u64, amp: f32, n: usize) -> Vec<f32> {
        let mut s = seed;
        (0..3 * n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                0.5 + amp * (((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5)
            })
            .collect()
    }

    /// `v` as a planar RGB image of `h × w`.
    fn rgb(v: &[f32], h: usize, w: usize) -> PlanarRef<'_> {
        PlanarRef::new(v, 3, h, w)
    }

    fn plain(a: &[f32], b: &[f32], t: f32) -> Vec<f32> {
        a.iter().zip(b).map(|(p, q)| (1.0 - t) * p + t * q).collect()
    }

    #[test]
    fn agreeing_frames_blend_as_the_plain_blend_and_the_ends_are_the_frames() {
        let (h, w) = (24, 20);
        let a = grain(1, 0.2, h * w);
        // b = a plus a smooth ramp: identical detail, different low pass.
        let b: Vec<f32> = a.iter().enumerate().map(|(q, v)| v + 0.002 * ((q % w) as f32)).collect();
        for t in [0.25f32, 0.5, 0.8] {
            let got = preserving_blend(rgb(&a, h, w), rgb(&b, h, w), &|_| t);
            for (g, p) in got.iter().zip(plain(&a, &b, t)) {
                assert!((g - p).abs() < 1e-4, "t {t}: {g} vs {p}");
            }
        }
        assert_eq!(preserving_blend(rgb(&a, h, w), rgb(&b, h, w), &|_| 0.0).into_vec(), a);
        assert_eq!(
            preserving_blend(rgb(&a, h, w), rgb(&b, h, w), &|_| 1.0).iter().zip(&b).filter(|(g, v)| (*g - *v).abs() > 1e-6).count(),
            0
        );
    }

    #[test]
    fn the_keys_own_energies_give_back_what_resampling_lost() {
        let (h, w) = (48, 48);
        let g = grain(7, 0.2, h * w);
        // Both warped keys are the texture shifted by half a pixel (bilinear: the mean of two
        // neighbours), which loses fine energy that the frames' own statistics do not know of.
        let half: Vec<f32> = (0..3 * h * w).map(|q| if q % w + 1 < w { 0.5 * (g[q] + g[q + 1]) } else { g[q] }).collect();
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        let (e_key, e_half) = (fine_energy(rgb(&g, h, w)), fine_energy(rgb(&half, h, w)));
        assert!(mean(&e_half) < 0.8 * mean(&e_key), "the half-pixel shift lost little: {} vs {}", mean(&e_half), mean(&e_key));
        let t = 0.4;
        // Its own energies as targets: exactly the plain preserving blend (two agreeing frames: the plain blend).
        let own = preserving_blend_to(rgb(&half, h, w), rgb(&half, h, w), &|_| t, Some((&e_half, &e_half)));
        assert_eq!(own, preserving_blend(rgb(&half, h, w), rgb(&half, h, w), &|_| t));
        // The key's energy as the target: the fine band is scaled back up, within the gain cap,
        // with the low pass and the mean unchanged.
        let back = preserving_blend_to(rgb(&half, h, w), rgb(&half, h, w), &|_| t, Some((&e_key, &e_key)));
        let e_back = mean(&fine_energy(rgb(&back, h, w)));
        assert!(e_back > 0.95 * mean(&e_key).min(MAX_GAIN as f64 * MAX_GAIN as f64 * mean(&e_half)), "{e_back} vs key {}", mean(&e_key));
        assert!(e_back < 1.05 * mean(&e_key), "amplified past the key: {e_back} vs {}", mean(&e_key));
        assert!((mean(&back) - mean(&half)).abs() < 1e-3);
        // fine_energy is what the blend measures: a frame against itself keeps gain 1.
        assert_eq!(
            preserving_blend(rgb(&g, h, w), rgb(&g, h, w), &|_| t),
            preserving_blend_to(rgb(&g, h, w), rgb(&g, h, w), &|_| t, Some((&e_key, &e_key)))
        );
    }

    #[test]
    fn uncorrelated_texture_keeps_its_sharpness_and_its_mean() {
        let (h, w) = (64, 64);
        let n = h * w;
        let (a, b) = (grain(7, 0.2, n), grain(99, 0.2, n));
        let keys = 0.5 * (sharpness(&a, 3, h, w) + sharpness(&b, 3, h, w));
        let lin = plain(&a, &b, 0.5);
        let got = preserving_blend(rgb(&a, h, w), rgb(&b, h, w), &|_| 0.5);
        // The plain blend of independent grain keeps half its Laplacian variance; the
        // preserving blend brings it back near 1 (√2 on the fine band).
        let (s_lin, s_got) = (sharpness(&lin, 3, h, w) / keys, sharpness(&got, 3, h, w) / keys);
        assert!((0.4..0.6).contains(&s_lin), "plain blend {s_lin}");
        assert!((0.85..1.15).contains(&s_got), "preserving blend {s_got}");
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        assert!((mean(&got) - mean(&lin)).abs() < 1e-3, "{} vs {}", mean(&got), mean(&lin));
        // The low pass (a 9×9 mean) is the plain blend's.
        for ch in 0..3 {
            let low = |v: &[f32]| box_blur(&v[ch * n..(ch + 1) * n], h, w, 4);
            let worst = low(&got).iter().zip(low(&lin)).map(|(g, l)| (g - l).abs()).fold(0.0f32, f32::max);
            assert!(worst < 0.01, "low pass moved by {worst}");
        }
    }

    #[test]
    fn a_ghosted_edge_is_not_amplified() {
        // The same step edge at x = 10 in a and at x = 20 in b over flat grey: mid-way the
        // blend has both half-height edges, each where only one frame has energy; the
        // preserving blend leaves them as the plain blend (an arithmetic target would
        // raise them by √2).
        let (h, w) = (16, 32);
        let step = |at: usize| -> Vec<f32> { (0..3 * h * w).map(|q| if q % w >= at { 0.8 } else { 0.2 }).collect() };
        let (a, b) = (step(10), step(20));
        let got = preserving_blend(rgb(&a, h, w), rgb(&b, h, w), &|_| 0.5);
        let lin = plain(&a, &b, 0.5);
        let worst = got.iter().zip(&lin).map(|(g, l)| (g - l).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "ghost edge changed by {worst}");
    }

    #[test]
    fn the_gain_follows_the_per_pixel_weight() {
        let (h, w) = (32, 32);
        let n = h * w;
        let (a, b) = (grain(3, 0.2, n), grain(4, 0.2, n));
        // Left half weight 0 (exactly a), right half ½ (texture restored).
        let weight = |p: usize| if p % w < w / 2 { 0.0 } else { 0.5 };
        let got = preserving_blend(rgb(&a, h, w), rgb(&b, h, w), &weight);
        for p in (0..n).filter(|p| p % w < w / 2) {
            assert!((got[p] - a[p]).abs() < 1e-6);
        }
        let energy = |v: &[f32]| -> f64 {
            let hb: Vec<f32> = v[..n].iter().zip(box_blur(&v[..n], h, w, BAND_RADIUS)).map(|(x, l)| x - l).collect();
            (0..n).filter(|p| p % w >= w / 2 + 3).map(|p| f64::from(hb[p]).powi(2)).sum()
        };
        let ratio = energy(&got) / energy(&plain(&a, &b, 0.5));
        assert!((1.6..2.3).contains(&ratio), "fine-band energy ×{ratio}, want ≈ 2");
    }
}
