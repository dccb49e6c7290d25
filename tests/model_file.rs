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

/// The byte range of each tensor's data in a model file, by name (from its safetensors header).
fn tensor_spans(bytes: &[u8]) -> anyhow::Result<BTreeMap<String, (usize, usize)>> {
    let n = u64::from_le_bytes(bytes[..8].try_into()?) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n])?;
    let mut spans = BTreeMap::new();
    for (name, entry) in header.as_object().expect("a header object") {
        if let Some(offsets) = entry.get("data_offsets").and_then(|o| o.as_array()) {
            let at = |i: usize| offsets[i].as_u64().map(|v| v as usize + 8 + n).expect("an offset");
            spans.insert(name.clone(), (at(0), at(1)));
        }
    }
    Ok(spans)
}

/// A model file without a checksum (as written before checksums) loads but is named
/// unprotected; `rewrite` gives it one without changing a value, and the rewritten file then
/// refuses a 4-byte corruption anywhere among its tensors, where the old file took it in.
#[test]
fn rewriting_an_unprotected_model_adds_a_checksum_and_keeps_every_value() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("m.chad");
    tiny_model(&path)?;
    assert!(matches!(chad::model::protection(&path)?, chad::model::Protection::Checksum(_)));
    let old = dir.path().join("old.chad");
    std::fs::copy(&path, &old)?;
    rewrite_meta(&old, |_| {})?;
    assert_eq!(chad::model::protection(&old)?, chad::model::Protection::Unprotected);
    let advice = chad::model::Protection::Unprotected.advice(&old);
    assert!(advice.contains("unprotected") && advice.contains(&format!("chad model rewrite {}", old.display())), "{advice}");

    let new = dir.path().join("new.chad");
    let checked = chad::model::rewrite(&old, &new)?;
    assert!(matches!(chad::model::protection(&new)?, chad::model::Protection::Checksum(_)));
    let (a, _) = Model::load(&old)?;
    let (b, extra) = Model::load(&new)?;
    assert!(extra.is_empty());
    assert_eq!((&a.codes, &a.pca.mean, &a.pca.basis, &a.pca.variances), (&b.codes, &b.pca.mean, &b.pca.basis, &b.pca.variances));
    assert_eq!(checked, a.codes.len() + a.pca.mean.len() + a.pca.basis.len() + a.pca.variances.len() + weights(&a)?);
    // The same tensors, byte for byte (all but the header, which gained the checksum).
    let (old_bytes, new_bytes) = (std::fs::read(&old)?, std::fs::read(&new)?);
    let (old_spans, new_spans) = (tensor_spans(&old_bytes)?, tensor_spans(&new_bytes)?);
    assert_eq!(old_spans.keys().collect::<Vec<_>>(), new_spans.keys().collect::<Vec<_>>());
    for (name, &(s, e)) in &old_spans {
        let (t, u) = new_spans[name];
        assert!(old_bytes[s..e] == new_bytes[t..u], "tensor {name} changed");
    }
    let fa: Vec<f32> = a.fields(&a.codes)?.flatten_all()?.to_vec1()?;
    let fb: Vec<f32> = b.fields(&b.codes)?.flatten_all()?.to_vec1()?;
    assert_eq!(fa, fb);
    assert!(std::fs::read_dir(dir.path())?.all(|e| e.is_ok_and(|e| !e.file_name().to_string_lossy().contains(".tmp"))));

    // Four bytes changed in five tensors' data: the rewritten file refuses each, the old one
    // (no checksum) took each in.
    let names = ["codes", "pca.basis", "pca.mean", "pca.variances", "decoder.fc.weight"];
    for name in names {
        let (s, e) = new_spans[name];
        let at = s + (e - s) / 2;
        let corrupt = |bytes: &[u8], at: usize, to: &std::path::Path| -> anyhow::Result<()> {
            let mut b = bytes.to_vec();
            b[at..at + 4].iter_mut().for_each(|v| *v ^= 0x5a);
            std::fs::write(to, b)?;
            Ok(())
        };
        let damaged = dir.path().join("damaged.chad");
        corrupt(&new_bytes, at, &damaged)?;
        match Model::load(&damaged) {
            Err(e @ ModelError::Damaged { .. }) => assert!(e.to_string().contains("damaged.chad"), "{e}"),
            other => panic!("{name}: expected Damaged, got {:?}", other.err()),
        }
        let (s, e) = old_spans[name];
        corrupt(&old_bytes, s + (e - s) / 2, &damaged)?;
        assert!(Model::load(&damaged).is_ok(), "{name}: the old file refused it without a checksum");
    }
    // A NaN is not rewritten.
    let nan = dir.path().join("nan.chad");
    let mut b = old_bytes;
    let (s, _) = old_spans["pca.mean"];
    b[s..s + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&nan, b)?;
    let out = dir.path().join("nan-rewritten.chad");
    match chad::model::rewrite(&nan, &out) {
        Err(e @ ModelError::Damaged { .. }) => assert!(e.to_string().contains("pca.mean") && e.to_string().contains("index 0"), "{e}"),
        other => panic!("expected Damaged for a NaN, got {other:?}"),
    }
    assert!(!out.exists());
    Ok(())
}

/// How many weights the model's networks hold.
fn weights(m: &Model) -> anyhow::Result<usize> {
    let data = m.vars.data().lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
    Ok(data.values().map(|v| v.elem_count()).sum())
}

/// The shipped demo carries its checksum: it loads as it is, and four changed bytes anywhere
/// (in the header, the metadata, the tensors, the end) make it refused, by name, as damaged
/// (a broken header cannot be told from a file that is no model, and says both).
#[test]
fn the_shipped_demo_is_protected_and_refuses_four_changed_bytes() -> anyhow::Result<()> {
    let demo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo.chad");
    assert!(matches!(chad::model::protection(&demo)?, chad::model::Protection::Checksum(_)), "the demo has no checksum");
    Model::load(&demo)?;
    let bytes = std::fs::read(&demo)?;
    let dir = tempfile::tempdir()?;
    let n = bytes.len();
    for at in [9, 200, n / 3, n / 2, n - 5] {
        let mut changed = bytes.clone();
        for b in &mut changed[at..at + 4] {
            *b ^= 0x5a;
        }
        let path = dir.path().join(format!("demo_{at}.chad"));
        std::fs::write(&path, &changed)?;
        match Model::load(&path) {
            Ok(_) => panic!("the demo with four bytes changed at {at} loaded"),
            Err(e) => assert!(e.to_string().contains(&format!("demo_{at}.chad")) && e.to_string().contains("damaged"), "{at}: {e}"),
        }
    }
    Ok(())
}
