//! Shared helpers for the integration tests: tiny synthetic clips with a known motion.

#![allow(clippy::expect_used, reason = "test fixtures: a failed expect is the test failing, with its message")]
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

use chad::video::Clip;

/// A smooth textured blob centred at `(cx, cy)` on a grey background, `res × res` RGB u8.
pub fn blob_frame(res: usize, cx: f64, cy: f64) -> Vec<u8> {
    let mut out = Vec::with_capacity(res * res * 3);
    for y in 0..res {
        for x in 0..res {
            let (dx, dy) = (x as f64 - cx, y as f64 - cy);
            let env = (-(dx * dx + dy * dy) / (2.0 * 4.5f64.powi(2))).exp();
            for c in 0..3 {
                let tex = 0.5 + 0.5 * (0.9 * dx + 0.6 * dy + c as f64).sin() * (0.7 * dy - 0.4 * dx).cos();
                let v = 0.35 + env * (tex * 0.6);
                out.push((v * 255.0).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

/// A clip of `n` frames of the blob moving by `(dx, dy)` pixels per frame from `(x0, y0)`.
pub fn moving_blob_clip(res: usize, n: usize, start: (f64, f64), step: (f64, f64)) -> Clip {
    let mut pixels = Vec::new();
    for i in 0..n {
        pixels.extend(blob_frame(res, start.0 + step.0 * i as f64, start.1 + step.1 * i as f64));
    }
    Clip::in_memory(res as u32, pixels, "synthetic")
}

/// Runs the `chad` binary.
pub fn chad(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_chad")).args(args).output().expect("run chad")
}

/// `chad train` with the tiny settings the CLI tests share (batch 8, 2 final epochs, an 8²
/// field; with `gan`, `--gan` (γ fitted), else the default: no generator).
pub fn train_tiny(frames: &Path, model: &Path, z: u32, start_frames: u32, gan: bool) -> std::process::Output {
    let (z, start) = (z.to_string(), start_frames.to_string());
    let mut args = vec!["train", "--video", frames.to_str().unwrap_or_default(), "--out", model.to_str().unwrap_or_default()];
    args.extend(["--z", &z, "--batch", "8", "--start-frames", &start, "--final-epochs", "2", "--field-res", "8"]);
    if gan {
        args.push("--gan");
    }
    args.push("--quiet");
    chad(&args)
}

/// The sorted file names in `dir` (empty when it does not exist).
pub fn pngs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// Writes `n` frames of the moving blob (`res²`, starting at `start`, moving `step` pixels per
/// frame) as `f_001.png`… into a new folder `parent/frames`, and returns it.
pub fn blob_folder(parent: &Path, res: usize, n: u32, start: (f64, f64), step: (f64, f64)) -> anyhow::Result<std::path::PathBuf> {
    let frames = parent.join("frames");
    std::fs::create_dir(&frames)?;
    for i in 0..n {
        let px = blob_frame(res, start.0 + step.0 * f64::from(i), start.1 + step.1 * f64::from(i));
        image::RgbImage::from_raw(res as u32, res as u32, px).expect("image").save(frames.join(format!("f_{:03}.png", i + 1)))?;
    }
    Ok(frames)
}

/// A 128² blob clip (PNG folder) and a tiny model with a generator trained on it, built once
/// per test binary.
pub fn editor_fixture() -> &'static (std::path::PathBuf, std::path::PathBuf) {
    static FIXTURE: std::sync::OnceLock<(std::path::PathBuf, std::path::PathBuf)> = std::sync::OnceLock::new();
    FIXTURE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("chad-editor-fixture-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("editor fixture");
        let frames = blob_folder(&dir, 128, 10, (40.0, 50.0), (4.0, 3.0)).expect("editor fixture");
        let out = dir.join("blob.model.chad");
        let (clip, mut model) = tiny_model(&frames, &out, 6, 3);
        assert_eq!(clip.len(), 10);
        let gan = chad::model::gan::train::GanConfig::default();
        chad::model::gan::train::train_gan(&mut model, &clip, &gan, &out, &mut |_| true).expect("editor fixture");
        (frames, out)
    })
}

/// A tiny model of the clip at `source` (10 frames, |Z| = `z_dim`, `final_epochs` epochs),
/// written to `out`, and the clip it was trained on.
fn tiny_model(source: &Path, out: &Path, z_dim: usize, final_epochs: usize) -> (Clip, chad::model::Model) {
    let pre = chad::video::Preprocess::default();
    let clip = chad::video::load_clip(source, &pre, true, &mut |_, _| true).expect("fixture clip");
    let cfg = chad::model::train::TrainConfig {
        z_dim,
        batch: 10,
        start_frames: 10,
        final_epochs,
        field_res: 8,
        seed: 3,
        ..chad::model::train::TrainConfig::default()
    };
    let stored = chad::model::pipeline::stored_source_path(source, out);
    let model = chad::model::train::train(&clip, &stored, &cfg, out, false, &mut |_| true).expect("fixture model");
    (clip, model)
}

/// Two takes of the blob, 5 frames each (PNG folders `a/frames` and `b/frames`, the second
/// moving another way), the takes file listing them (`actor.takes`) and a tiny model trained
/// on it (no generator), built once per test binary: (takes file, model).
pub fn takes_fixture() -> &'static (std::path::PathBuf, std::path::PathBuf) {
    static FIXTURE: std::sync::OnceLock<(std::path::PathBuf, std::path::PathBuf)> = std::sync::OnceLock::new();
    FIXTURE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("chad-takes-fixture-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut takes = Vec::new();
        for (name, start, step) in [("a", (40.0, 50.0), (4.0, 3.0)), ("b", (80.0, 70.0), (-4.0, -3.0))] {
            std::fs::create_dir_all(dir.join(name)).expect("takes fixture");
            takes.push(blob_folder(&dir.join(name), 128, 5, start, step).expect("takes fixture"));
        }
        let list = dir.join("actor.takes");
        chad::video::write_takes(&list, &takes).expect("takes fixture");
        let out = dir.join("actor.model.chad");
        let (clip, _) = tiny_model(&list, &out, 4, 2);
        assert_eq!((clip.len(), clip.segment_ranges().len()), (10, 2));
        (list, out)
    })
}

/// Copies the model file `from` to `to` without its checksum, as files were written before
/// checksums existed (the same metadata and tensors).
pub fn copy_without_checksum(from: &Path, to: &Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(from)?;
    let st = safetensors::SafeTensors::deserialize(&bytes)?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)?;
    let meta = header.metadata().as_ref().and_then(|m| m.get("chad")).cloned().expect("CHAD metadata");
    let tensors: std::collections::BTreeMap<String, safetensors::tensor::TensorView<'_>> = st.tensors().into_iter().collect();
    let out = safetensors::tensor::serialize(tensors, Some(std::collections::HashMap::from([("chad".to_string(), meta)])))?;
    std::fs::write(to, out)?;
    Ok(())
}

/// The GPU tests' shared context, or `None` (after printing why) when there is no adapter
/// outside CI; with `CI=true` a missing adapter fails the test.
pub fn gpu_ctx() -> Option<&'static chad::gpu::GpuContext> {
    static CTX: std::sync::OnceLock<Option<chad::gpu::GpuContext>> = std::sync::OnceLock::new();
    CTX.get_or_init(|| match chad::gpu::GpuContext::headless() {
        Ok(ctx) => {
            eprintln!("gpu tests on: {}", ctx.info());
            Some(ctx)
        }
        Err(e) => {
            assert!(!std::env::var("CI").is_ok_and(|v| v == "true"), "CI=true but no GPU adapter: {e}");
            eprintln!("skipping: no GPU adapter ({e})");
            None
        }
    })
    .as_ref()
}

/// `n` values uniform in `lo..hi`.
pub fn uniform(rng: &mut chad::rng::SplitMix64, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| lo + (hi - lo) * rng.uniform() as f32).collect()
}

/// The largest absolute difference of two equally long slices.
pub fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}
