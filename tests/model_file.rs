//! The model file: round trip, and clear refusals of other versions, other architectures and
//! files that are not models.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use std::collections::{BTreeMap, HashMap};

use chad::model::train::{train, TrainConfig};
use chad::model::{Model, ModelError};

fn tiny_model(path: &std::path::Path) -> anyhow::Result<Model> {
    let clip = common::moving_blob_clip(32, 10, (10.0, 10.0), (1.0, 0.5));
    let cfg = TrainConfig { z_dim: 6, batch: 8, start_frames: 10, final_epochs: 3, field_res: 8, ..TrainConfig::default() };
    Ok(train(&clip, "synthetic", &cfg, path, false, &mut |_| true)?)
}

/// Rewrites a model file with its metadata JSON transformed by `edit`.
fn rewrite_meta(path: &std::path::Path, edit: impl Fn(&mut serde_json::Value)) -> anyhow::Result<()> {
    let bytes = std::fs::read(path)?;
    let st = safetensors::SafeTensors::deserialize(&bytes)?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)?;
    let mut meta: serde_json::Value = serde_json::from_str(&header.metadata().as_ref().expect("metadata")["chad"])?;
    edit(&mut meta);
    let tensors: BTreeMap<String, safetensors::tensor::TensorView<'_>> = st.tensors().into_iter().collect();
    let out = safetensors::tensor::serialize(tensors, Some(HashMap::from([("chad".to_string(), meta.to_string())])))?;
    std::fs::write(path, out)?;
    Ok(())
}

#[test]
fn round_trip_keeps_everything() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("m.chad");
    let model = tiny_model(&path)?;
    let (loaded, extra) = Model::load(&path)?;
    assert!(extra.is_empty());
    // Training records hold f32 losses that JSON turns into f64; compare them as f32.
    let (mut a, mut b) = (loaded.meta.clone(), model.meta.clone());
    let losses = |m: &chad::model::ModelMeta| -> Vec<f32> {
        m.training["losses"]
            .as_array()
            .map(|l| l.iter().filter_map(serde_json::Value::as_f64).map(|v| v as f32).collect())
            .unwrap_or_default()
    };
    assert_eq!(losses(&a), losses(&b));
    assert!(!losses(&a).is_empty());
    a.training = serde_json::Value::Null;
    b.training = serde_json::Value::Null;
    assert_eq!(a, b);
    assert_eq!(loaded.codes, model.codes);
    assert_eq!(loaded.pca.mean, model.pca.mean);
    // Reading only the header gives the same metadata.
    assert_eq!(chad::model::ModelMeta::read(&path)?, loaded.meta);
    // The basis is stored as f16.
    for (a, b) in loaded.pca.basis.iter().zip(&model.pca.basis) {
        assert!((a - b).abs() <= b.abs() * 1e-3 + 1e-6);
    }
    let fa: Vec<f32> = model.fields(&model.codes)?.flatten_all()?.to_vec1()?;
    let fb: Vec<f32> = loaded.fields(&loaded.codes)?.flatten_all()?.to_vec1()?;
    assert_eq!(fa, fb);
    Ok(())
}

#[test]
fn other_version_architecture_and_garbage_are_refused() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("m.chad");
    tiny_model(&path)?;
    let v2 = dir.path().join("v2.chad");
    std::fs::copy(&path, &v2)?;
    rewrite_meta(&v2, |m| m["version"] = 99.into())?;
    match Model::load(&v2) {
        Err(e @ ModelError::WrongVersion { found: 99, .. }) => assert!(e.to_string().contains("retrain"), "{e}"),
        other => panic!("expected WrongVersion, got {:?}", other.err()),
    }
    let arch = dir.path().join("arch.chad");
    std::fs::copy(&path, &arch)?;
    rewrite_meta(&arch, |m| m["decoder"]["channels"][1] = 40.into())?;
    match Model::load(&arch) {
        Err(e @ ModelError::Incompatible { .. }) => assert!(e.to_string().contains("architecture differs"), "{e}"),
        other => panic!("expected Incompatible, got {:?}", other.err()),
    }
    let junk = dir.path().join("junk.chad");
    std::fs::write(&junk, b"definitely not a model")?;
    assert!(matches!(Model::load(&junk), Err(ModelError::NotAModel { .. })));
    assert!(matches!(chad::model::ModelMeta::read(&junk), Err(ModelError::NotAModel { .. })));
    assert!(matches!(chad::model::ModelMeta::read(&v2), Err(ModelError::WrongVersion { found: 99, .. })));
    assert!(matches!(Model::load(&dir.path().join("missing.chad")), Err(ModelError::Io { .. })));
    Ok(())
}

/// Flips one byte of the file at `at` (counted from the end when negative).
fn flip_byte(path: &std::path::Path, at: i64) -> anyhow::Result<()> {
    let mut bytes = std::fs::read(path)?;
    let i = if at < 0 { bytes.len() - at.unsigned_abs() as usize } else { at as usize };
    bytes[i] ^= 0x10;
    std::fs::write(path, bytes)?;
    Ok(())
}

#[test]
fn a_flipped_or_cut_model_file_is_refused_as_damaged_and_an_older_file_without_checksum_loads() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("m.chad");
    tiny_model(&path)?;
    // A byte of the last tensor's data (the file ends with tensor bytes).
    let flipped = dir.path().join("flipped.chad");
    std::fs::copy(&path, &flipped)?;
    flip_byte(&flipped, -7)?;
    match Model::load(&flipped) {
        Err(e @ ModelError::Damaged { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("flipped.chad") && msg.contains("damaged"), "{msg}");
        }
        other => panic!("expected Damaged, got {:?}", other.err()),
    }
    // Cut short: the tensors no longer fit the header.
    let cut = dir.path().join("cut.chad");
    let bytes = std::fs::read(&path)?;
    std::fs::write(&cut, &bytes[..bytes.len() - 100])?;
    assert!(matches!(Model::load(&cut), Err(ModelError::Damaged { .. })), "{:?}", Model::load(&cut).err());
    // A file written before checksums (metadata only, same tensors) still loads, unchecked.
    let old = dir.path().join("old.chad");
    std::fs::copy(&path, &old)?;
    rewrite_meta(&old, |_| {})?;
    assert_eq!(Model::load(&old)?.0.codes, Model::load(&path)?.0.codes);
    Ok(())
}

#[test]
fn resuming_from_a_damaged_checkpoint_refuses_keeps_it_and_says_how_to_start_over() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("m.chad");
    let clip = common::moving_blob_clip(32, 10, (10.0, 10.0), (1.0, 0.5));
    let cfg = TrainConfig { z_dim: 6, batch: 8, start_frames: 10, final_epochs: 3, field_res: 8, ..TrainConfig::default() };
    // Cancel after the second step: the checkpoint is written, no model.
    let mut steps = 0;
    let r = train(&clip, "synthetic", &cfg, &out, false, &mut |_| {
        steps += 1;
        steps < 2
    });
    assert!(matches!(r, Err(ModelError::Cancelled)));
    let ckpt = chad::model::train::checkpoint_path(&out);
    flip_byte(&ckpt, -3)?;
    let before = std::fs::read(&ckpt)?;
    match train(&clip, "synthetic", &cfg, &out, true, &mut |_| true) {
        Err(e @ ModelError::Damaged { .. }) => assert!(e.to_string().contains("delete it, and training starts over"), "{e}"),
        other => panic!("expected Damaged, got {:?}", other.err()),
    }
    assert_eq!(std::fs::read(&ckpt)?, before, "the damaged checkpoint was changed");
    assert!(!out.exists());
    Ok(())
}

/// A decoder that reads the leading components only: stored and restored, its fields blind to
/// the other components, and a file without the setting (written before it) reads all of them.
#[test]
fn decoder_inputs_round_trip_and_ignore_the_other_components() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("m.chad");
    let clip = common::moving_blob_clip(32, 10, (10.0, 10.0), (1.0, 0.5));
    let cfg =
        TrainConfig { z_dim: 6, decoder_inputs: 3, batch: 8, start_frames: 10, final_epochs: 3, field_res: 8, ..TrainConfig::default() };
    let model = train(&clip, "synthetic", &cfg, &path, false, &mut |_| true)?;
    assert_eq!(model.meta.decoder.inputs, Some(3));
    let (loaded, _) = Model::load(&path)?;
    assert_eq!(loaded.meta.decoder.inputs, Some(3));
    let k = loaded.k();
    let code = loaded.code(4).to_vec();
    let mut moved = code.clone();
    moved[3..k].iter_mut().for_each(|v| *v += 5.0);
    let mut lead = code.clone();
    lead[0] += 1.0;
    let field = |z: &[f32]| -> anyhow::Result<Vec<f32>> { Ok(loaded.fields(z)?.flatten_all()?.to_vec1()?) };
    assert_eq!(field(&code)?, field(&moved)?);
    assert_ne!(field(&code)?, field(&lead)?);
    // The same file with the setting removed: a decoder of all 6 inputs, whose `fc` weight no
    // longer fits — refused as another architecture, not misread.
    rewrite_meta(&path, |m| {
        m["decoder"].as_object_mut().expect("decoder").remove("inputs");
    })?;
    assert!(matches!(Model::load(&path), Err(ModelError::Incompatible { .. })), "{:?}", Model::load(&path).err());
    Ok(())
}
