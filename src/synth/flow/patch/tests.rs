//! The patch search's sampling and moments against per-pixel references.

use super::*;

/// The stencil path of `residuals` (patch inside the source) gives the per-pixel bilinear
/// samples of `Plane::sample`, and the clamped path is taken at the border.
#[test]
fn residuals_match_pixel_by_pixel_sampling() {
    let (w, h) = (23, 19);
    let data: Vec<f32> = (0..w * h).map(|i| ((i * 37 % 101) as f32 / 101.0).sin()).collect();
    let t = Plane { w, h, data: data.iter().map(|v| v * 0.5).collect() };
    let s = Plane { w, h, data };
    let (tx, ty) = t.gradients();
    for &(x0, y0, u) in &[(5usize, 4usize, (1.37f32, -2.81f32)), (0, 0, (-0.6, 0.25)), (15, 11, (0.9, 0.4)), (7, 3, (3.0, 2.0))] {
        let tpl = Template::new(&t, &tx, &ty, x0, y0, 8, false);
        let mut r = vec![0f32; 64];
        let e = tpl.residuals(&s, u, false, &mut r);
        let mut want = 0f32;
        for y in 0..8 {
            for x in 0..8 {
                let v = s.sample((x0 + x) as f32 + u.0, (y0 + y) as f32 + u.1) - t.at(x0 + x, y0 + y);
                assert!((r[y * 8 + x] - v).abs() < 1e-5, "{x0},{y0} {u:?} at ({x},{y}): {} vs {v}", r[y * 8 + x]);
                want += v * v;
            }
        }
        assert!((e - want).abs() < 1e-4 * want.max(1.0));
    }
}

/// The one-pass moments equal the sums over the residual buffer: Σr, Σr², Σgx·r, Σgy·r,
/// and the mean-normalised squared residual from them equals `residuals`' (inside the
/// source and at the clamped border).
#[test]
fn moments_match_the_residuals() {
    let (w, h) = (23, 19);
    let data: Vec<f32> = (0..w * h).map(|i| ((i * 37 % 101) as f32 / 101.0).sin()).collect();
    let t = Plane { w, h, data: data.iter().map(|v| v * 0.5 + 0.1).collect() };
    let s = Plane { w, h, data };
    let (tx, ty) = t.gradients();
    for normalise in [false, true] {
        for &(x0, y0, u) in &[(5usize, 4usize, (1.37f32, -2.81f32)), (0, 0, (-0.6, 0.25)), (15, 11, (0.9, 0.4)), (7, 3, (3.0, 2.0))] {
            let tpl = Template::new(&t, &tx, &ty, x0, y0, 8, normalise);
            let mut r = vec![0f32; 64];
            let e = tpl.residuals(&s, u, false, &mut r);
            let m = tpl.moments(&s, u);
            let want = [
                r.iter().sum::<f32>(),
                e,
                tpl.gx.iter().zip(&r).map(|(g, v)| g * v).sum(),
                tpl.gy.iter().zip(&r).map(|(g, v)| g * v).sum(),
            ];
            for (got, want) in m.iter().zip(want) {
                assert!((got - want).abs() < 1e-4 * want.abs().max(1.0), "{x0},{y0} {u:?}: {m:?} vs {want}");
            }
            let en = tpl.residuals(&s, u, normalise, &mut r);
            assert!((tpl.ssd(&m, normalise) - en).abs() < 1e-4 * en.max(1.0));
        }
    }
}
