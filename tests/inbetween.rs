//! The warp method's options and the flow baseline on the editor fixture (a blob moving
//! (4, 3) px a frame, a tiny model that has barely learned the motion): refining the
//! manifold's alignment by optical flow brings the in-between close to the true frame, and so
//! does the flow method; bicubic sampling keeps the keys exact.

#![allow(clippy::expect_used, reason = "test helpers: a failed expect is the test failing")]

mod common;

use chad::inbetween::warp::{along_with, Motion, Sampling, WarpOptions};
use chad::inbetween::{detail_parts, synthesize, DetailParams, Method, Render, Span, StageTimes, Structure, SynthError};
use chad::keys::Key;
use chad::model::Model;
use chad::pixels::planar;
use chad::synth::flow::FlowParams;

fn mean_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
}

#[test]
fn flow_refinement_and_the_flow_method_find_the_motion_the_tiny_manifold_misses() {
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let key = |i: usize| Key { pixels: clip.frame(i).to_vec(), code: model.code(i).to_vec() };
    let (a, b) = (key(2), key(6));
    let ts = [0.0f32, 0.5, 1.0];
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let truth = planar(clip.frame(4), 128);
    let cpu = chad::gpu::Backend::Cpu;
    let flow = FlowParams::default();
    let plain = along_with(&model, &span, &cpu, &WarpOptions::PLAIN, &flow).expect("plain");
    let refined = along_with(&model, &span, &cpu, &WarpOptions { refine: true, ..WarpOptions::PLAIN }, &flow).expect("refined");
    let bicubic = along_with(&model, &span, &cpu, &WarpOptions { refine: true, sampling: Sampling::Bicubic, ..WarpOptions::PLAIN }, &flow)
        .expect("bicubic");
    let bspline = along_with(&model, &span, &cpu, &WarpOptions { refine: true, sampling: Sampling::Bspline, ..WarpOptions::PLAIN }, &flow)
        .expect("bspline");
    let by_flow = synthesize(&model, &Render::new(Method::Flow), &span, &mut StageTimes::default()).expect("flow");
    let (e_plain, e_refined, e_bicubic, e_flow) =
        (mean_abs(&plain[1], &truth), mean_abs(&refined[1], &truth), mean_abs(&bicubic[1], &truth), mean_abs(&by_flow[1], &truth));
    assert!(e_refined < 0.6 * e_plain, "refinement did not help: {e_plain} -> {e_refined}");
    assert!(e_bicubic < 0.6 * e_plain, "bicubic refinement did not help: {e_plain} -> {e_bicubic}");
    assert!(e_flow < 0.6 * e_plain, "the flow method is no better than the tiny manifold: {e_flow} vs {e_plain}");
    // The keys themselves are returned exactly, whatever the options.
    assert!(mean_abs(&bspline[1], &truth) < 0.6 * e_plain, "B-spline refinement did not help");
    for out in [&plain, &refined, &bicubic, &bspline, &by_flow] {
        assert_eq!(out[0], planar(&a.pixels, 128));
        assert_eq!(out[2], planar(&b.pixels, 128));
    }
}

/// The default warp motion is the flow method's plus the manifold's bend: without the bend,
/// bilinear, with the plain blend, it is the flow method's frame exactly; and between a key and
/// itself (no flow) it is that key warped by the bend x(t) − ((1 − t)·x_A + t·x_B) alone, the
/// field computed here from the decoder.
#[test]
fn the_flow_motion_is_the_flow_methods_plus_the_manifolds_bend() {
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let key = |i: usize, code: usize| Key { pixels: clip.frame(i).to_vec(), code: model.code(code).to_vec() };
    let ts = [0.0f32, 0.3, 0.5, 1.0];
    let lerp = |a: &Key, b: &Key| -> Vec<Vec<f32>> {
        ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect()
    };
    let cpu = chad::gpu::Backend::Cpu;
    let flow = FlowParams::default();
    let bare =
        WarpOptions { motion: Motion::Flow, sampling: Sampling::Bilinear, keep_texture: false, refiner: false, ..WarpOptions::default() };

    let (a, b) = (key(2, 2), key(6, 6));
    let codes = lerp(&a, &b);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let unbent = along_with(&model, &span, &cpu, &WarpOptions { bend: false, ..bare }, &flow).expect("no bend");
    let by_flow = synthesize(&model, &Render::new(Method::Flow), &span, &mut StageTimes::default()).expect("flow");
    assert_eq!(unbent, by_flow);

    // Key 2's pixels at both ends, with the codes of frames 0 and 8: the flows between the
    // keys vanish and only the bend moves the picture.
    let (a, b) = (key(2, 0), key(2, 8));
    let codes = lerp(&a, &b);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let bent = along_with(&model, &span, &cpu, &bare, &flow).expect("bent");
    let res = 128;
    let fsize = 2 * res * res;
    let all: Vec<f32> = codes.concat();
    let fields: Vec<f32> = model.fields(&all).expect("fields").flatten_all().expect("flat").to_vec1().expect("vec");
    let (xa, xb) = (&fields[..fsize], &fields[3 * fsize..]);
    let pixels = planar(&a.pixels, res);
    for (i, &t) in ts.iter().enumerate().filter(|(_, &t)| t > 0.0 && t < 1.0) {
        let xt = &fields[i * fsize..(i + 1) * fsize];
        let bend: Vec<f32> = (0..fsize).map(|q| xt[q] - ((1.0 - t) * xa[q] + t * xb[q])).collect();
        let moved = bend.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        assert!(moved > 0.05, "t {t}: the bend moves nothing ({moved} px), the test would not see it");
        let want = chad::model::warp::warp_cpu(&pixels, 3, res, res, &bend);
        // The picture moves by a little (the fixture's model has barely learned) but the
        // frame is the bend's to within 5 % of that motion (a sign error gives 200 %).
        let (err, motion) = (mean_abs(&bent[i], &want), mean_abs(&want, &pixels));
        assert!(motion > 1e-5, "t {t}: the bend does not move the frame ({motion})");
        assert!(err < 0.05 * motion, "t {t}: {err} from the key warped by the bend alone (its motion {motion})");
    }
}

#[test]
fn detail_on_the_warp_structure_takes_the_nearer_keys_detail_and_needs_no_generator() {
    let (frames, model_path) = common::editor_fixture();
    let (mut model, _) = Model::load(model_path).expect("model");
    model.gan = None;
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let key = |i: usize| Key { pixels: clip.frame(i).to_vec(), code: model.code(i).to_vec() };
    let (a, b) = (key(2), key(6));
    let ts = [0.25f32, 0.75];
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let parts = chad::inbetween::warp::parts(&model, &span, &chad::gpu::Backend::Cpu, &WarpOptions::default(), &FlowParams::default())
        .expect("warp parts");
    // Keys only, no smoothness, no dissolve, no trust mask: the data term alone picks the key
    // nearer in t (its distance from the blend is t or 1 − t times the keys' difference), and
    // the pair is that key as the warp placed it over the warp's in-between.
    let detail = DetailParams { k: 0, beta: 0.0, trust: false, dissolve: 1, structure: Structure::Warp, ..DetailParams::default() };
    let how = Render { method: Method::Detail, detail: detail.clone(), frames: Some(&clip), ..Render::default() };
    let pairs = detail_parts(&model, &how, &span, &mut StageTimes::default()).expect("detail on warp without γ");
    assert_eq!(pairs[0], (parts[0].a.clone(), parts[0].blend()));
    assert_eq!(pairs[1], (parts[1].b.clone(), parts[1].blend()));
    // The warp in-between is the warp method's frame.
    let warp = synthesize(&model, &Render::new(Method::Warp), &span, &mut StageTimes::default()).expect("warp");
    assert_eq!(pairs[0].1, warp[0]);
    // λ → ∞ is the structure itself; with neighbours and the defaults it still needs no γ.
    let how = Render { detail: DetailParams { lambda: f32::INFINITY, ..DetailParams::default() }, ..how };
    let out = synthesize(&model, &how, &span, &mut StageTimes::default()).expect("detail, defaults");
    for (o, w) in out.iter().zip(&warp) {
        assert!(o.iter().zip(w).all(|(x, y)| (x - y).abs() < 1e-5));
    }
    // On γ's structure the missing generator is named; without the clip, the clip.
    let on_gan = Render { detail: DetailParams { structure: Structure::Gan, ..detail }, ..how.clone() };
    assert!(matches!(synthesize(&model, &on_gan, &span, &mut StageTimes::default()), Err(SynthError::NoGenerator)));
    let no_clip = Render { frames: None, ..how };
    assert!(matches!(synthesize(&model, &no_clip, &span, &mut StageTimes::default()), Err(SynthError::NeedsFrames)));
}
