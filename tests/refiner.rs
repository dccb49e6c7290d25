//! The in-between refiner ρ (`chad::model::refiner`, trained by `chad::inbetween::refine`) on
//! the editor fixture (a blob moving (4, 3) px a frame, a tiny manifold): training runs end to
//! end from the clip, the warp with ρ off is unchanged, the model file keeps ρ (the same frames
//! after a reload), and a clip with no usable triples is refused by name. That training can
//! learn at all is a unit test of the fitting loop (`inbetween::refine`, a closed-form case).

#![allow(clippy::expect_used, reason = "test helpers: a failed expect is the test failing")]

mod common;

use chad::inbetween::refine::{train_refiner, RefinerTraining};
use chad::inbetween::warp::{along_with, WarpOptions};
use chad::inbetween::Span;
use chad::keys::Key;
use chad::model::Model;
use chad::pixels::planar;
use chad::synth::flow::FlowParams;

fn mean_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
}

fn small() -> RefinerTraining {
    RefinerTraining {
        samples: 24,
        patches_per_sample: 8,
        batch: 8,
        steps: 150,
        lr: 2e-3,
        min_gap: 2,
        max_gap: 6,
        ..RefinerTraining::default()
    }
}

/// Mean L1 to the true frames of the in-betweens m of the keys (m − 2, m + 2), m = 2..8.
fn error(model: &Model, clip: &chad::video::Clip, opts: &WarpOptions) -> f32 {
    let flow = FlowParams::default();
    let mut sum = 0.0;
    for m in 2..8 {
        let key = |i: usize| Key::from_clip(clip, i, model.code(i).to_vec());
        let (a, b) = (key(m - 2), key(m + 2));
        let code: Vec<f32> = a.code.iter().zip(&b.code).map(|(p, q)| 0.5 * (p + q)).collect();
        let frames = along_with(model, &Span { a: &a, b: &b, codes: &[code], ts: &[0.5] }, &chad::gpu::Backend::Cpu, opts, &flow)
            .expect("in-between");
        sum += mean_abs(&frames[0], &planar(clip.frame(m), 128));
    }
    sum / 6.0
}

#[test]
fn training_runs_from_the_clip_and_the_file_keeps_the_refiner() {
    let (frames, model_path) = common::editor_fixture();
    let (mut model, _) = Model::load(model_path).expect("model");
    assert!(model.refiner.is_none(), "the fixture has no refiner");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let opts = WarpOptions::default();
    let before = error(&model, &clip, &opts);
    let mut last = (0, f32::NAN);
    let (meta, part) = train_refiner(&model, &clip, &small(), &opts, &FlowParams::default(), &mut |step, _, loss| {
        last = (step, loss);
        true
    })
    .expect("refiner");
    assert_eq!(last.0, 150, "progress reaches the last step");
    assert!(meta.training["patches"] == 24 * 8, "{}", meta.training);
    model.attach_refiner(meta, part);
    let after = error(&model, &clip, &opts);
    let off = error(&model, &clip, &WarpOptions { refiner: false, ..opts });
    eprintln!("in-between L1: blend {before:.5}, refined {after:.5}");
    assert_eq!(off, before, "with the refiner off the warp is unchanged");
    assert!(after.is_finite() && after != before, "ρ was not applied: {before} -> {after}");
    let dir = tempfile::tempdir().expect("tempdir");
    let saved = dir.path().join("with-refiner.chad");
    model.save(&saved, &Default::default()).expect("save");
    let (loaded, _) = Model::load(&saved).expect("load");
    assert!(loaded.refiner.is_some() && loaded.meta.refiner == model.meta.refiner);
    assert_eq!(error(&loaded, &clip, &opts), after, "a reloaded model refines the same");
    // ρ blends at the model's size only: drawing at another size is refused by the rule the
    // preview and the export share, rather than drawn without it (a picture that changes).
    let plan = chad::path::SegmentPlan {
        kind: chad::path::PathKind::Linear,
        reason: chad::path::Reason::Chosen,
        codes: Vec::new(),
        weights: vec![0.5],
        nodes: Vec::new(),
        hops: Vec::new(),
    };
    let warp = (chad::inbetween::Method::Warp, chad::inbetween::Structure::Warp);
    let why = chad::path::sized::unsized_reason(warp, &opts, &plan, true, Some(&loaded));
    assert_eq!(why, Some(chad::path::sized::Unsized::Refiner));
    let said = why.map(|w| w.to_string()).unwrap_or_default();
    assert!(said.contains("refiner ρ") && said.contains("model's size"), "{said}");
    assert_eq!(chad::path::sized::unsized_reason(warp, &WarpOptions { refiner: false, ..opts }, &plan, true, Some(&loaded)), None);
    assert_eq!(chad::path::sized::unsized_reason(warp, &opts, &plan, true, Some(&Model::load(model_path).expect("model").0)), None);
}

#[test]
fn a_clip_without_usable_triples_is_refused() {
    let (frames, model_path) = common::editor_fixture();
    let (model, _) = Model::load(model_path).expect("model");
    let clip = chad::video::load_clip(frames, &chad::video::Preprocess::default(), true, &mut |_, _| true).expect("clip");
    let cfg = RefinerTraining { min_gap: 12, max_gap: 20, ..small() };
    let err =
        train_refiner(&model, &clip, &cfg, &WarpOptions::default(), &FlowParams::default(), &mut |_, _, _| true).err().expect("refused");
    assert!(err.to_string().contains("only 0 training patches"), "{err}");
}
