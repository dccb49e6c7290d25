//! Parity of the GPU path (`chad::gpu`) with the CPU references, on whatever adapter `GpuContext::headless`
//! finds (Mesa's lavapipe in CI). Without an adapter the tests skip, unless `CI=true`, where they fail.

mod common;

use chad::gpu::{Backend, GpuBlendFrame, GpuContext};
use chad::image_buf::resample::upsample_cpu;
use chad::image_buf::warp_cpu;
use chad::image_buf::PlanarRef;
use chad::rng::SplitMix64;
use chad::synth::blend::{BlendPlan, BlendSpectra};

use common::{gpu_ctx as ctx, max_diff, uniform};

const SIZES: [(usize, usize); 3] = [(128, 128), (256, 256), (37, 53)];
/// The blend's sizes: powers of two take the fast transform (square and not), the others the matrix products.
const BLEND_SIZES: [(usize, usize); 5] = [(128, 128), (256, 256), (32, 8), (37, 53), (64, 48)];
const LAMBDAS: [f32; 5] = [1e-3, 1e-1, 1.0, 10.0, 1e3];

#[test]
fn warp_full_res_field_matches_cpu() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(11);
    for (h, w) in SIZES {
        let c = 3;
        let img = uniform(&mut rng, c * h * w, 0.0, 1.0);
        let field = uniform(&mut rng, 2 * h * w, -6.0, 6.0);
        let gpu = ctx.warp(PlanarRef::new(&img, c, h, w), &field, (h, w)).expect("gpu warp");
        let d = max_diff(&gpu, &warp_cpu(PlanarRef::new(&img, c, h, w), &field));
        eprintln!("warp {h}×{w}: max |gpu − cpu| = {d:e}");
        assert!(d < 1e-4, "{h}×{w}: max |gpu − cpu| = {d:e}");
    }
}

#[test]
fn warp_low_res_field_matches_upsample_then_warp() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(12);
    for ((fh, fw), (h, w)) in [((32, 32), (128, 128)), ((9, 13), (37, 53)), ((16, 16), (256, 256))] {
        let c = 3;
        let img = uniform(&mut rng, c * h * w, 0.0, 1.0);
        let field = uniform(&mut rng, 2 * fh * fw, -6.0, 6.0);
        let gpu = ctx.warp(PlanarRef::new(&img, c, h, w), &field, (fh, fw)).expect("gpu warp");
        let full = upsample_cpu(&field, 2, (fh, fw), (h, w));
        let d = max_diff(&gpu, &warp_cpu(PlanarRef::new(&img, c, h, w), &full));
        eprintln!("warp {fh}×{fw} → {h}×{w}: max |gpu − cpu| = {d:e}");
        assert!(d < 1e-4, "{fh}×{fw} → {h}×{w}: max |gpu − cpu| = {d:e}");
    }
}

#[test]
fn reblend_matches_blend_spectra() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(13);
    for (h, w) in BLEND_SIZES {
        let c = 3;
        let s = uniform(&mut rng, c * h * w, 0.0, 1.0);
        let t = uniform(&mut rng, c * h * w, 0.0, 1.0);
        let plan = BlendPlan::new(h, w);
        let spectra = BlendSpectra::new(&plan, &s, &t, c);
        let frame = GpuBlendFrame::new(&ctx.device, &ctx.blend, &plan, &s, &t, c).expect("gpu frame");
        for lambda in LAMBDAS.into_iter().chain([0.0, f32::INFINITY]) {
            frame.reblend(&ctx.device, &ctx.queue, &ctx.blend, lambda).expect("reblend");
            let gpu = frame.read_result(&ctx.device, &ctx.queue).expect("read back");
            let d = max_diff(&gpu, &spectra.blend(&plan, lambda));
            eprintln!("blend {h}×{w}, λ = {lambda}: max |gpu − cpu| = {d:e}");
            assert!(d < 1e-4, "{h}×{w}, λ = {lambda}: max |gpu − cpu| = {d:e}");
        }
    }
}

#[test]
fn reblend_texture_is_clamped_result() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(14);
    // The matrix products' column pass and the fast transform's write the texture.
    for (c, h, w) in [(3, 37, 53), (3, 32, 64), (1, 16, 16)] {
        // Sharp source detail on a smooth target overshoots [0, 1] at small λ, so clamping is exercised.
        let s = uniform(&mut rng, c * h * w, -0.5, 1.5);
        let t = uniform(&mut rng, c * h * w, 0.2, 0.8);
        let plan = BlendPlan::new(h, w);
        let frame = GpuBlendFrame::new(&ctx.device, &ctx.blend, &plan, &s, &t, c).expect("gpu frame");
        frame.reblend(&ctx.device, &ctx.queue, &ctx.blend, 0.1).expect("reblend");
        let f = frame.read_result(&ctx.device, &ctx.queue).expect("read back");
        let rgba = frame.read_texture(&ctx.device, &ctx.queue).expect("texture");
        assert_eq!(rgba.len(), h * w * 4);
        for p in 0..h * w {
            for ch in 0..3 {
                let want = f[(ch % c) * h * w + p].clamp(0.0, 1.0) * 255.0;
                let got = f32::from(rgba[p * 4 + ch]);
                assert!((got - want).abs() <= 0.6, "{h}×{w}×{c}: pixel {p} channel {ch}: {got} vs {want}");
            }
            assert_eq!(rgba[p * 4 + 3], 255);
        }
    }
}

#[test]
fn backends_agree() {
    let mut rng = SplitMix64::new(15);
    let (c, h, w) = (3, 37, 53);
    let img = uniform(&mut rng, c * h * w, 0.0, 1.0);
    let field = uniform(&mut rng, 2 * 9 * 13, -6.0, 6.0);
    let t = uniform(&mut rng, c * h * w, 0.0, 1.0);
    let cpu = Backend::Cpu;
    let warped = cpu.warp(PlanarRef::new(&img, c, h, w), &field, (9, 13)).expect("cpu warp");
    assert_eq!(warped, warp_cpu(PlanarRef::new(&img, c, h, w), &upsample_cpu(&field, 2, (9, 13), (h, w))));
    let frame = cpu.prepare_blend(&warped, &t, c, (h, w)).expect("cpu frame");
    let plan = BlendPlan::new(h, w);
    let want = BlendSpectra::new(&plan, &warped, &t, c).blend(&plan, 1.0);
    assert_eq!(cpu.reblend(&frame, 1.0).expect("cpu reblend"), want);
    assert!(cpu.reblend(&frame, -1.0).is_err());
    assert!(cpu.warp(PlanarRef::new(&img, c, h, w), &field[1..], (9, 13)).is_err());
    let Some(_) = ctx() else { return };
    let gpu = Backend::Gpu(Box::new(GpuContext::headless().expect("adapter")));
    let gw = gpu.warp(PlanarRef::new(&img, c, h, w), &field, (9, 13)).expect("gpu warp");
    assert!(max_diff(&gw, &warped) < 1e-4);
    let gframe = gpu.prepare_blend(&warped, &t, c, (h, w)).expect("gpu frame");
    assert!(max_diff(&gpu.reblend(&gframe, 1.0).expect("gpu reblend"), &want) < 1e-4);
}

/// Latencies at 256×256×3: warp (upload, dispatch, read back) and a λ change → result (blend, inverse DCT,
/// texture, read back), GPU and CPU. Run with `cargo test --release --test gpu -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_256() {
    let Some(ctx) = ctx() else { return };
    let mut rng = SplitMix64::new(16);
    let (c, h, w) = (3, 256, 256);
    let img = uniform(&mut rng, c * h * w, 0.0, 1.0);
    let field = uniform(&mut rng, 2 * h * w, -6.0, 6.0);
    let low = uniform(&mut rng, 2 * 32 * 32, -6.0, 6.0);
    let t = uniform(&mut rng, c * h * w, 0.0, 1.0);
    let n = 10;
    let time = |f: &mut dyn FnMut(usize)| {
        f(0);
        let t0 = std::time::Instant::now();
        (0..n).for_each(&mut *f);
        t0.elapsed() / n as u32
    };
    let gpu_warp = time(&mut |_| drop(std::hint::black_box(ctx.warp(PlanarRef::new(&img, c, h, w), &field, (h, w)).expect("warp"))));
    let gpu_warp_low = time(&mut |_| drop(std::hint::black_box(ctx.warp(PlanarRef::new(&img, c, h, w), &low, (32, 32)).expect("warp"))));
    let cpu_warp = time(&mut |_| drop(std::hint::black_box(warp_cpu(PlanarRef::new(&img, c, h, w), &field))));
    let plan = BlendPlan::new(h, w);
    let t0 = std::time::Instant::now();
    let frame = GpuBlendFrame::new(&ctx.device, &ctx.blend, &plan, &img, &t, c).expect("frame");
    let gpu_prepare = t0.elapsed();
    let t0 = std::time::Instant::now();
    frame.reblend(&ctx.device, &ctx.queue, &ctx.blend, 0.05).expect("reblend");
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
    let first = t0.elapsed();
    let gpu_reblend = time(&mut |i| {
        frame.reblend(&ctx.device, &ctx.queue, &ctx.blend, 0.1 * (i + 1) as f32).expect("reblend");
        drop(std::hint::black_box(frame.read_result(&ctx.device, &ctx.queue).expect("read")));
    });
    let gpu_dispatch = time(&mut |i| {
        frame.reblend(&ctx.device, &ctx.queue, &ctx.blend, 0.1 * (i + 1) as f32).expect("reblend");
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
    });
    let spectra = BlendSpectra::new(&plan, &img, &t, c);
    let cpu_reblend = time(&mut |i| drop(std::hint::black_box(spectra.blend(&plan, 0.1 * (i + 1) as f32))));
    let t0 = std::time::Instant::now();
    drop(GpuContext::headless().expect("adapter"));
    println!("adapter: {} (a new context, pipelines built: {:?})", ctx.info(), t0.elapsed());
    println!("256×256×3 warp: gpu {gpu_warp:?} (32² field: {gpu_warp_low:?}), cpu warp_cpu {cpu_warp:?}");
    println!("256×256×3 λ change → texture: gpu {gpu_dispatch:?} (dispatches and wait, as the editor shows it; the first {first:?})");
    println!("256×256×3 λ change → result: gpu {gpu_reblend:?} (read back included; frame upload incl. CPU forward DCTs {gpu_prepare:?}), cpu BlendSpectra::blend {cpu_reblend:?}");
}

/// Per-kernel latencies of the default in-between at 1280×720 and 1920×1080 (×3 channels), GPU (upload,
/// dispatches, read back) against the CPU twin. The splat's CPU twin is square (the model's size), so
/// it is timed at a square of about as many pixels (960², 1440²). Run with
/// `cargo test --release --test gpu -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_default() {
    let Some(ctx) = ctx() else { return };
    println!("adapter: {}", ctx.info());
    println!("{:<46} {:>12} {:>12}", "kernel (size)", "gpu", "cpu");
    for ((h, w), side) in [((720, 1280), 960), ((1080, 1920), 1440)] {
        timing_at(ctx, (h, w), side);
    }
}

/// [`timing_default`] at one size.
#[allow(clippy::expect_used, reason = "a timing test's helper: a failure is the test's")]
fn timing_at(ctx: &GpuContext, (h, w): (usize, usize), side: usize) {
    use chad::gpu::{GpuKeys, GpuSplatKeys};
    use chad::synth::texture::{fine_energy, preserving_blend_to};
    let mut rng = SplitMix64::new(17);
    let (c, n) = (3, 3 * h * w);
    let (a, b) = (uniform(&mut rng, n, 0.0, 1.0), uniform(&mut rng, n, 0.0, 1.0));
    let (ua, ub) = (uniform(&mut rng, 2 * h * w, -6.0, 6.0), uniform(&mut rng, 2 * h * w, -6.0, 6.0));
    let (va, vb) = (PlanarRef::new(&a, c, h, w), PlanarRef::new(&b, c, h, w));
    let time = |f: &mut dyn FnMut()| {
        f();
        let t0 = std::time::Instant::now();
        (0..3).for_each(|_| f());
        t0.elapsed() / 3
    };
    let row = |name: &str, gpu: std::time::Duration, cpu: std::time::Duration| {
        println!("{:<46} {gpu:>12.2?} {cpu:>12.2?}", format!("{name} ({w}×{h})"));
    };
    let spline = ctx.bspline.prefilter(&ctx.device, &ctx.queue, va);
    let g = time(&mut || {
        let s = ctx.bspline.prefilter(&ctx.device, &ctx.queue, va);
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
        drop(std::hint::black_box(s));
    });
    row("bspline prefilter", g, time(&mut || drop(std::hint::black_box(chad::image_buf::Bspline::new(va)))));
    let cpu_spline = chad::image_buf::Bspline::new(va);
    let g = time(&mut || drop(std::hint::black_box(ctx.bspline.warp(&ctx.device, &ctx.queue, &spline, &ua, true).expect("sample"))));
    row("bspline sampling", g, time(&mut || drop(std::hint::black_box(cpu_spline.warp(&ua)))));
    let g = time(&mut || drop(std::hint::black_box(ctx.texture.fine_energy(&ctx.device, &ctx.queue, va).expect("energy"))));
    row("fine energy", g, time(&mut || drop(std::hint::black_box(fine_energy(va)))));
    let (ea, eb) = (fine_energy(va), fine_energy(vb));
    let g = time(&mut || {
        drop(std::hint::black_box(ctx.texture.preserving_blend(&ctx.device, &ctx.queue, (va, vb), 0.4, Some((&ea, &eb))).expect("blend")));
    });
    row("preserving blend", g, time(&mut || drop(std::hint::black_box(preserving_blend_to(va, vb, &|_| 0.4, Some((&ea, &eb)))))));
    let (ga, gb) = (uniform(&mut rng, h * w, 0.0, 1.0), uniform(&mut rng, h * w, 0.0, 1.0));
    let g = time(&mut || {
        drop(std::hint::black_box(ctx.texture.fallback(&ctx.device, &ctx.queue, va, (&a, &b), (&ga, &gb), 0.4).expect("mix")));
    });
    let keep: Vec<f32> = ga.iter().zip(&gb).map(|(p, q)| 0.6 * p + 0.4 * q).collect();
    let dissolve: Vec<f32> = a.iter().zip(&b).map(|(p, q)| 0.6 * p + 0.4 * q).collect();
    let part = chad::inbetween::warp::WarpPart {
        a: chad::image_buf::Planar::new(a.clone(), c, h, w),
        b: chad::image_buf::Planar::new(b.clone(), c, h, w),
        t: 0.4,
        keep_texture: false,
        energy: None,
        fallback: Some((keep, dissolve)),
        blended: None,
    };
    row("fallback mix (cpu: + plain blend)", g, time(&mut || drop(std::hint::black_box(part.blend()))));
    let keys = GpuKeys::new(ctx, (va, vb), true).expect("keys").with_supports(&ctx.device, (&ga, &gb));
    let g = time(&mut || drop(std::hint::black_box(keys.part(ctx, chad::gpu::Fields::Host(&ua, &ub), 0.4).expect("part"))));
    println!("{:<46} {g:>12.2?} {:>12}", format!("whole part, keys resident ({w}×{h})"), "-");
    let m = side * side;
    let (f01, f10) = (uniform(&mut rng, 2 * m, -6.0, 6.0), uniform(&mut rng, 2 * m, -6.0, 6.0));
    let (w01, w10) = (uniform(&mut rng, m, 0.0, 1.0), uniform(&mut rng, m, 0.0, 1.0));
    let splat = GpuSplatKeys::new(&ctx.device, (&f01, &f10), (&w01, &w10), (side, side)).expect("splat keys");
    let g = time(&mut || drop(std::hint::black_box(ctx.splat.flows(&ctx.device, &ctx.queue, &splat, None, 0.4).expect("splat"))));
    let cpu = time(&mut || drop(std::hint::black_box(chad::inbetween::flow::splatted_flows(&f01, &f10, &w01, &w10, side, 0.4))));
    println!("{:<46} {g:>12.2?} {cpu:>12.2?}", format!("splatted flows ({side}²)"));
    timing_whole((h, w));
}

/// The whole default in-between drawn at `(h, w)` from keys at 128² (`at_size`, two in-betweens, the
/// segment's setup shared between them; the DIS flows between the keys on the CPU either way),
/// `Backend::Gpu` against `Backend::Cpu`.
#[allow(clippy::expect_used, reason = "a timing test's helper: a failure is the test's")]
fn timing_whole((h, w): (usize, usize)) {
    use chad::inbetween::warp::{at_size, AtSize, WarpOptions};
    use chad::keys::Key;
    let mut rng = SplitMix64::new(18);
    let mut bytes = |n: usize| -> Vec<u8> { (0..n).map(|_| (255.0 * rng.uniform()) as u8).collect() };
    let (a, b) = (Key::new(bytes(3 * 128 * 128), Vec::new()), Key::new(bytes(3 * 128 * 128), Vec::new()));
    let (fa, fb) = (Key::new(bytes(3 * h * w), Vec::new()), Key::new(bytes(3 * h * w), Vec::new()));
    let ts = [0.3f32, 0.6];
    let span = chad::inbetween::Span { a: &a, b: &b, codes: &[], ts: &ts };
    let (opts, flow) = (WarpOptions::default(), WarpOptions::default().flow_params());
    let gpu = Backend::Gpu(Box::new(GpuContext::headless().expect("adapter")));
    let run = |backend: &Backend| {
        let t0 = std::time::Instant::now();
        let mut keep = |f: Vec<f32>| {
            drop(std::hint::black_box(f));
            true
        };
        let how = AtSize { res: 128, full: (&fa, &fb), size: (h, w), backend, opts: &opts, flow: &flow };
        std::hint::black_box(at_size(&span, &how, &mut keep).expect("at size"));
        t0.elapsed() / ts.len() as u32
    };
    println!("{:<46} {:>12.2?} {:>12.2?}", format!("whole in-between, per frame ({w}×{h})"), run(&gpu), run(&Backend::Cpu));
}

/// `chad interpolate --gpu on` writes the frames of `--gpu off`, to a step of u8 rounding here and there.
#[test]
fn interpolate_on_the_gpu_matches_the_cpu() -> anyhow::Result<()> {
    if ctx().is_none() {
        return Ok(());
    }
    let dir = tempfile::tempdir()?;
    let frames = common::blob_folder(dir.path(), 32, 10, (9.0, 14.0), (1.5, 0.0))?;
    let model = dir.path().join("m.chad");
    let s = |p: &std::path::Path| p.to_str().unwrap_or_default().to_string();
    let out = common::train_tiny(&frames, &model, 6, 10, false);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for gpu in ["off", "on"] {
        let o = dir.path().join(gpu);
        let out = common::chad(&[
            "interpolate",
            "--model",
            &s(&model),
            "--keys",
            "1@0,8@5,3@9",
            "--path",
            "spline",
            "--gpu",
            gpu,
            "--out",
            &s(&o),
        ]);
        assert!(out.status.success(), "--gpu {gpu}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let names = common::pngs(&dir.path().join("off"));
    assert_eq!(names.len(), 10);
    assert_eq!(names, common::pngs(&dir.path().join("on")));
    // The default in-between's B-spline sampling, splats and keep texture run on the GPU too, with
    // f32 rounding of their own: a value may land on the other side of a u8 step.
    let (mut worst, mut differ, mut total) = (0u8, 0usize, 0usize);
    for n in &names {
        let (off, on) = (image::open(dir.path().join("off").join(n))?.to_rgb8(), image::open(dir.path().join("on").join(n))?.to_rgb8());
        assert_eq!(off.dimensions(), on.dimensions(), "{n}");
        for (p, q) in off.as_raw().iter().zip(on.as_raw()) {
            worst = worst.max(p.abs_diff(*q));
            differ += usize::from(p != q);
            total += 1;
        }
    }
    eprintln!("--gpu on vs off: {differ} of {total} values differ, by at most {worst}");
    assert!(worst <= 1 && differ * 100 <= total, "{differ} of {total} values differ, by up to {worst}");
    Ok(())
}
