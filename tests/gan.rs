//! The generator γ: its fit reports progress and can be cancelled; at a training frame's code
//! it draws that frame's PCA picture; it is saved in the model file and reloads identically; a
//! non-finite loss stops with a clear error; a file with the earlier γ is read without it.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use chad::model::gan::train::{train_gan, GanConfig};
use chad::model::train::{train, TrainConfig};
use chad::model::{Model, ModelError};

fn manifold(dir: &std::path::Path) -> anyhow::Result<(chad::video::Clip, Model)> {
    let clip = common::moving_blob_clip(32, 12, (10.0, 12.0), (1.0, 0.5));
    let cfg = TrainConfig { z_dim: 8, batch: 12, start_frames: 12, final_epochs: 5, field_res: 8, ..TrainConfig::default() };
    let model = train(&clip, "synthetic", &cfg, &dir.join("m.chad"), false, &mut |_| true)?;
    Ok((clip, model))
}

/// [`manifold`] with γ fitted to it (the model file written into `dir`).
fn manifold_with_gan(dir: &std::path::Path) -> anyhow::Result<(chad::video::Clip, Model)> {
    let (clip, mut model) = manifold(dir)?;
    train_gan(&mut model, &clip, &GanConfig::default(), &dir.join("g.chad"), &mut |_| true)?;
    Ok((clip, model))
}

/// Mean L1 of γ(x(zᵢ)) against fᵢ over the clip.
fn recon_l1(model: &Model, clip: &chad::video::Clip) -> anyhow::Result<f32> {
    let out = model.generate(&model.codes)?.expect("generator");
    let res = clip.res as usize;
    let mut sum = 0.0f32;
    for (i, g) in out.iter().enumerate() {
        let f = chad::pixels::planar(clip.frame(i), res);
        sum += f.iter().zip(g).map(|(a, b)| (a - b).abs()).sum::<f32>() / f.len() as f32;
    }
    Ok(sum / clip.len() as f32)
}

#[test]
fn generator_fits_draws_the_clip_saves_and_reloads() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (clip, mut model) = manifold(dir.path())?;
    let out = dir.path().join("g.chad");
    // A cancelled fit writes nothing and leaves the model without γ.
    let first = train_gan(&mut model, &clip, &GanConfig::default(), &out, &mut |p| p.step < 3);
    assert!(matches!(first, Err(ModelError::Cancelled)), "{first:?}");
    assert!(!out.exists() && model.gan.is_none());
    let mut steps = Vec::new();
    train_gan(&mut model, &clip, &GanConfig::default(), &out, &mut |p| {
        steps.push(p.step);
        p.l1.is_finite()
    })?;
    assert_eq!(steps, (1..=12).collect::<Vec<u64>>(), "one step per training frame of the 12");
    // At a training frame's own code, γ is that frame's PCA picture: its own anchor agrees
    // exactly (weight 1), is moved by a zero field, and its first components are the code's.
    let gamma = &model.gan.as_ref().expect("γ").anchors;
    for i in [0, 5, 11] {
        let x: Vec<f32> = model.low_fields(model.code(i))?.flatten_all()?.to_vec1()?;
        let got = gamma.draw(&model, model.code(i), &x)?;
        let want = chad::model::gan::anchors::reconstruction(&model, i);
        let d = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(d < 1e-4, "frame {i}: γ differs from its PCA picture by {d}");
    }
    // γ draws the clip far better than the clip's mean frame does.
    let (g, m) = (recon_l1(&model, &clip)?, mean_l1(&model, &clip));
    assert!(g < 0.2 * m, "γ's L1 {g} against the mean frame's {m}");
    // The file holds γ's settings, and γ reloads to the same frames.
    let (loaded, extra) = Model::load(&out)?;
    assert!(extra.is_empty(), "finished model keeps training state: {:?}", extra.keys().collect::<Vec<_>>());
    // Reading the file runs no decoder pass over the anchors (it made every load of the demo
    // take a second); γ's first frame does.
    let gamma_loaded = &loaded.gan.as_ref().expect("γ").anchors;
    assert!(!gamma_loaded.fields_computed(), "reading the model computed γ's anchor fields");
    assert_eq!(loaded.gan.as_ref().map(|g| g.anchors.config().clone()), Some(gamma.config().clone()));
    // (The file keeps the PCA's basis in f16, so the reloaded frames differ by its rounding.)
    let (again, before) = (loaded.generate(&loaded.codes)?.expect("γ"), model.generate(&model.codes)?.expect("γ"));
    assert!(loaded.gan.as_ref().expect("γ").anchors.fields_computed());
    let d = again.iter().flatten().zip(before.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(d < 5e-3, "γ after reloading differs by {d}");
    Ok(())
}

/// Mean L1 of the PCA's mean frame against each frame of the clip.
fn mean_l1(model: &Model, clip: &chad::video::Clip) -> f32 {
    let res = clip.res as usize;
    let hw = res * res;
    let mean: Vec<f32> = (0..3 * hw).map(|j| model.pca.mean[(j % hw) * 3 + j / hw]).collect();
    (0..clip.len())
        .map(|i| chad::pixels::planar(clip.frame(i), res).iter().zip(&mean).map(|(a, b)| (a - b).abs()).sum::<f32>() / mean.len() as f32)
        .sum::<f32>()
        / clip.len() as f32
}

#[test]
fn a_non_finite_fit_loss_stops_with_a_clear_error_and_writes_nothing() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (clip, mut model) = manifold(dir.path())?;
    let out = dir.path().join("g.chad");
    let cfg = GanConfig { poison_step: Some(4) };
    let Err(err) = train_gan(&mut model, &clip, &cfg, &out, &mut |_| true) else { panic!("fitting must fail") };
    assert!(err.to_string().contains("not a number") || err.to_string().contains("NaN"), "{err}");
    assert!(!out.exists() && model.gan.is_none());
    Ok(())
}

/// A file written with the earlier, convolutional γ (its settings in the metadata, its weights
/// as `generator.*` tensors) is read without γ, and says so; fitting γ replaces it.
#[test]
fn a_model_with_the_earlier_generator_is_read_without_it() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (clip, mut model) = manifold(dir.path())?;
    let old = serde_json::json!({ "field_res": 8, "res": 32, "enc": [16, 32], "up": [16, 8], "field_scale": 2.0 });
    model.meta.gan = Some(chad::model::file::GanMeta {
        config: serde_json::from_value(old)?,
        training: serde_json::json!({ "step": 10, "finished": true }),
    });
    let weights = candle_core::Tensor::zeros((4, 2), candle_core::DType::F32, &candle_core::Device::Cpu)?;
    let path = dir.path().join("old.chad");
    model.save(&path, &std::collections::BTreeMap::from([("generator.enc0.weight".to_string(), weights)]))?;
    let (mut loaded, extra) = Model::load(&path)?;
    assert!(loaded.gan.is_none() && extra.is_empty());
    assert!(loaded.meta.gan.as_ref().is_some_and(chad::model::file::GanMeta::is_earlier));
    train_gan(&mut loaded, &clip, &GanConfig::default(), &path, &mut |_| true)?;
    let (again, _) = Model::load(&path)?;
    assert!(again.gan.is_some() && !again.meta.gan.as_ref().is_some_and(chad::model::file::GanMeta::is_earlier));
    Ok(())
}

#[test]
fn detail_transfer_limits_and_no_generator_error() -> anyhow::Result<()> {
    use chad::inbetween::{synthesize, Align, DetailParams, Method, Render, Span, StageTimes, Structure, SynthError};
    use chad::keys::Key;
    let dir = tempfile::tempdir()?;
    let (clip, mut model) = manifold(dir.path())?;
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    let (a, b) = (key(1), key(8));
    let ts = [0.3f32, 0.6];
    let codes = chad::inbetween::warp::line_codes(&a.code, &b.code, &ts);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let with = |method: Method, detail: DetailParams| Render { method, detail, clip: Some(&clip), ..Render::default() };
    let mut times = StageTimes::default();
    let err = synthesize(&model, &with(Method::Gan, DetailParams::default()), &span, &mut times).err();
    assert!(matches!(err, Some(SynthError::NoGenerator)), "{err:?}");
    train_gan(&mut model, &clip, &GanConfig::default(), &dir.path().join("g.chad"), &mut |_| true)?;
    let gan = synthesize(&model, &with(Method::Gan, DetailParams::default()), &span, &mut times)?;
    for align in [Align::Flow, Align::Manifold] {
        // λ → ∞: the blend returns the generated frame (clamped to [0, 1]).
        let params = DetailParams { lambda: f32::INFINITY, k: 3, align, structure: Structure::Gan, ..DetailParams::default() };
        let detail = synthesize(&model, &with(Method::Detail, params.clone()), &span, &mut times)?;
        for (d, g) in detail.iter().zip(&gan) {
            assert!(d.iter().zip(g).all(|(x, y)| (x - y.clamp(0.0, 1.0)).abs() < 1e-5));
        }
        // λ = 0: the result keeps the generated frame's mean but a real frame's detail, so it
        // differs from γ's frame.
        let params = DetailParams { lambda: 0.0, ..params };
        let detail = synthesize(&model, &with(Method::Detail, params.clone()), &span, &mut times)?;
        let diff: f32 = detail[0].iter().zip(&gan[0]).map(|(x, y)| (x - y).abs()).sum::<f32>() / gan[0].len() as f32;
        assert!(diff > 1e-3, "λ = 0 left the generated frame unchanged ({diff})");
    }
    assert!(synthesize(&model, &Render::new(Method::Detail), &span, &mut times).is_err());
    Ok(())
}

/// γ of many codes at once (the in-betweens' path: candidates' pictures decoded once per batch,
/// frames on all cores) draws each code's frame as γ of that code alone does, across a batch's
/// edge and with anchors left out.
#[test]
fn gan_of_many_codes_draws_each_as_gan_of_one() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (_clip, model) = manifold_with_gan(dir.path())?;
    let n = chad::model::gan::anchors::BATCH + 3;
    let (a, b) = (model.code(1).to_vec(), model.code(10).to_vec());
    let codes: Vec<f32> = (0..n)
        .flat_map(|i| {
            let t = i as f32 / (n - 1) as f32;
            a.iter().zip(&b).map(move |(p, q)| (1.0 - t) * p + t * q).collect::<Vec<f32>>()
        })
        .collect();
    let skip = [1usize, 10];
    let (frames, fields) = model.generate_without(&codes, &skip)?.expect("γ");
    assert_eq!((frames.len(), fields.len()), (n, n));
    let anchors = &model.gan.as_ref().expect("γ").anchors;
    let k = model.k();
    for (i, (frame, x)) in frames.iter().zip(&fields).enumerate() {
        let one = anchors.draw_without(&model, &codes[i * k..(i + 1) * k], x, |f| skip.contains(&f))?;
        let d = one.iter().zip(frame).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
        assert!(d < 1e-6, "frame {i} of many differs from γ of its code alone by {d}");
    }
    // Leaving the anchors out changes the frames (the skip reaches the batch's candidates).
    let (kept, _) = model.generate_without(&codes, &[])?.expect("γ");
    assert!(kept.iter().zip(&frames).any(|(p, q)| p.iter().zip(q).any(|(x, y)| (x - y).abs() > 1e-3)));
    Ok(())
}

/// Detail transfer onto γ's frames takes the keys' own detail at the keys, also for a key that
/// is no training frame (a key's nearest frames in Z need not include it): a key brightened off
/// every training frame is, at t = 0, both γ's structure and the chosen detail, so the blend's
/// source there is the key itself; the nearest training frame (its unbrightened self) is not.
#[test]
fn detail_onto_gan_takes_the_keys_own_detail_at_the_keys() -> anyhow::Result<()> {
    use chad::inbetween::{detail_parts, Align, DetailParams, Method, Render, Span, StageTimes, Structure};
    use chad::keys::Key;
    let dir = tempfile::tempdir()?;
    let (clip, model) = manifold_with_gan(dir.path())?;
    let res = clip.res as usize;
    let mut a = Key::from_clip(&clip, 2, model.code(2).to_vec());
    a.pixels.iter_mut().for_each(|p| *p = p.saturating_add(10));
    let b = Key::from_clip(&clip, 9, model.code(9).to_vec());
    let ts = [0.0f32, 0.5, 1.0];
    let codes = chad::inbetween::warp::line_codes(&a.code, &b.code, &ts);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let detail = DetailParams { k: 1, dissolve: 1, align: Align::Manifold, structure: Structure::Gan, ..DetailParams::default() };
    let how = Render { method: Method::Detail, detail, clip: Some(&clip), ..Render::default() };
    let parts = detail_parts(&model, &how, &span, &mut StageTimes::default())?;
    let brightened = chad::pixels::planar(&a.pixels, res);
    let frame = chad::pixels::planar(clip.frame(2), res);
    let far = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
    assert!(far(&brightened, &frame) > 0.03, "the key is its training frame: the test shows nothing");
    assert!(far(&parts[0].1, &brightened) < 1e-4, "γ's structure at t = 0 is not the key");
    assert!(far(&parts[0].0, &brightened) < 1e-4, "the detail at t = 0 is not the key's own: off by {}", far(&parts[0].0, &brightened));
    let last = chad::pixels::planar(clip.frame(9), res);
    assert!(far(&parts[2].0, &last) < 1e-4, "the detail at t = 1 is not the key's own");
    // k = 0 is the keys alone, on γ's structure as on the warp's.
    let keys_only = Render { detail: DetailParams { k: 0, ..how.detail.clone() }, ..how.clone() };
    let parts = detail_parts(&model, &keys_only, &span, &mut StageTimes::default())?;
    assert!(far(&parts[0].0, &brightened) < 1e-4 && far(&parts[2].0, &last) < 1e-4);
    Ok(())
}

#[test]
fn gans_in_betweens_meet_their_keys_and_carry_them_in() -> anyhow::Result<()> {
    use chad::inbetween::{gan, synthesize, Method, Render, Span, StageTimes};
    use chad::keys::Key;
    let dir = tempfile::tempdir()?;
    let (clip, model) = manifold_with_gan(dir.path())?;
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    let (a, b) = (key(2), key(9));
    let ts = [0.0f32, 0.5, 1.0];
    let codes = chad::inbetween::warp::line_codes(&a.code, &b.code, &ts);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let mut times = StageTimes::default();
    let frames = synthesize(&model, &Render::new(Method::Gan), &span, &mut times)?;
    // At t = 0 and t = 1 the in-between is its key: γ's picture of the key (drawn without the
    // keys' anchors) plus the key's difference from that picture, moved by a zero field.
    let res = clip.res as usize;
    for (frame, i) in [(&frames[0], 2), (&frames[2], 9)] {
        let want = chad::pixels::planar(clip.frame(i), res);
        let d = frame.iter().zip(&want).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(d < 1e-4, "the in-between at key {i} differs from it by {d}");
    }
    // Drawn without the keys' anchors, γ's picture of a key is not the key: the key's residual
    // is what makes the in-between at the key the key.
    let without = gan::generate_without(&model, &codes, &[2, 9], &mut times)?;
    let want = chad::pixels::planar(clip.frame(2), res);
    let d = without[0].iter().zip(&want).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    assert!(d > 1e-2, "γ without the keys' anchors already draws the key ({d}): the test shows nothing");
    // The middle frame, recomputed from the parts the module doc names: γ without the keys'
    // anchors, plus half of each key's residual moved by the field difference x(z) − x(key).
    let fr = model.meta.decoder.field_res;
    let field = |z: &[f32]| -> anyhow::Result<Vec<f32>> { Ok(model.low_fields(z)?.flatten_all()?.to_vec1()?) };
    let mut want = without[1].clone();
    for (i, key_code) in [(2, &a.code), (9, &b.code)] {
        let truth = chad::pixels::planar(clip.frame(i), res);
        let own = gan::generate_without(&model, std::slice::from_ref(key_code), &[2, 9], &mut times)?.remove(0);
        let residual: Vec<f32> = truth.iter().zip(&own).map(|(t, g)| t - g).collect();
        let diff: Vec<f32> = field(&codes[1])?.iter().zip(field(key_code)?).map(|(x, k)| x - k).collect();
        let low = candle_core::Tensor::from_vec(diff, (1, 2, fr, fr), &candle_core::Device::Cpu)?;
        let u: Vec<f32> = model.decoder.upsample(&low)?.flatten_all()?.to_vec1()?;
        let moved = chad::image_buf::warp_bspline_cpu(chad::image_buf::PlanarRef::new(&residual, 3, res, res), &u);
        want.iter_mut().zip(moved.iter()).for_each(|(w, m)| *w += 0.5 * m);
    }
    want.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    let d = want.iter().zip(&frames[1]).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    assert!(d < 1e-4, "the middle frame differs from γ without the keys' anchors plus half of each residual by {d}");
    // And the residuals matter there: the middle frame is not γ's frame without them.
    assert!(without[1].iter().zip(&frames[1]).any(|(x, y)| (x - y).abs() > 1e-3), "the keys' residuals added nothing");
    // Detail onto γ's structure takes the same frames as its structure.
    let structure = gan::between(&model, &span, &mut times)?;
    let d = structure.iter().flatten().zip(frames.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    assert!(structure.len() == frames.len() && d < 1e-6, "γ's structure differs from γ's in-betweens by {d}");
    Ok(())
}

/// γ at another size than the model's (here 48×80 for a 32² model): at its keys it is the keys
/// at that size, their own pixels there (detail the model's size cannot hold included), not the
/// model's scaled up; and where the keys at that size are the model's keys scaled up, its
/// in-betweens are the model's γ scaled up, up to sampling (moving and scaling commute). At the
/// model's size it is the model's γ exactly.
#[test]
fn gan_at_another_size_meets_its_keys_there_and_is_the_models_gan_scaled_up() -> anyhow::Result<()> {
    use chad::image_buf::resample::upsample;
    use chad::inbetween::{gan, synthesize, Method, Render, Span, StageTimes};
    use chad::keys::Key;
    let dir = tempfile::tempdir()?;
    let (clip, model) = manifold_with_gan(dir.path())?;
    let res = clip.res as usize;
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    let (mut a, b) = (key(2), key(9));
    // A bright patch on the blob that γ does not draw: key A's residual, which the field moves.
    for y in 9..17 {
        for x in 8..16 {
            let q = 3 * (y * res + x);
            a.pixels[q..q + 3].iter_mut().for_each(|p| *p = p.saturating_add(80));
        }
    }
    let ts = [0.0f32, 0.25, 0.5, 0.75, 1.0];
    let codes = chad::inbetween::warp::line_codes(&a.code, &b.code, &ts);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let mut times = StageTimes::default();
    let at_model = synthesize(&model, &Render::new(Method::Gan), &span, &mut times)?;
    let mad = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).sum::<f32>() / x.len() as f32;
    let most = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
    let (pa, pb) = (chad::pixels::planar(&a.pixels, res), chad::pixels::planar(&b.pixels, res));

    // At the model's size: the model's γ.
    let same = gan::KeyResiduals::at_size(&model, &span, (&pa, &pb), (res, res), &mut times)?.draw(&model, &codes, &ts, &mut times)?;
    let d = same.iter().flatten().zip(at_model.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    assert!(d < 1e-6, "at the model's size γ at a size differs from the model's γ by {d}");

    // The model's keys scaled up: the in-betweens are the model's scaled up.
    let size = (48, 80);
    let up = |x: &[f32]| upsample(x, (res, res), size);
    let (ua, ub) = (up(&pa), up(&pb));
    let sized = gan::KeyResiduals::at_size(&model, &span, (&ua, &ub), size, &mut times)?.draw(&model, &codes, &ts, &mut times)?;
    for (i, (s, m)) in sized.iter().zip(&at_model).enumerate() {
        assert_eq!(s.len(), 3 * size.0 * size.1);
        let d = mad(s, &up(m));
        assert!(d < 0.005, "in-between {i} at 48×80 differs from the model's scaled up by {d} on average");
    }
    let moving = mad(&at_model[2], &pa);
    assert!(moving > 0.02, "the middle in-between is key A ({moving}): the test shows nothing");

    // Keys with detail the model's size cannot hold (a one-pixel checker): at t = 0 and 1 the
    // in-betweens are those keys.
    let checker = |x: &[f32]| -> Vec<f32> {
        x.iter().enumerate().map(|(q, v)| (v + if (q % size.1 + q / size.1) % 2 == 0 { 0.05 } else { -0.05 }).clamp(0.0, 1.0)).collect()
    };
    let (ca, cb) = (checker(&ua), checker(&ub));
    let fine = gan::KeyResiduals::at_size(&model, &span, (&ca, &cb), size, &mut times)?.draw(&model, &codes, &ts, &mut times)?;
    assert!(most(&fine[0], &ca) < 1e-4 && most(&fine[4], &cb) < 1e-4, "γ at a size is not its keys there at t = 0 and 1");
    assert!(most(&fine[0], &ua) > 0.04, "the checker did not reach the key: the test shows nothing");
    Ok(())
}

/// Detail transfer onto γ's frames at another size than the model's: at the model's size it is
/// the model's detail onto γ; at 48×80 its first frame (t = 0) is key A there, its own pixels
/// (detail the model's size cannot hold included), as structure and as detail (the path's choice
/// switching at once, so that t = 0 carries key A alone). λ's travel comes with each frame at
/// either size: at the model's the model's own, at 48×80 that of the blend there, which holds
/// the checker the model's size cannot.
#[test]
fn detail_onto_gan_at_a_size_is_the_models_at_its_size_and_meets_its_keys_there() -> anyhow::Result<()> {
    use chad::image_buf::resample::upsample;
    use chad::inbetween::{synthesize, Align, DetailAtSize, DetailParams, Method, Render, Span, StageTimes, Structure};
    use chad::keys::Key;
    let dir = tempfile::tempdir()?;
    let (clip, model) = manifold_with_gan(dir.path())?;
    let res = clip.res as usize;
    let key = |i: usize| Key::from_clip(&clip, i, model.code(i).to_vec());
    let (a, b) = (key(2), key(9));
    let ts = [0.0f32, 0.3, 0.6, 0.9];
    let codes = chad::inbetween::warp::line_codes(&a.code, &b.code, &ts);
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let detail = DetailParams { k: 2, dissolve: 1, align: Align::Manifold, structure: Structure::Gan, ..DetailParams::default() };
    let how = Render { method: Method::Detail, detail, clip: Some(&clip), ..Render::default() };
    let at_model = synthesize(&model, &how, &span, &mut StageTimes::default())?;
    let most = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
    let drawn_by = |how: &Render, size: (usize, usize), keys: (&Key, &Key), frame: &dyn Fn(usize) -> Option<chad::image_buf::Planar>| {
        let (mut out, mut travels) = (Vec::new(), Vec::new());
        DetailAtSize::choose(&model, how, &span)?.draw(keys, size, frame, &mut |f| {
            travels.push(f.travel.unwrap_or(f32::NAN));
            out.push(f.pixels.into_vec());
            true
        })?;
        anyhow::Ok((out, travels))
    };
    let drawn = |size, keys, frame: &dyn Fn(usize) -> Option<chad::image_buf::Planar>| drawn_by(&how, size, keys, frame);
    let frame = |j: usize| Some(chad::pixels::planar_image(clip.frame(j), res));
    let (same, same_travel) = drawn((res, res), (&a, &b), &frame)?;
    assert_eq!(same.len(), ts.len());
    let mut model_travel = Vec::new();
    chad::inbetween::draw_each(Some(&model), res, &how, &span, &mut StageTimes::default(), &mut |f| {
        model_travel.push(f.travel.unwrap_or(f32::NAN));
        true
    })?;
    for (s, m) in same_travel.iter().zip(&model_travel) {
        assert!((s - m).abs() < 1e-4, "λ's travel at the model's size {s} against the model's own {m}");
    }
    for (i, (s, m)) in same.iter().zip(&at_model).enumerate() {
        assert!(most(s, m) < 1e-3, "in-between {i} at the model's size differs from the model's detail onto γ by {}", most(s, m));
    }
    // At 48×80, keys with a one-pixel checker the model's size cannot hold.
    let size = (48, 80);
    let big = |k: &Key| -> Key {
        let up = upsample(&chad::pixels::planar(&k.pixels, res), (res, res), size);
        let hw = size.0 * size.1;
        let pixels = (0..hw)
            .flat_map(|q| {
                let d = if (q % size.1 + q / size.1) % 2 == 0 { 0.05 } else { -0.05 };
                (0..3).map(move |c| c * hw + q).map(move |i| (i, d))
            })
            .map(|(i, d)| ((up[i] + d).clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        Key::new(pixels, k.code.clone())
    };
    let (fa, fb) = (big(&a), big(&b));
    let frame = |j: usize| {
        Some(chad::image_buf::Planar::new(upsample(&chad::pixels::planar(clip.frame(j), res), (res, res), size), 3, size.0, size.1))
    };
    let (sized, sized_travel) = drawn(size, (&fa, &fb), &frame)?;
    assert_eq!(sized.len(), ts.len());
    // Each frame's travel is the mean change between it drawn there at λ = 0 and at λ = 10⁹.
    let at = |lambda: f32| Render { detail: DetailParams { lambda, ..how.detail.clone() }, ..how.clone() };
    let (low, high) = (drawn_by(&at(0.0), size, (&fa, &fb), &frame)?.0, drawn_by(&at(1e9), size, (&fa, &fb), &frame)?.0);
    for (i, ((l, h), t)) in low.iter().zip(&high).zip(&sized_travel).enumerate() {
        let want = l.iter().zip(h).map(|(p, q)| f64::from((p - q).abs())).sum::<f64>() / l.len() as f64;
        assert!((f64::from(*t) - want).abs() < 1e-3 * want.max(1e-3), "in-between {i} at 48×80: travel {t} against the ends' {want}");
    }
    assert!(sized_travel[1..].iter().any(|&t| t > 1e-3), "λ moves nothing at 48×80 ({sized_travel:?}): the test shows nothing");
    let want = chad::pixels::planar_sized(&fa.pixels, size);
    assert!(sized.iter().all(|f| f.len() == 3 * size.0 * size.1));
    assert!(most(&sized[0], &want) < 2e-3, "at t = 0 detail onto γ at 48×80 is not key A there: {}", most(&sized[0], &want));
    Ok(())
}
