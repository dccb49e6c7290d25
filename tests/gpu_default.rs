//! Parity of the default in-between's GPU kernels (`chad::gpu::{bspline, splat, texture, keys}`) with
//! their CPU twins, on whatever adapter `GpuContext::headless` finds (Mesa's lavapipe in CI), and
//! the whole default in-between on `Backend::Gpu` against `Backend::Cpu`. Without an adapter the
//! tests skip, unless `CI=true`, where they fail.

mod common;

use chad::gpu::{Backend, GpuContext, GpuSplatKeys};
use chad::image_buf::Bspline;
use chad::image_buf::PlanarRef;
use chad::inbetween::flow::{curved_splatted_flows, splatted_flows};
use chad::inbetween::warp::{at_size, each, AtSize, WarpOptions, WarpPart};
use chad::inbetween::Span;
use chad::keys::Key;
use chad::rng::SplitMix64;
use chad::synth::texture::{fine_energy, preserving_blend_to};

use common::{gpu_ctx as ctx, max_diff, uniform};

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

#[test]
fn the_fallback_mix_matches_the_cpu() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(24);
    for (h, w) in SIZES {
        let n = 3 * h * w;
        let (a, b, ka, kb) = (
            uniform(&mut rng, n, 0.0, 1.0),
            uniform(&mut rng, n, 0.0, 1.0),
            uniform(&mut rng, n, 0.0, 1.0),
            uniform(&mut rng, n, 0.0, 1.0),
        );
        let (ga, gb) = (uniform(&mut rng, h * w, 0.0, 1.0), uniform(&mut rng, h * w, 0.0, 1.0));
        let t = 0.35f32;
        let mix = |p: &[f32], q: &[f32]| -> Vec<f32> { p.iter().zip(q).map(|(p, q)| (1.0 - t) * p + t * q).collect() };
        let part = |fallback| WarpPart {
            a: chad::image_buf::Planar::new(a.clone(), 3, h, w),
            b: chad::image_buf::Planar::new(b.clone(), 3, h, w),
            t,
            keep_texture: false,
            energy: None,
            fallback,
            blended: None,
        };
        let warped = part(None).blend();
        let want = part(Some((mix(&ga, &gb), mix(&ka, &kb)))).blend();
        let got = ctx
            .texture
            .fallback(&ctx.device, &ctx.queue, PlanarRef::new(&warped, 3, h, w), (&ka, &kb), (&ga, &gb), t)
            .expect("gpu fallback");
        let d = max_diff(&got, &want);
        eprintln!("fallback {h}×{w}: max |gpu − cpu| = {d:e}");
        assert!(d < 1e-4, "fallback {h}×{w}: {d:e}");
    }
}

/// A textured frame (`h × w` RGB u8): smooth colour, grain, and a bright square at `x0`.
fn frame(h: usize, w: usize, x0: usize, seed: u64) -> Vec<u8> {
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(3 * h * w);
    for y in 0..h {
        for x in 0..w {
            let inside = (x0..x0 + w / 4).contains(&x) && (h / 3..h / 3 + h / 4).contains(&y);
            for c in 0..3 {
                let base = if inside { 200.0 } else { 60.0 + 40.0 * ((x + 2 * y + 17 * c) as f32 / 9.0).sin() };
                out.push((base + 30.0 * rng.uniform() as f32).clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

/// Max and mean |gpu − cpu| over all frames.
fn compare(gpu: &[Vec<f32>], cpu: &[Vec<f32>]) -> (f32, f64) {
    assert_eq!(gpu.len(), cpu.len());
    let (mut worst, mut sum, mut n) = (0f32, 0f64, 0usize);
    for (g, c) in gpu.iter().zip(cpu) {
        worst = worst.max(max_diff(g, c));
        sum += g.iter().zip(c).map(|(x, y)| f64::from((x - y).abs())).sum::<f64>();
        n += g.len();
    }
    (worst, sum / n.max(1) as f64)
}

/// The default in-between (B-spline sampling, keep texture, the fallback, splatted flows) drawn
/// with `Backend::Gpu` is `Backend::Cpu`'s to within rounding: at the model's square size without
/// a model, and at a non-square output size.
#[test]
fn the_default_in_between_on_the_gpu_matches_the_cpu() {
    let Some(_) = ctx() else { return };
    let gpu = Backend::Gpu(Box::new(GpuContext::headless().expect("adapter")));
    let opts = WarpOptions::default();
    let flow = opts.flow_params();
    let ts = [0.25f32, 0.5, 0.8];
    let res = 48;
    let (a, b) = (Key::new(frame(res, res, 8, 1), Vec::new()), Key::new(frame(res, res, 14, 2), Vec::new()));
    let codes = vec![Vec::new(); ts.len()];
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let draw = |backend: &Backend| {
        let mut out = Vec::new();
        each(None, res, &span, backend, &opts, &flow, &mut |f| {
            out.push(f);
            true
        })
        .expect("in-betweens");
        out
    };
    let (worst, mean) = compare(&draw(&gpu), &draw(&Backend::Cpu));
    eprintln!("default in-between {res}²: max |gpu − cpu| = {worst:e}, mean {mean:e}");
    assert!(worst < 2e-3 && mean < 1e-4, "{res}²: max {worst:e}, mean {mean:e}");
    let (h, w) = (37, 53);
    let (fa, fb) = (Key::new(frame(h, w, 9, 3), Vec::new()), Key::new(frame(h, w, 16, 4), Vec::new()));
    let sized = |backend: &Backend| {
        let mut frames = Vec::new();
        let how = AtSize { res, full: (&fa, &fb), size: (h, w), backend, opts: &opts, flow: &flow };
        at_size(&span, &how, &mut |f| {
            frames.push(f);
            true
        })
        .expect("at size");
        frames
    };
    let (worst, mean) = compare(&sized(&gpu), &sized(&Backend::Cpu));
    eprintln!("default in-between at {h}×{w}: max |gpu − cpu| = {worst:e}, mean {mean:e}");
    assert!(worst < 2e-3 && mean < 1e-4, "{h}×{w}: max {worst:e}, mean {mean:e}");
}

/// `--gpu auto` (`Backend::auto`) takes a real GPU only: on a software adapter (lavapipe) the CPU.
#[test]
fn auto_passes_over_a_software_adapter() {
    let Some(ctx) = ctx() else { return };
    let auto = Backend::auto();
    assert_eq!(matches!(auto, Backend::Gpu(_)), !ctx.is_software(), "{} (software: {})", ctx.info(), ctx.is_software());
}
