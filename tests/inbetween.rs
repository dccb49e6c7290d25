//! The warp method's options and the flow baseline on the editor fixture (a blob moving
//! (4, 3) px a frame, a tiny model that has barely learned the motion): refining the
//! manifold's alignment by optical flow brings the in-between close to the true frame, and so
//! does the flow method; bicubic sampling keeps the keys exact.

#![allow(clippy::expect_used, reason = "test helpers: a failed expect is the test failing")]

mod common;

use chad::image_buf::warp_cpu;
use chad::image_buf::PlanarRef;
use chad::inbetween::warp::{along_with, FlowMotion, Motion, MotionKind, Sampling, WarpOptions};
use chad::inbetween::{detail_parts, synthesize, DetailParams, Method, Render, Span, StageTimes, Structure, SynthError};
use chad::keys::Key;
use chad::model::Model;
use chad::pixels::{planar, planar_image};
use chad::synth::flow::{dis_flow_pair, FlowParams};

fn mean_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
}

#[test]
fn flow_refinement_and_the_flow_method_find_the_motion_the_tiny_manifold_misses() {
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    let (a, b) = (key(2), key(6));
    let ts = [0.0f32, 0.5, 1.0];
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let truth = planar(clip.frame(4), 128);
    let cpu = chad::gpu::Backend::Cpu;
    let flow = FlowParams::default();
    let plain = along_with(&model, &span, &cpu, &WarpOptions::PLAIN, &flow).expect("plain");
    let refine = WarpOptions { motion: Motion::of(MotionKind::Manifold), ..WarpOptions::PLAIN };
    let refined = along_with(&model, &span, &cpu, &refine, &flow).expect("refined");
    let bicubic = along_with(&model, &span, &cpu, &WarpOptions { sampling: Sampling::Bicubic, ..refine }, &flow).expect("bicubic");
    let bspline = along_with(&model, &span, &cpu, &WarpOptions { sampling: Sampling::Bspline, ..refine }, &flow).expect("bspline");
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

/// The default warp motion is the flow method's, bent by the manifold where the path leaves
/// the straight line in Z: on that line, bilinear, with the plain blend, it is the flow
/// method's frame exactly; between a key and itself (no flow) on the straight line it is that
/// key, and on a detour through other codes it is the key warped by the bend
/// x(z(t)) − x((1 − t)·z_A + t·z_B) alone, the fields computed here from the decoder.
#[test]
fn the_flow_motion_is_the_flow_methods_bent_where_the_path_leaves_the_line() {
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let key = |i: usize, code: usize| Key::from_clip(&clip, i, model.code(code).to_vec());
    let ts = [0.0f32, 0.3, 0.5, 1.0];
    let lerp = |a: &[f32], b: &[f32], t: f32| -> Vec<f32> { a.iter().zip(b).map(|(p, q)| (1.0 - t) * p + t * q).collect() };
    let line = |a: &Key, b: &Key| -> Vec<Vec<f32>> { ts.iter().map(|&t| lerp(&a.code, &b.code, t)).collect() };
    let cpu = chad::gpu::Backend::Cpu;
    let flow = FlowParams::default();
    let bare_flow = FlowMotion { splat: false, fallback: false, tangents: false, ..FlowMotion::default() };
    let bare = WarpOptions { motion: Motion::Flow(bare_flow), sampling: Sampling::Bilinear, keep_texture: false, refiner: false };
    let bare_with = |m: FlowMotion| WarpOptions { motion: Motion::Flow(m), ..bare };

    let (a, b) = (key(2, 2), key(6, 6));
    let codes = line(&a, &b);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let by_flow = synthesize(&model, &Render::new(Method::Flow), &span, &mut StageTimes::default()).expect("flow");
    // On the straight line there is no bend.
    assert_eq!(along_with(&model, &span, &cpu, &bare, &flow).expect("on the line"), by_flow);
    // With splatted flows: the keys warped by the splatted flows of the same DIS pair, built
    // here from the public pieces. Without spatial propagation: with it the blob's motion
    // spreads over the whole flat ground (any flow fits a flat patch), and under a constant
    // flow splatting and Super SloMo's flows agree, so the test could not tell them apart.
    let flow = FlowParams { spatial_propagation: false, ..flow };
    let splatted = along_with(&model, &span, &cpu, &bare_with(FlowMotion { splat: true, ..bare_flow }), &flow).expect("splatted");
    let slomo = along_with(&model, &span, &cpu, &bare, &flow).expect("Super SloMo's flows");
    let (fa, fb) = (planar_image(&a.pixels, 128), planar_image(&b.pixels, 128));
    let (f01, f10) = dis_flow_pair(fa.view(), fb.view(), &flow);
    let (w01, w10) = (
        chad::inbetween::flow::match_weights(fa.view(), fb.view(), &f01),
        chad::inbetween::flow::match_weights(fb.view(), fa.view(), &f10),
    );
    for (i, &t) in ts.iter().enumerate().filter(|(_, &t)| t > 0.0 && t < 1.0) {
        let (s0, s1) = chad::inbetween::flow::splatted_flows(&f01, &f10, &w01, &w10, 128, t);
        let want = lerp(&warp_cpu(fa.view(), &s0), &warp_cpu(fb.view(), &s1), t);
        assert!(mean_abs(&splatted[i], &want) < 1e-6, "t = {t}: the splatted flows were not the ones used");
        assert!(mean_abs(&splatted[i], &slomo[i]) > 1e-5, "t = {t}: splatting changed nothing");
    }
    // With the fallback: the splatted in-between mixed with the dissolve by each key's motion
    // support, carried onto the in-between by the same flows.
    let fallback =
        along_with(&model, &span, &cpu, &bare_with(FlowMotion { splat: true, fallback: true, ..bare_flow }), &flow).expect("fallback");
    let (sa, sb) = (
        chad::inbetween::trust::motion_support(fa.view(), fb.view(), &f01),
        chad::inbetween::trust::motion_support(fb.view(), fa.view(), &f10),
    );
    for (i, &t) in ts.iter().enumerate().filter(|(_, &t)| t > 0.0 && t < 1.0) {
        let (s0, s1) = chad::inbetween::flow::splatted_flows(&f01, &f10, &w01, &w10, 128, t);
        let keep = lerp(&warp_cpu(PlanarRef::new(&sa, 1, 128, 128), &s0), &warp_cpu(PlanarRef::new(&sb, 1, 128, 128), &s1), t);
        let dissolve = lerp(&fa, &fb, t);
        let want: Vec<f32> =
            (0..splatted[i].len()).map(|q| keep[q % (128 * 128)] * splatted[i][q] + (1.0 - keep[q % (128 * 128)]) * dissolve[q]).collect();
        assert!(mean_abs(&fallback[i], &want) < 1e-6, "t = {t}: not the splatted frame mixed with the dissolve by the support");
        assert!(keep.iter().all(|k| (0.0..=1.0).contains(k)), "t = {t}: a support outside 0..1");
    }

    // Key 2's pixels at both ends, with the codes of frames 0 and 8, and a path through the
    // codes of frames 3 and 5 instead of the line: the flows between the keys vanish and
    // only the detour's bend moves the picture.
    let (a, b) = (key(2, 0), key(2, 8));
    let pixels = planar(&a.pixels, 128);
    let on_line = line(&a, &b);
    let span = Span { a: &a, b: &b, codes: &on_line, ts: &ts };
    let still = along_with(&model, &span, &cpu, &bare, &flow).expect("still");
    assert!(still.iter().all(|f| mean_abs(f, &pixels) < 1e-4), "a key against itself on the line moved");
    let detour = vec![a.code.clone(), model.code(3).to_vec(), model.code(5).to_vec(), b.code.clone()];
    let span = Span { a: &a, b: &b, codes: &detour, ts: &ts };
    let bent = along_with(&model, &span, &cpu, &bare, &flow).expect("bent");
    let res = 128;
    let fsize = 2 * res * res;
    let decode = |codes: &[Vec<f32>]| -> Vec<f32> {
        model.fields(&codes.concat()).expect("fields").flatten_all().expect("flat").to_vec1().expect("vec")
    };
    let (on_path, straight) = (decode(&detour), decode(&on_line));
    for (i, &t) in ts.iter().enumerate().filter(|(_, &t)| t > 0.0 && t < 1.0) {
        let bend: Vec<f32> = (i * fsize..(i + 1) * fsize).map(|q| on_path[q] - straight[q]).collect();
        let moved = bend.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        assert!(moved > 0.05, "t {t}: the bend moves nothing ({moved} px), the test would not see it");
        let want = chad::image_buf::warp_cpu(PlanarRef::new(&pixels, 3, res, res), &bend);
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
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    let (a, b) = (key(2), key(6));
    let ts = [0.25f32, 0.75];
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    // The warp's own flow between the keys (the default's fast flow), as detail transfer uses.
    let warp_opts = WarpOptions::default();
    let parts =
        chad::inbetween::warp::parts(&model, &span, &chad::gpu::Backend::Cpu, &warp_opts, &warp_opts.flow_params()).expect("warp parts");
    // Keys only, no smoothness, no dissolve, no trust mask: the data term alone picks the key
    // nearer in t (its distance from the blend is t or 1 − t times the keys' difference), and
    // the pair is that key as the warp placed it over the warp's in-between.
    let detail = DetailParams { k: 0, beta: 0.0, trust: false, dissolve: 1, structure: Structure::Warp, ..DetailParams::default() };
    let how = Render { method: Method::Detail, detail: detail.clone(), clip: Some(&clip), ..Render::default() };
    let pairs = detail_parts(&model, &how, &span, &mut StageTimes::default()).expect("detail on warp without γ");
    assert_eq!(pairs[0], (parts[0].a.to_vec(), parts[0].blend()));
    assert_eq!(pairs[1], (parts[1].b.to_vec(), parts[1].blend()));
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
    let no_clip = Render { clip: None, ..how };
    assert!(matches!(synthesize(&model, &no_clip, &span, &mut StageTimes::default()), Err(SynthError::NeedsFrames)));
}

/// The footage's tangents: a blob that goes right and comes back, s(τ) = 0.4·(τ − 3)(11 − τ) px,
/// so that keys 3 and 11 show it in the same place and the straight line between them does not
/// move it at all. The frames just outside the segment (0 and 14) show how fast it leaves and
/// returns; with them the in-betweens follow the curve (at the middle, half the one-sided
/// differences' tangents put the blob 4.4 px out, against the true 6.4; the errors are 0.56–0.6
/// of the straight line's) and come far closer to the true frames than its still blob. Without
/// footage (image keys), or with the option off, the in-betweens are the straight line's.
#[test]
fn footage_tangents_follow_a_motion_the_straight_line_between_the_keys_cannot_see() {
    let (_, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let s = |tau: f64| 0.4 * (tau - 3.0) * (11.0 - tau);
    let pixels: Vec<u8> = (0..15).flat_map(|tau| common::blob_frame(128, 56.0 + s(f64::from(tau)), 64.0)).collect();
    let clip = chad::video::Clip::in_memory(128, pixels, "go and return");
    let code = model.code(0).to_vec();
    let (a, b) = (Key::from_clip(&clip, 3, code.clone()), Key::from_clip(&clip, 11, code.clone()));
    assert_eq!(a.footage.as_ref().and_then(|f| f.before.as_ref()).map(|n| n.distance), Some(3));
    let ts = [0.25f32, 0.5, 0.75];
    let codes = vec![code.clone(); ts.len()];
    let cpu = chad::gpu::Backend::Cpu;
    let opts = WarpOptions { sampling: Sampling::Bilinear, keep_texture: false, refiner: false, ..WarpOptions::default() };
    let flow = opts.flow_params();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let curved = along_with(&model, &span, &cpu, &opts, &flow).expect("tangents");
    let straight = along_with(
        &model,
        &span,
        &cpu,
        &WarpOptions { motion: Motion::Flow(FlowMotion { tangents: false, ..FlowMotion::default() }), ..opts },
        &flow,
    )
    .expect("straight");
    for (i, &t) in ts.iter().enumerate() {
        let truth = planar(clip.frame(3 + (8.0 * t) as usize), 128);
        let (e_curved, e_straight) = (mean_abs(&curved[i], &truth), mean_abs(&straight[i], &truth));
        assert!(e_curved < 0.75 * e_straight, "t = {t}: tangents {e_curved} vs the straight line {e_straight}");
    }
    // Keys without footage: the straight line's frames exactly.
    let (ia, ib) = (Key::new(a.pixels.clone(), code.clone()), Key::new(b.pixels.clone(), code));
    let bare = along_with(&model, &Span { a: &ia, b: &ib, codes: &codes, ts: &ts }, &cpu, &opts, &flow).expect("image keys");
    assert_eq!(bare, straight);
}

/// The warp hands each in-between on as it is drawn and stops when told: told to stop after the
/// second, it draws no third and says it stopped; never told, it is `along_with`'s frames.
#[test]
fn the_warp_stops_between_in_betweens_when_cancelled() {
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let (a, b) = (Key::from_clip(&clip, 2, model.code(2).to_vec()), Key::from_clip(&clip, 6, model.code(6).to_vec()));
    let ts = [0.25f32, 0.5, 0.75];
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let (cpu, opts) = (chad::gpu::Backend::Cpu, WarpOptions::default());
    let flow = opts.flow_params();
    let mut cut = Vec::new();
    let stop_after_two = &mut |f: Vec<f32>| {
        cut.push(f);
        cut.len() < 2
    };
    let done = chad::inbetween::warp::each(Some(&model), 128, &span, &cpu, &opts, &flow, stop_after_two).expect("stopped");
    assert!(!done, "a stopped segment said it was whole");
    assert_eq!(cut.len(), 2, "drawn past the stop");
    let mut whole = Vec::new();
    let all = chad::inbetween::warp::each(Some(&model), 128, &span, &cpu, &opts, &flow, &mut |f| {
        whole.push(f);
        true
    });
    assert!(all.expect("whole"));
    let by_along = along_with(&model, &span, &cpu, &opts, &flow).expect("along_with");
    assert_eq!(whole, by_along);
    assert_eq!(cut[..], by_along[..2], "what was drawn before the stop is the whole's");
}
