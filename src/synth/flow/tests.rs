use super::*;
use crate::image_buf::warp_cpu;
use crate::image_buf::PlanarRef;

/// A smooth synthetic texture, `h × w`, values in [0, 1].
fn texture(h: usize, w: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(h * w);
    for y in 0..h {
        for x in 0..w {
            let (x, y) = (x as f32, y as f32);
            out.push(0.5 + 0.2 * (0.31 * x + 0.17 * y).sin() + 0.2 * (0.23 * y - 0.11 * x).cos() * (0.05 * x).sin());
        }
    }
    out
}

#[test]
fn sample_matches_warp_cpu() {
    let (h, w) = (9, 13);
    let img = texture(h, w);
    let field: Vec<f32> = (0..2 * h * w).map(|i| ((i * 37 % 23) as f32 - 11.0) * 0.3).collect();
    let warped = warp_cpu(PlanarRef::new(&img, 1, h, w), &field);
    let plane = Plane { w, h, data: img };
    for y in 0..h {
        for x in 0..w {
            let q = y * w + x;
            let s = plane.sample(x as f32 + field[q], y as f32 + field[h * w + q]);
            assert!((s - warped[q]).abs() < 1e-6);
        }
    }
}

#[test]
fn upsample_doubles_a_constant_field() {
    let f = Field { w: 4, h: 3, u: vec![1.5; 12], v: vec![-0.5; 12] };
    let g = f.upsample(8, 6);
    assert!(g.u.iter().all(|&u| (u - 3.0).abs() < 1e-6) && g.v.iter().all(|&v| (v + 1.0).abs() < 1e-6));
}

/// The upsampling equals [`Field::sample`] at every fine pixel's coarse position, bit for bit
/// (odd and even sizes, rows in parallel).
#[test]
fn upsample_equals_sampling_each_pixel() {
    let (cw, ch) = (13, 9);
    let f = Field {
        w: cw,
        h: ch,
        u: (0..cw * ch).map(|i| ((i * 37 % 23) as f32).sin()).collect(),
        v: (0..cw * ch).map(|i| ((i * 11 % 17) as f32).cos()).collect(),
    };
    for (w, h) in [(26, 18), (27, 19)] {
        let g = f.upsample(w, h);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = f.sample((x as f32 - 0.5) * 0.5, (y as f32 - 0.5) * 0.5);
                assert_eq!((g.u[y * w + x], g.v[y * w + x]), (2.0 * u, 2.0 * v), "({x}, {y}) of {w}×{h}");
            }
        }
    }
}

#[test]
fn mean_epe_of_unit_offsets() {
    let (h, w) = (4, 5);
    let a = vec![0.0; 2 * h * w];
    let mut b = vec![0.0; 2 * h * w];
    b[..h * w].fill(3.0);
    b[h * w..].fill(4.0);
    assert!((mean_epe(&a, &b, h, w, 1) - 5.0).abs() < 1e-6);
    assert!(mean_epe(&a, &b, h, w, 3).is_nan());
}

#[test]
fn recovers_a_translation_of_a_texture() {
    let (h, w) = (48, 64);
    let source = texture(h, w);
    let truth: Vec<f32> = [vec![1.25; h * w], vec![-0.75; h * w]].concat();
    let target = warp_cpu(PlanarRef::new(&source, 1, h, w), &truth);
    let u = dis_flow(PlanarRef::new(&target, 1, h, w), PlanarRef::new(&source, 1, h, w), &FlowParams::default());
    assert!(mean_epe(&u, &truth, h, w, 6) < 0.05);
}

#[test]
fn forward_backward_check_passes_opposite_flows_and_fails_inconsistent_ones() {
    let (h, w) = (8, 8);
    let ff: Vec<f32> = [vec![1.5f32; h * w], vec![-0.5; h * w]].concat();
    let fb: Vec<f32> = ff.iter().map(|v| -v).collect();
    assert!(consistent(&ff, &fb, h, w).iter().all(|&ok| ok));
    // The backward flow says "no motion": |F_f|² = 2.5 > 0.01·2.5 + 0.5, so it fails.
    assert!(consistent(&ff, &vec![0.0; 2 * h * w], h, w).iter().all(|&ok| !ok));
}

/// The check samples the backward flow exactly as `warp_cpu` warps it (borders and all).
#[test]
fn forward_backward_check_matches_the_warp_cpu_reference() {
    let (h, w) = (9, 13);
    let hw = h * w;
    let ff: Vec<f32> = (0..2 * hw).map(|i| ((i * 37 % 23) as f32 - 11.0) * 0.4).collect();
    let fb: Vec<f32> = (0..2 * hw).map(|i| ((i * 29 % 19) as f32 - 9.0) * 0.5).collect();
    let back = warp_cpu(PlanarRef::new(&fb, 2, h, w), &ff);
    let want: Vec<bool> = (0..hw)
        .map(|p| {
            let (fx, fy, bx, by) = (ff[p], ff[hw + p], back[p], back[hw + p]);
            (fx + bx).powi(2) + (fy + by).powi(2) < 0.01 * (fx * fx + fy * fy + bx * bx + by * by) + 0.5
        })
        .collect();
    let got = consistent(&ff, &fb, h, w);
    assert_eq!(got, want);
    assert!(got.iter().any(|&ok| ok) && got.iter().any(|&ok| !ok), "the reference should mix both answers");
}

#[test]
fn the_pair_is_both_one_way_flows() {
    let (h, w) = (24, 32);
    let a = texture(h, w);
    let b = warp_cpu(PlanarRef::new(&a, 1, h, w), &[vec![0.75; h * w], vec![0.5; h * w]].concat());
    let p = FlowParams::default();
    assert_eq!(
        dis_flow_pair(PlanarRef::new(&a, 1, h, w), PlanarRef::new(&b, 1, h, w), &p),
        (
            dis_flow(PlanarRef::new(&a, 1, h, w), PlanarRef::new(&b, 1, h, w), &p),
            dis_flow(PlanarRef::new(&b, 1, h, w), PlanarRef::new(&a, 1, h, w), &p)
        )
    );
}
