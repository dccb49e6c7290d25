//! Image quality measures for evaluating in-betweens against held-out true frames: PSNR and
//! SSIM (Wang, Bovik, Sheikh, Simoncelli 2004: 11×11 Gaussian window, σ = 1.5,
//! K₁ = 0.01, K₂ = 0.03, dynamic range 1), on planar `c × h × w` images in [0, 1]; SSIM is the
//! mean over channels of the mean SSIM map (valid window positions only).

/// Peak signal-to-noise ratio in dB for images in [0, 1] (∞ for identical images).
pub fn psnr(a: &[f32], b: &[f32]) -> f64 {
    let mse = a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>() / a.len().max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    }
}

/// Sharpness of a planar `c × h × w` image: the variance of the 5-point Laplacian of its grey
/// image (Rec. 601 weights for RGB, the channel mean otherwise) over the interior pixels. Blur
/// and ghosting lower it; compare it with the true frame's (a ratio, so the scale cancels).
pub fn sharpness(img: &[f32], c: usize, h: usize, w: usize) -> f64 {
    let hw = h * w;
    let grey: Vec<f64> = (0..hw)
        .map(|p| match c {
            3 => 0.299 * f64::from(img[p]) + 0.587 * f64::from(img[hw + p]) + 0.114 * f64::from(img[2 * hw + p]),
            _ => (0..c).map(|ch| f64::from(img[ch * hw + p])).sum::<f64>() / c.max(1) as f64,
        })
        .collect();
    let mut lap = Vec::with_capacity(hw);
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let p = y * w + x;
            lap.push(grey[p - 1] + grey[p + 1] + grey[p - w] + grey[p + w] - 4.0 * grey[p]);
        }
    }
    let n = lap.len().max(1) as f64;
    let mean = lap.iter().sum::<f64>() / n;
    lap.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n
}

fn gaussian_window() -> [f64; 11] {
    let mut g = [0.0; 11];
    for (i, v) in g.iter_mut().enumerate() {
        let d = i as f64 - 5.0;
        *v = (-d * d / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = g.iter().sum();
    g.map(|v| v / s)
}

/// Separable "valid" filtering of one `h × w` plane with the 11-tap window.
fn filter(x: &[f64], h: usize, w: usize, g: &[f64; 11]) -> (Vec<f64>, usize, usize) {
    let (oh, ow) = (h.saturating_sub(10), w.saturating_sub(10));
    let mut rows = vec![0.0; h * ow];
    for i in 0..h {
        for j in 0..ow {
            rows[i * ow + j] = (0..11).map(|k| g[k] * x[i * w + j + k]).sum();
        }
    }
    let mut out = vec![0.0; oh * ow];
    for i in 0..oh {
        for j in 0..ow {
            out[i * ow + j] = (0..11).map(|k| g[k] * rows[(i + k) * ow + j]).sum();
        }
    }
    (out, oh, ow)
}

/// Mean SSIM of two planar `c × h × w` images (h, w ≥ 11).
pub fn ssim(a: &[f32], b: &[f32], c: usize, h: usize, w: usize) -> f64 {
    let g = gaussian_window();
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let mut total = 0.0;
    for ch in 0..c {
        let pa: Vec<f64> = a[ch * h * w..(ch + 1) * h * w].iter().map(|&v| f64::from(v)).collect();
        let pb: Vec<f64> = b[ch * h * w..(ch + 1) * h * w].iter().map(|&v| f64::from(v)).collect();
        let prod = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).collect::<Vec<_>>();
        let (mu_a, oh, ow) = filter(&pa, h, w, &g);
        let (mu_b, _, _) = filter(&pb, h, w, &g);
        let (saa, _, _) = filter(&prod(&pa, &pa), h, w, &g);
        let (sbb, _, _) = filter(&prod(&pb, &pb), h, w, &g);
        let (sab, _, _) = filter(&prod(&pa, &pb), h, w, &g);
        let mut sum = 0.0;
        for i in 0..oh * ow {
            let (ma, mb) = (mu_a[i], mu_b[i]);
            let (va, vb, cov) = (saa[i] - ma * ma, sbb[i] - mb * mb, sab[i] - ma * mb);
            sum += ((2.0 * ma * mb + c1) * (2.0 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
        }
        total += sum / (oh * ow).max(1) as f64;
    }
    total / c.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sharpness_closed_forms() {
        let (h, w) = (9, 12);
        // A ramp has a zero Laplacian everywhere: no sharpness.
        let ramp: Vec<f32> = (0..h * w).map(|p| (p % w) as f32 / w as f32).collect();
        assert!(sharpness(&ramp, 1, h, w) < 1e-12);
        // A checkerboard ±a around 0.5: every Laplacian is −8·(±a), so the variance is 64a².
        let a = 0.1f32;
        let board: Vec<f32> = (0..h * w).map(|p| if (p / w + p % w) % 2 == 0 { 0.5 + a } else { 0.5 - a }).collect();
        let want = 64.0 * f64::from(a) * f64::from(a);
        // The interior is 7 × 10, an even count, so the Laplacians' mean is exactly 0.
        assert!((sharpness(&board, 1, h, w) - want).abs() < 1e-6 * want, "{}", sharpness(&board, 1, h, w));
        // Three equal channels weigh to the same grey image.
        let rgb: Vec<f32> = [board.clone(), board.clone(), board].concat();
        assert!((sharpness(&rgb, 3, h, w) - want).abs() < 1e-5 * want);
    }

    #[test]
    fn psnr_closed_form_and_ssim_bounds() {
        let n = 3 * 16 * 20;
        let a: Vec<f32> = (0..n).map(|i| ((i * 7919) % 255) as f32 / 255.0).collect();
        // A constant offset of 0.1 gives MSE 0.01, so PSNR = 10·log10(1 / 0.01) exactly.
        let b: Vec<f32> = a.iter().map(|v| v * 0.5 + 0.1).collect();
        let c: Vec<f32> = b.iter().map(|v| v + 0.1).collect();
        assert!((psnr(&b, &c) - 20.0).abs() < 1e-4, "{}", psnr(&b, &c));
        assert!(psnr(&a, &a).is_infinite());
        assert!((ssim(&a, &a, 3, 16, 20) - 1.0).abs() < 1e-12);
        // SSIM of an image against a constant-shifted copy: luminance term only, still high;
        // against its negative: strongly negative structure term.
        let s_shift = ssim(&b, &c, 3, 16, 20);
        assert!(s_shift > 0.5 && s_shift < 1.0, "{s_shift}");
        let neg: Vec<f32> = b.iter().map(|v| 1.0 - v).collect();
        assert!(ssim(&b, &neg, 3, 16, 20) < 0.0);
    }
}
