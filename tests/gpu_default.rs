//! Parity of the default in-between's GPU kernels (`chad::gpu::{bspline, splat, texture, keys}`) with
//! their CPU twins, on whatever adapter `GpuContext::headless` finds (Mesa's lavapipe in CI). Without
//! an adapter the tests skip, unless `CI=true`, where they fail.

use std::sync::OnceLock;

use chad::gpu::{GpuContext, GpuSplatKeys};
use chad::image_buf::PlanarRef;
use chad::inbetween::flow::{curved_splatted_flows, splatted_flows};
use chad::model::rng::SplitMix64;
use chad::model::warp::Bspline;
use chad::synth::texture::{fine_energy, preserving_blend_to};

/// The shared context, or `None` (after printing why) when there is no adapter outside CI.
fn ctx() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| match GpuContext::headless() {
        Ok(ctx) => Some(ctx),
        Err(e) => {
            assert!(!std::env::var("CI").is_ok_and(|v| v == "true"), "CI=true but no GPU adapter: {e}");
            eprintln!("skipping: no GPU adapter ({e})");
            None
        }
    })
    .as_ref()
}

fn uniform(rng: &mut SplitMix64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| lo + (hi - lo) * rng.uniform() as f32).collect()
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// An odd, non-square size, and its transpose.
const SIZES: [(usize, usize); 2] = [(37, 53), (53, 37)];
/// Displacements within the frame's reach, and ones that point far off it.
const REACH: [f32; 2] = [6.0, 80.0];

#[test]
fn bspline_sampling_matches_the_cpu() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(21);
    for ((h, w), reach) in SIZES.into_iter().flat_map(|s| REACH.map(|r| (s, r))) {
        let img = uniform(&mut rng, 3 * h * w, 0.0, 1.0);
        let field = uniform(&mut rng, 2 * h * w, -reach, reach);
        let view = PlanarRef::new(&img, 3, h, w);
        let want = Bspline::new(view).warp(&field);
        let spline = ctx.bspline.prefilter(&ctx.device, &ctx.queue, view);
        let got = ctx.bspline.warp(&ctx.device, &ctx.queue, &spline, &field, false).expect("gpu bspline");
        let d = max_diff(&got, &want);
        eprintln!("bspline {h}×{w}, |u| ≤ {reach}: max |gpu − cpu| = {d:e}");
        assert!(d < 1e-4, "bspline {h}×{w}, |u| ≤ {reach}: {d:e}");
        let clamped: Vec<f32> = want.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let got = ctx.bspline.warp(&ctx.device, &ctx.queue, &spline, &field, true).expect("gpu bspline");
        assert!(max_diff(&got, &clamped) < 1e-4);
        assert!(got.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    // A zero field gives the pixels back (the prefilter is the interpolating one).
    let (h, w) = (37, 53);
    let img = uniform(&mut rng, 3 * h * w, 0.0, 1.0);
    let spline = ctx.bspline.prefilter(&ctx.device, &ctx.queue, PlanarRef::new(&img, 3, h, w));
    let still = ctx.bspline.warp(&ctx.device, &ctx.queue, &spline, &vec![0.0; 2 * h * w], false).expect("gpu bspline");
    assert!(max_diff(&still, &img) < 1e-4);
}

#[test]
fn splatted_flows_match_the_cpu() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(22);
    // The CPU's splat is square (the model's size): odd sides, flows near and far off the frame.
    for (res, reach) in [37, 53].into_iter().flat_map(|r| REACH.map(|x| (r, x))) {
        let n = res * res;
        let (f01, f10) = (uniform(&mut rng, 2 * n, -reach, reach), uniform(&mut rng, 2 * n, -reach, reach));
        let (w01, w10) = (uniform(&mut rng, n, 0.0, 1.0), uniform(&mut rng, n, 0.0, 1.0));
        let (da, db) = (uniform(&mut rng, 2 * n, -reach, reach), uniform(&mut rng, 2 * n, -reach, reach));
        let keys = GpuSplatKeys::new(&ctx.device, (&f01, &f10), (&w01, &w10), (res, res)).expect("splat keys");
        for t in [0.3f32, 0.5, 0.9] {
            let (c0, c1) = splatted_flows(&f01, &f10, &w01, &w10, res, t);
            let (g0, g1) = ctx.splat.flows(&ctx.device, &ctx.queue, &keys, None, t).expect("gpu splat");
            let d = max_diff(&g0, &c0).max(max_diff(&g1, &c1));
            let (c0, c1) = curved_splatted_flows((&f01, &f10), (&da, &db), (&w01, &w10), res, t);
            let (g0, g1) = ctx.splat.flows(&ctx.device, &ctx.queue, &keys, Some((&da, &db)), t).expect("gpu splat");
            let dc = max_diff(&g0, &c0).max(max_diff(&g1, &c1));
            eprintln!("splat {res}², |F| ≤ {reach}, t = {t}: max |gpu − cpu| = {d:e} (curved {dc:e})");
            assert!(d < 1e-4 && dc < 1e-4, "splat {res}², |F| ≤ {reach}, t = {t}: {d:e}, curved {dc:e}");
        }
    }
}

#[test]
fn keep_texture_matches_the_cpu() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(23);
    for (h, w) in SIZES.into_iter().chain([(3, 4)]) {
        let (a, b) = (uniform(&mut rng, 3 * h * w, 0.0, 1.0), uniform(&mut rng, 3 * h * w, 0.0, 1.0));
        let (va, vb) = (PlanarRef::new(&a, 3, h, w), PlanarRef::new(&b, 3, h, w));
        let e = ctx.texture.fine_energy(&ctx.device, &ctx.queue, va).expect("gpu energy");
        let de = max_diff(&e, &fine_energy(va));
        let targets = (uniform(&mut rng, h * w, 0.0, 0.2), uniform(&mut rng, h * w, 0.0, 0.2));
        let mut db = 0f32;
        for (t, tg) in [(0.3f32, None), (0.5, Some((&targets.0[..], &targets.1[..]))), (0.8, Some((&targets.0[..], &targets.1[..])))] {
            let got = ctx.texture.preserving_blend(&ctx.device, &ctx.queue, (va, vb), t, tg).expect("gpu blend");
            db = db.max(max_diff(&got, &preserving_blend_to(va, vb, &|_| t, tg)));
        }
        eprintln!("texture {h}×{w}: fine energy max |gpu − cpu| = {de:e}, preserving blend {db:e}");
        assert!(de < 1e-4 && db < 1e-4, "texture {h}×{w}: energy {de:e}, blend {db:e}");
    }
    // Flat frames: no energy anywhere, the gain stays 1 (the plain blend).
    let (h, w) = (37, 53);
    let (a, b) = (vec![0.25f32; 3 * h * w], vec![0.75f32; 3 * h * w]);
    let (va, vb) = (PlanarRef::new(&a, 3, h, w), PlanarRef::new(&b, 3, h, w));
    let zeros = vec![0f32; h * w];
    let got = ctx.texture.preserving_blend(&ctx.device, &ctx.queue, (va, vb), 0.5, Some((&zeros, &zeros))).expect("gpu blend");
    assert!(max_diff(&got, &preserving_blend_to(va, vb, &|_| 0.5, Some((&zeros, &zeros)))) < 1e-6);
}
