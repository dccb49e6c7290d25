//! The pose solver against independent references: the field at the handles against the full
//! upsampled field sampled by hand, the reported residuals against the field of the solved code,
//! a drag that reproduces a training frame's motion, pins, determinism and every refusal.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use std::sync::OnceLock;

use chad::model::train::{train, TrainConfig};
use chad::model::Model;
use chad::pose::solve::{check_handles, sampling_matrix};
use chad::pose::{posed_frame, Handle, PoseError, Poser, SolveParams};

const RES: usize = 32;

/// A tiny model of a blob moving right and down by (1, 0.5) px per frame from (10, 10).
fn model() -> &'static Model {
    static M: OnceLock<(tempfile::TempDir, Model)> = OnceLock::new();
    &M.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let clip = common::moving_blob_clip(RES, 12, (10.0, 10.0), (1.0, 0.5));
        let cfg = TrainConfig { z_dim: 6, batch: 8, start_frames: 12, final_epochs: 40, field_res: 8, seed: 3, ..TrainConfig::default() };
        let m = train(&clip, "synthetic", &cfg, &dir.path().join("m.chad"), false, &mut |_| true).expect("train");
        (dir, m)
    })
    .1
}

/// The full-resolution field of `code` sampled bilinearly at `p` (the warp's clamping).
fn field_at(model: &Model, code: &[f32], p: [f32; 2]) -> [f32; 2] {
    let f: Vec<f32> = model.fields(code).expect("fields").flatten_all().expect("flat").to_vec1().expect("vec");
    let hw = RES * RES;
    let (x0, y0) = (p[0].floor().min((RES - 2) as f32), p[1].floor().min((RES - 2) as f32));
    let (wx, wy) = (p[0] - x0, p[1] - y0);
    let at = |c: usize, y: f32, x: f32| f[c * hw + y as usize * RES + x as usize];
    let s = |c| {
        (1.0 - wy) * ((1.0 - wx) * at(c, y0, x0) + wx * at(c, y0, x0 + 1.0))
            + wy * ((1.0 - wx) * at(c, y0 + 1.0, x0) + wx * at(c, y0 + 1.0, x0 + 1.0))
    };
    [s(0), s(1)]
}

#[test]
fn the_sampling_matrix_equals_the_upsampled_field_sampled_at_the_handles() -> anyhow::Result<()> {
    let m = model();
    let fr = m.meta.decoder.field_res;
    let handles = [Handle::drag([3.0, 4.0], [7.25, 19.5]), Handle::drag([0.0, 0.0], [0.0, 0.0]), Handle::drag([1.0, 1.0], [31.0, 30.6])];
    let s = sampling_matrix(&handles, RES, fr);
    let code = m.code(5);
    let low: Vec<f32> = m.low_fields(code)?.flatten_all()?.to_vec1()?;
    for (k, h) in handles.iter().enumerate() {
        let want = field_at(m, code, h.to);
        for c in 0..2 {
            let got: f32 = (0..fr * fr).map(|i| low[c * fr * fr + i] * s[i * handles.len() + k]).sum();
            assert!((got - want[c]).abs() < 1e-4, "handle {k} channel {c}: {got} vs {want:?}");
        }
    }
    Ok(())
}

#[test]
fn a_drag_along_the_clip_s_motion_reaches_its_target_and_the_next_frames_picture() -> anyhow::Result<()> {
    let m = model();
    let poser = Poser::new(m)?;
    // Frame 3's blob centre (13, 11.5) is to move to frame 8's (18, 14).
    let h = Handle::drag([13.0, 11.5], [18.0, 14.0]);
    let params = SolveParams { prior_weight: 0.1, ..SolveParams::default() };
    let sol = poser.solve(m.code(3), &[h], &params)?;
    assert!((sol.before[0] - h.length()).abs() < 1e-5);
    // The reported residual is the field of the solved code at the handle (independently sampled).
    let (u, r) = (field_at(m, &sol.code, h.to), field_at(m, m.code(3), h.to));
    let want = (h.to[0] + u[0] - r[0] - h.from[0]).hypot(h.to[1] + u[1] - r[1] - h.from[1]);
    assert!((sol.after[0] - want).abs() < 1e-3, "{} vs {want}", sol.after[0]);
    assert!(sol.mean_after() < 0.35 * sol.mean_before(), "{} → {}", sol.mean_before(), sol.mean_after());
    // The posed frame looks more like frame 8 than frame 3 does.
    let frame = |i: usize| common::blob_frame(RES, 10.0 + i as f64, 10.0 + 0.5 * i as f64);
    let posed = posed_frame(m, &frame(3), m.code(3), &sol.code)?;
    let psnr = |a: &[u8], b: &[u8]| {
        let f = |v: &[u8]| v.iter().map(|&x| f32::from(x) / 255.0).collect::<Vec<f32>>();
        chad::synth::metrics::psnr(&f(a), &f(b))
    };
    assert!(psnr(&posed, &frame(8)) > psnr(&frame(3), &frame(8)) + 2.0, "{} vs {}", psnr(&posed, &frame(8)), psnr(&frame(3), &frame(8)));
    // Deterministic.
    assert_eq!(poser.solve(m.code(3), &[h], &params)?, sol);
    Ok(())
}

#[test]
fn a_pin_holds_its_point_and_the_prior_keeps_the_code_near_the_data() -> anyhow::Result<()> {
    let m = model();
    let poser = Poser::new(m)?;
    let drag = Handle::drag([13.0, 11.5], [17.0, 13.5]);
    let pin = Handle { from: [28.0, 3.0], to: [5.0, 5.0], pinned: true };
    let free = SolveParams { prior_weight: 0.0, ..SolveParams::default() };
    // Without the pin the drag moves that point too (this clip's motion is one blob's) …
    let unpinned = poser.solve(m.code(3), &[drag], &free)?;
    let (u, r) = (field_at(m, &unpinned.code, pin.from), field_at(m, m.code(3), pin.from));
    let moved = (u[0] - r[0]).hypot(u[1] - r[1]);
    // … with it the point stays (much) closer to where it was; its stale `to` is ignored.
    let pinned = poser.solve(m.code(3), &[drag, pin], &free)?;
    assert!(pinned.after[1] < 0.7 * moved, "pinned point moved {} px, {moved} px unpinned", pinned.after[1]);
    assert!(pinned.after[0] > unpinned.after[0] - 1e-4, "the pin costs the drag some accuracy");
    // A strong prior keeps the code nearer the training codes (here it also helps the solve:
    // without it the code wanders where the decoder has never been).
    let tight = poser.solve(m.code(3), &[drag], &SolveParams { prior_weight: 100.0, ..SolveParams::default() })?;
    let free = unpinned;
    assert!(tight.prior < free.prior, "prior {} vs {}", tight.prior, free.prior);
    // No handles: the reference itself.
    assert_eq!(poser.solve(m.code(3), &[], &SolveParams::default())?.code, m.code(3));
    Ok(())
}

#[test]
fn bad_handles_and_unsettled_solves_are_refused_with_what_is_wrong() -> anyhow::Result<()> {
    let m = model();
    let poser = Poser::new(m)?;
    let err = |h: &[Handle]| check_handles(h, RES).expect_err("refused").to_string();
    assert!(err(&[Handle::drag([3.0, 3.0], [32.0, 3.0])]).contains("outside the frame"));
    assert!(err(&[Handle::drag([-1.0, 3.0], [3.0, 3.0])]).contains("outside the frame"));
    assert!(err(&[Handle::drag([f32::NAN, 3.0], [3.0, 3.0])]).contains("outside the frame"));
    assert!(err(&[Handle::drag([3.0, 3.0], [3.0, 3.0])]).contains("zero length"));
    assert!(err(&vec![Handle::pin([1.0, 1.0]); 33]).contains("at most 32"));
    assert!(check_handles(&vec![Handle::pin([1.0, 1.0]); 32], RES).is_ok());
    let h = [Handle::drag([13.0, 11.5], [20.0, 14.0])];
    assert!(matches!(poser.solve(&m.code(3)[..5], &h, &SolveParams::default()), Err(PoseError::CodeLength { found: 5, expected: 6 })));
    let short = SolveParams { max_steps: 3, ..SolveParams::default() };
    let e = poser.solve(m.code(3), &h, &short).expect_err("three steps do not settle");
    assert!(matches!(e, PoseError::NotConverged { steps: 3, .. }), "{e}");
    assert!(e.to_string().contains("did not settle"));
    Ok(())
}
