//! The generator γ: a few steps on a tiny clip lower the reconstruction loss; it is saved in
//! the model file and reloads identically; training resumes exactly; a non-finite loss stops.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use chad::model::gan::train::{train_gan, GanConfig};
use chad::model::train::{checkpoint_path, train, TrainConfig};
use chad::model::{Model, ModelError};

fn manifold(dir: &std::path::Path) -> anyhow::Result<(chad::video::Clip, Model)> {
    let clip = common::moving_blob_clip(32, 12, (10.0, 12.0), (1.0, 0.5));
    let cfg = TrainConfig { z_dim: 8, batch: 12, start_frames: 12, final_epochs: 5, field_res: 8, ..TrainConfig::default() };
    let model = train(&clip, "synthetic", &cfg, &dir.join("m.chad"), false, &mut |_| true)?;
    Ok((clip, model))
}

/// Mean L1 of γ(x(zᵢ)) against fᵢ over the clip.
fn recon_l1(model: &Model, clip: &chad::video::Clip) -> anyhow::Result<f32> {
    let out: Vec<f32> = model.generate(&model.codes)?.expect("generator").flatten_all()?.to_vec1()?;
    let res = clip.res as usize;
    let mut sum = 0.0f32;
    for i in 0..clip.len() {
        let f = chad::pixels::planar(clip.frame(i), res);
        let g = &out[i * 3 * res * res..(i + 1) * 3 * res * res];
        sum += f.iter().zip(g).map(|(a, b)| (a - b).abs()).sum::<f32>() / f.len() as f32;
    }
    Ok(sum / clip.len() as f32)
}

fn tiny_gan(seed: u64) -> GanConfig {
    GanConfig { seed, epochs: 40, batch: 6, lr_generator: 3e-3, checkpoint_every: 7, ..GanConfig::default() }
}

#[test]
fn generator_learns_saves_and_resumes() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (clip, mut model) = manifold(dir.path())?;
    let out = dir.path().join("g.chad");
    // Interrupt after 9 steps and measure the untrained-ish generator, then resume.
    let first = train_gan(&mut model, &clip, &tiny_gan(4), &out, false, &mut |p| p.step < 9);
    assert!(matches!(first, Err(ModelError::Cancelled)));
    let mut resumed = Model::load(&dir.path().join("m.chad"))?.0;
    let mut losses = Vec::new();
    train_gan(&mut resumed, &clip, &tiny_gan(4), &out, true, &mut |p| {
        losses.push(p.g_l1);
        true
    })?;
    assert!(!checkpoint_path(&out).exists());

    let mut fresh = Model::load(&dir.path().join("m.chad"))?.0;
    let mut untrained_cfg = tiny_gan(4);
    untrained_cfg.epochs = 0;
    train_gan(&mut fresh, &clip, &untrained_cfg, &dir.path().join("u.chad"), false, &mut |_| true)?;
    let before = recon_l1(&fresh, &clip)?;
    let after = recon_l1(&resumed, &clip)?;
    assert!(after < 0.6 * before, "reconstruction L1 {before} -> {after}");

    // An uninterrupted run gives the same generator as the interrupted + resumed one.
    let mut straight = Model::load(&dir.path().join("m.chad"))?.0;
    train_gan(&mut straight, &clip, &tiny_gan(4), &dir.path().join("s.chad"), false, &mut |_| true)?;
    let a: Vec<f32> = straight.generate(&straight.codes)?.expect("γ").flatten_all()?.to_vec1()?;
    let b: Vec<f32> = resumed.generate(&resumed.codes)?.expect("γ").flatten_all()?.to_vec1()?;
    assert_eq!(a, b, "resumed GAN training differs from an uninterrupted run");

    // The file holds γ and reloads to the same output.
    let (loaded, extra) = Model::load(&out)?;
    assert!(extra.is_empty(), "finished model keeps training state: {:?}", extra.keys().collect::<Vec<_>>());
    let c: Vec<f32> = loaded.generate(&loaded.codes)?.expect("γ").flatten_all()?.to_vec1()?;
    assert_eq!(b, c);
    Ok(())
}

#[test]
fn non_finite_gan_loss_stops_with_checkpoint() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let (clip, mut model) = manifold(dir.path())?;
    let out = dir.path().join("g.chad");
    let cfg = GanConfig { poison_step: Some(8), ..tiny_gan(1) };
    let Err(err) = train_gan(&mut model, &clip, &cfg, &out, false, &mut |_| true) else { panic!("training must fail") };
    assert!(matches!(err, ModelError::NonFinite { step: 8, .. }), "{err}");
    assert!(!out.exists());
    let (ckpt, extra) = Model::load(&checkpoint_path(&out))?;
    assert!(ckpt.gan.is_some() && extra.keys().any(|k| k.starts_with("discriminator.")));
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
    let codes: Vec<Vec<f32>> = ts.iter().map(|&t| a.code.iter().zip(&b.code).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect();
    let span = Span { a: &a, b: &b, codes: &codes, ts: &ts };
    let with = |method: Method, detail: DetailParams| Render { method, detail, clip: Some(&clip), ..Render::default() };
    let mut times = StageTimes::default();
    let err = synthesize(&model, &with(Method::Gan, DetailParams::default()), &span, &mut times).err();
    assert!(matches!(err, Some(SynthError::NoGenerator)), "{err:?}");
    train_gan(&mut model, &clip, &GanConfig { epochs: 2, ..tiny_gan(2) }, &dir.path().join("g.chad"), false, &mut |_| true)?;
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
