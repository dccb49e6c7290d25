//! End to end through the `chad` binary on a tiny folder of frames: train, then interpolate
//! writes exactly the requested files, with the model or (by the methods that need none)
//! without it; errors exit non-zero and leave no files behind.

mod common;

use std::path::Path;

use common::{chad, pngs};

/// `chad interpolate --model MODEL --from A --to B --frames N --out OUT EXTRA…`.
fn interpolate(model: &Path, (from, to, frames): (&str, &str, &str), out: &Path, extra: &[&str]) -> std::process::Output {
    let (model, out) = (model.to_str().unwrap_or_default(), out.to_str().unwrap_or_default());
    let mut args = vec!["interpolate", "--model", model, "--from", from, "--to", to, "--frames", frames, "--out", out];
    args.extend_from_slice(extra);
    chad(&args)
}

#[test]
fn train_then_interpolate_writes_exactly_n_frames() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let frames = common::blob_folder(dir.path(), 64, 12, (20.0, 30.0), (2.0, 0.0))?;
    let model = dir.path().join("tiny.chad");
    let out = common::train_tiny(&frames, &model, 8, 12, true);
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    assert!(model.exists());

    let info = chad(&["info", model.to_str().unwrap_or_default()]);
    assert!(info.status.success());
    assert!(String::from_utf8_lossy(&info.stdout).contains("|Z| = 8"), "{}", String::from_utf8_lossy(&info.stdout));

    let inb = dir.path().join("inb");
    let out = interpolate(&model, ("2", "9", "5"), &inb, &[]);
    assert!(out.status.success(), "interpolate failed: {}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&inb), (1..=5).map(|i| format!("frame_{i:04}.png")).collect::<Vec<_>>());
    // By default at the footage's own size (the 64² frames), not the model's 128².
    let img = image::open(inb.join("frame_0001.png"))?;
    assert_eq!((img.width(), img.height()), (64, 64));

    // With keys: N + 2 files, the first and last are the keyframes themselves.
    let withk = dir.path().join("withk");
    let out = interpolate(&model, ("2", "9", "3"), &withk, &["--include-keys", "--prefix", "shot", "--size", "model"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&withk).len(), 5);
    let pre = chad::video::Preprocess::default();
    let clip = chad::video::load_clip(&frames, &pre, true, &mut |_, _| true)?;
    let first = image::open(withk.join("shot_0001.png"))?.to_rgb8().into_raw();
    let last = image::open(withk.join("shot_0005.png"))?.to_rgb8().into_raw();
    assert_eq!(first, clip.frame(clip.kept_for_number(2).expect("frame 2")));
    assert_eq!(last, clip.frame(clip.kept_for_number(9).expect("frame 9")));

    // A keyframe out of range: non-zero exit, a clear message, no files.
    let bad = dir.path().join("bad");
    let out = interpolate(&model, ("2", "500", "4"), &bad, &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("keyframe 500 is out of range"), "{err}");
    assert!(pngs(&bad).is_empty());

    // Without the model, from the video alone: the default warp on the straight line is the
    // same pixels as with it (its motion is the flow between the keys); what needs the model is
    // refused by name, with how to train one, and writes nothing.
    let video = frames.to_str().unwrap_or_default();
    let bare = dir.path().join("bare");
    let out =
        chad(&["interpolate", "--video", video, "--from", "2", "--to", "9", "--frames", "5", "--out", bare.to_str().unwrap_or_default()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&bare), pngs(&inb));
    for name in pngs(&inb) {
        assert_eq!(std::fs::read(bare.join(&name))?, std::fs::read(inb.join(&name))?, "{name} differs without the model");
    }
    for (flags, says) in [
        (&["--method", "gan"][..], "--method gan needs a trained model"),
        (&["--path", "manifold"], "the manifold path needs a trained model"),
        (&["--motion", "manifold"], "--motion manifold"),
    ] {
        let refused = dir.path().join("refused");
        let mut args = vec![
            "interpolate",
            "--video",
            video,
            "--from",
            "2",
            "--to",
            "9",
            "--frames",
            "5",
            "--out",
            refused.to_str().unwrap_or_default(),
        ];
        args.extend_from_slice(flags);
        let out = chad(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says) && err.contains("chad train --video"), "{flags:?}: {err}");
        assert!(pngs(&refused).is_empty());
    }

    // At the output size (`--size`): at the model's own size the same bytes as without it, with
    // or without the model; at the source's size (the 64² frames) the keys are the source's
    // own pixels, not the model's 128² frames scaled; other methods, and sizes of another
    // shape than the crop's, are refused.
    let sized = |args: &[&str], out: &Path| {
        let mut all =
            vec!["interpolate", "--from", "2", "--to", "9", "--frames", "5", "--include-keys", "--out", out.to_str().unwrap_or_default()];
        all.extend_from_slice(args);
        chad(&all)
    };
    let model_arg = model.to_str().unwrap_or_default();
    for (source, name) in [(["--model", model_arg], "model"), (["--video", video], "video")] {
        let (plain, at) = (dir.path().join(format!("plain_{name}")), dir.path().join(format!("at128_{name}")));
        let plain_ok = sized(&[&source[..], &["--size", "model"]].concat(), &plain).status.success();
        assert!(plain_ok && sized(&[&source[..], &["--size", "128"]].concat(), &at).status.success());
        for file in pngs(&plain) {
            assert_eq!(std::fs::read(plain.join(&file))?, std::fs::read(at.join(&file))?, "{name}: {file} differs at the model's size");
        }
    }
    // Without the keys (written one by one at the output size, the two keys left out): the same
    // files as the in-betweens drawn at the model's size.
    let (plain, at) = (dir.path().join("trim_plain"), dir.path().join("trim_at128"));
    let base = ["interpolate", "--video", video, "--from", "2", "--to", "9", "--frames", "5", "--out"];
    assert!(chad(&[&base[..], &[plain.to_str().unwrap_or_default(), "--size", "model"]].concat()).status.success());
    assert!(chad(&[&base[..], &[at.to_str().unwrap_or_default(), "--size", "128"]].concat()).status.success());
    assert_eq!(pngs(&at), pngs(&plain));
    for file in pngs(&plain) {
        assert_eq!(std::fs::read(plain.join(&file))?, std::fs::read(at.join(&file))?, "{file} differs without the keys");
    }
    // A footage path too: at the model's size its hops between real frames are today's bytes.
    let (plain, at) = (dir.path().join("footage_plain"), dir.path().join("footage_at128"));
    assert!(sized(&["--model", model_arg, "--path", "footage", "--size", "model"], &plain).status.success());
    let out = sized(&["--model", model_arg, "--path", "footage", "--size", "128"], &at);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for file in pngs(&plain) {
        assert_eq!(std::fs::read(plain.join(&file))?, std::fs::read(at.join(&file))?, "footage: {file} differs at the model's size");
    }
    // Detail transfer onto the warp: at the model's size the same bytes as without --size; at
    // the source's size drawn there (its choices made at the model's size).
    let (plain, at, small) = (dir.path().join("detail_plain"), dir.path().join("detail_at128"), dir.path().join("detail_source"));
    assert!(sized(&["--model", model_arg, "--method", "detail", "--size", "model"], &plain).status.success());
    let out = sized(&["--model", model_arg, "--method", "detail", "--size", "128"], &at);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for file in pngs(&plain) {
        assert_eq!(std::fs::read(plain.join(&file))?, std::fs::read(at.join(&file))?, "detail: {file} differs at the model's size");
    }
    let out = sized(&["--model", model_arg, "--method", "detail", "--size", "source"], &small);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(image::open(small.join("frame_0004.png"))?.to_rgb8().dimensions(), (64, 64));
    let full = dir.path().join("full");
    let out = sized(&["--video", video, "--size", "source"], &full);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let first = image::open(full.join("frame_0001.png"))?.to_rgb8();
    assert_eq!(first.dimensions(), (64, 64));
    let source = image::open(frames.join("f_002.png"))?.to_rgb8().into_raw();
    assert!(first.into_raw() == source, "the key is not source frame 2's own pixels");
    assert_eq!(pngs(&full).len(), 7);
    // Without --size: the source's size, as the editor's export; a method drawn at the model's
    // size only falls back to it, and says so.
    let default = dir.path().join("default");
    assert!(sized(&["--video", video], &default).status.success());
    for file in pngs(&full) {
        assert_eq!(std::fs::read(full.join(&file))?, std::fs::read(default.join(&file))?, "{file}: the default is not --size source");
    }
    let faded = dir.path().join("faded");
    let out = sized(&["--video", video, "--method", "crossfade"], &faded);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && err.contains("note: drawn at the model's size (128²)") && err.contains("cross-fade"), "{err}");
    assert_eq!(image::open(faded.join("frame_0004.png"))?.to_rgb8().dimensions(), (128, 128));
    // A rectangle keeps its shape at the source's size: the keys are the source's own pixels
    // of that rectangle.
    let rect = dir.path().join("rect");
    let out = sized(&["--video", video, "--crop", "0,8,64x48", "--size", "source"], &rect);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let first = image::open(rect.join("frame_0001.png"))?.to_rgb8();
    assert_eq!(first.dimensions(), (64, 48));
    let band = image::imageops::crop_imm(&image::open(frames.join("f_002.png"))?.to_rgb8(), 0, 8, 64, 48).to_image();
    assert!(first.into_raw() == band.into_raw(), "the key is not the source's rectangle");
    let wide = dir.path().join("wide");
    assert!(sized(&["--video", video, "--crop", "0,8,64x48", "--size", "128x96"], &wide).status.success());
    assert_eq!(image::open(wide.join("frame_0004.png"))?.to_rgb8().dimensions(), (128, 96));
    for (flags, says) in [
        (&["--size", "96", "--method", "flow"][..], "optical flow is drawn at the model's size only"),
        (&["--size", "96", "--method", "crossfade"][..], "the cross-fade is drawn at the model's size only"),
        (&["--crop", "0,8,64x48", "--size", "96x96"], "give a size of its shape"),
    ] {
        let refused = dir.path().join("refused_size");
        let out = sized(&[&["--video", video][..], flags].concat(), &refused);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{flags:?}: {err}");
        assert!(pngs(&refused).is_empty());
    }
    Ok(())
}

#[test]
fn bench_json_prints_one_object_per_figure_and_impossible_sizes_are_refused() {
    let out = chad(&["bench", "interp", "--res", "128", "--reps", "1", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let figures: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("every stdout line is JSON")).collect();
    assert_eq!(figures.len(), 1, "{text}");
    let f = &figures[0];
    assert_eq!(
        (f["bench"].as_str(), f["figure"].as_str(), f["unit"].as_str(), f["res"].as_u64()),
        (Some("bench"), Some("interpolate_30"), Some("ms"), Some(128))
    );
    assert!(f["value"].as_f64().is_some_and(|v| v > 0.0) && f["threads"].as_u64().is_some_and(|t| t >= 1));
    let bad = chad(&["bench", "step", "--res", "100"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--res 100"), "{}", String::from_utf8_lossy(&bad.stderr));
    let bad = chad(&["bench", "memory", "--frames", "1"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--frames must be at least 2"));
}

/// A command-line run that fails leaves an earlier run's frames as they were: its frames are
/// staged and published only when the whole run is written, and a name that cannot be written
/// stops it before any earlier frame is replaced.
#[test]
fn a_failed_run_leaves_an_earlier_runs_frames_intact() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let frames = common::blob_folder(dir.path(), 32, 8, (10.0, 12.0), (1.0, 0.0))?;
    let out = dir.path().join("out");
    let run = |to: &str, count: &str| {
        let (video, out) = (frames.to_str().unwrap_or_default(), out.to_str().unwrap_or_default());
        chad(&["interpolate", "--video", video, "--from", "1", "--to", to, "--frames", count, "--include-keys", "--out", out])
    };
    let first = run("4", "1");
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let earlier: Vec<(String, Vec<u8>)> = pngs(&out).into_iter().map(|n| (n.clone(), std::fs::read(out.join(&n)).unwrap())).collect();
    assert_eq!(earlier.len(), 3);
    // Something else of the fifth frame's name is in the folder: the second, longer run fails.
    std::fs::create_dir(out.join("frame_0005.png"))?;
    let second = run("8", "3");
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success() && err.contains("frame_0005.png") && err.contains("in the way"), "{err}");
    for (name, bytes) in &earlier {
        assert_eq!(&std::fs::read(out.join(name))?, bytes, "{name} was replaced by a run that failed");
    }
    assert_eq!(pngs(&out), ["frame_0001.png", "frame_0002.png", "frame_0003.png", "frame_0005.png"], "nothing staged is left");
    Ok(())
}

/// `chad --help` lists the artist's commands; the benches are under `chad bench`, and their
/// old names (`chad bench-far`) still reach them.
/// A reader that closes its end of the pipe early (`chad info M | head -1`) ends `chad` quietly
/// with success: the pipe is closed as soon as `chad` starts, before it has loaded the model and
/// printed, so every line it prints meets a broken pipe (which used to panic).
#[test]
fn a_reader_that_closes_the_pipe_early_ends_chad_quietly() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo.chad");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_chad"))
        .arg("info")
        .arg(&model)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run chad");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("chad ends");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && !err.contains("panicked"), "{:?}: {err}", out.status);
}

#[test]
fn the_top_level_help_lists_no_bench_and_old_bench_names_still_run() {
    let help = chad(&["--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    let commands: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(commands.contains(&"interpolate") && commands.contains(&"bench"), "{text}");
    assert!(commands.iter().all(|c| !c.starts_with("bench-")), "{commands:?}");
    for what in ["paths", "far", "synth", "pose"] {
        let new = chad(&["bench", what, "--help"]);
        let old = chad(&[&format!("bench-{what}"), "--help"]);
        assert!(new.status.success() && old.status.success(), "{what}: {}", String::from_utf8_lossy(&old.stderr));
        assert_eq!(new.stdout, old.stdout, "{what}");
    }
}

#[test]
fn pose_writes_the_posed_frame_saves_a_pose_that_works_as_a_key_and_refuses_bad_handles() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let frames = common::blob_folder(dir.path(), 64, 12, (20.0, 30.0), (2.0, 0.0))?;
    let model = dir.path().join("tiny.chad");
    let out = common::train_tiny(&frames, &model, 8, 12, false);
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    // By default no generator is trained (the default methods do not use one).
    let info = chad(&["info", model.to_str().unwrap_or_default()]);
    assert!(String::from_utf8_lossy(&info.stdout).contains("generator   none"), "{}", String::from_utf8_lossy(&info.stdout));
    let (png, json) = (dir.path().join("pose.png"), dir.path().join("pose.json"));
    let m = model.to_str().unwrap_or_default();
    let args = ["pose", "--model", m, "--from", "2", "--drag", "48,60:56,60", "--pin", "10,10", "--out", png.to_str().unwrap_or_default()];
    let out = chad(&[&args[..], &["--save", json.to_str().unwrap_or_default()]].concat());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "pose failed: {}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("handle 0: drag (48.0, 60.0) → (56.0, 60.0)") && stdout.contains("handle 1: pin"), "{stdout}");
    assert!(stdout.contains("mean handle error"), "{stdout}");
    let posed = image::open(&png)?.to_rgb8();
    assert_eq!(posed.dimensions(), (128, 128));
    // The saved pose is a key: at the model's size the first frame written is the posed frame
    // itself.
    let seq = dir.path().join("seq");
    let keys = format!("{}@0,9@4", json.display());
    let out = chad(&["interpolate", "--model", m, "--keys", &keys, "--size", "model", "--out", seq.to_str().unwrap_or_default()]);
    assert!(out.status.success(), "interpolate with a pose key failed: {}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(pngs(&seq).len(), 5);
    assert_eq!(image::open(seq.join("frame_0001.png"))?.to_rgb8(), posed);
    // At the footage's size (the default, 64²), the pose is drawn there: its field resampled
    // to 64² on the source's own frame 2, not the model's frame scaled down.
    let sized = dir.path().join("sized");
    let out = chad(&["interpolate", "--model", m, "--keys", &keys, "--out", sized.to_str().unwrap_or_default()]);
    assert!(out.status.success(), "a pose key at the footage's size: {}", String::from_utf8_lossy(&out.stderr));
    let first = image::open(sized.join("frame_0001.png"))?.to_rgb8();
    let (model_file, _) = chad::model::Model::load(&model)?;
    let solved = chad::keys::resolve(&model_file, &[chad::keys::Keyframe::Pose(json.clone())], || Ok(frames.clone()))?;
    let z_ref = model_file.code(model_file.meta.kept_for_number(2).expect("frame 2"));
    let source = image::open(frames.join("f_002.png"))?.to_rgb8();
    let want = chad::pose::posed_frame_sized(&model_file, source.as_raw(), (64, 64), z_ref, &solved[0].code)?;
    assert_eq!((first.dimensions(), first.as_raw()), ((64, 64), &want));
    assert_ne!(first, source, "the key at 64² is posed");
    // Bad handles: a clear message and nothing written.
    let bad = dir.path().join("bad.png");
    for (drag, why) in [("48,60:48,60", "zero length"), ("200,60:56,60", "outside the frame"), ("48,60", "X,Y:X2,Y2")] {
        let out = chad(&["pose", "--model", m, "--from", "2", "--drag", drag, "--out", bad.to_str().unwrap_or_default()]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "--drag {drag}: {err}");
        assert!(!bad.exists());
    }
    std::fs::write(&json, "{\"format\": \"chad-pose\", \"version\": 1, \"from\": \"2\"}")?;
    let out = chad(&["interpolate", "--model", m, "--keys", &keys, "--out", seq.to_str().unwrap_or_default()]);
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("invalid pose"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(())
}

/// A copy of the MP4 fixture cut short inside its sample data: `chad info` names the cut with
/// both counts; `chad train` refuses it, naming them and `--allow-truncated`, and trains on the
/// readable part with the flag; `chad interpolate` with a model of the whole clip warns, takes
/// keys before the cut, and refuses one past it as a damaged file rather than "out of range".
#[test]
fn a_truncated_clip_is_named_by_info_refused_by_train_unless_allowed_and_named_by_interpolate() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let whole = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/testsrc_bframes.mp4");
    let bytes = std::fs::read(&whole)?;
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() - 150])?;
    // The count itself is checked against the sample table in tests/video.rs.
    let readable = chad::video::survey_source(&cut)?.truncation.expect("cut short").readable;
    assert!((4..12).contains(&readable), "{readable}");
    let counts = format!("truncated: {readable} of 12 frames are readable");
    let cut_s = cut.to_str().unwrap_or_default();

    let info = chad(&["info", cut_s]);
    assert!(info.status.success());
    let stdout = String::from_utf8_lossy(&info.stdout);
    assert!(stdout.contains(&counts) && stdout.contains("frames      12\n"), "{stdout}");

    let model = dir.path().join("cut.chad");
    let refused = common::train_tiny(&cut, &model, 4, 4, false);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && err.contains(&counts) && err.contains("--allow-truncated"), "{err}");
    assert!(!model.exists());
    let m = model.to_str().unwrap_or_default();
    let args = ["train", "--video", cut_s, "--out", m, "--z", "4", "--batch", "4", "--start-frames", "4", "--final-epochs", "1"];
    let allowed = chad(&[&args[..], &["--field-res", "8", "--quiet", "--allow-truncated"]].concat());
    assert!(allowed.status.success(), "{}", String::from_utf8_lossy(&allowed.stderr));
    assert!(String::from_utf8_lossy(&allowed.stderr).contains(&counts), "{}", String::from_utf8_lossy(&allowed.stderr));
    let (trained, _) = chad::model::Model::load(&model)?;
    assert_eq!(trained.meta.held_to_kept.len(), readable, "trained on the readable frames");

    // A model of the whole clip, with the clip now cut.
    let full = dir.path().join("full.chad");
    let full_s = full.to_str().unwrap_or_default();
    let args = ["train", "--video", whole.to_str().unwrap_or_default(), "--out", full_s, "--z", "4", "--batch", "4"];
    let out = chad(&[&args[..], &["--start-frames", "4", "--final-epochs", "1", "--field-res", "8", "--quiet"]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let last = (readable - 1).to_string();
    let ok = dir.path().join("ok");
    let out = interpolate(&full, ("0", &last, "2"), &ok, &["--video", cut_s]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("warning") && err.contains(&counts), "{err}");
    assert_eq!(pngs(&ok).len(), 2);
    let past = dir.path().join("past");
    let out = interpolate(&full, ("0", "11", "2"), &past, &["--video", cut_s]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("frame 11 lies past the readable end") && err.contains("damaged") && err.contains(&counts), "{err}");
    assert!(pngs(&past).is_empty());
    Ok(())
}

/// `chad info` names a model file without a checksum as unprotected, with the fix, and
/// `chad model rewrite` applies it: the new file carries a checksum and says so.
#[test]
fn info_names_an_unprotected_model_and_model_rewrite_protects_it() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let frames = common::blob_folder(dir.path(), 64, 8, (20.0, 30.0), (2.0, 0.0))?;
    let model = dir.path().join("tiny.chad");
    let out = common::train_tiny(&frames, &model, 4, 8, false);
    assert!(out.status.success(), "train failed: {}", String::from_utf8_lossy(&out.stderr));
    let old = dir.path().join("old.chad");
    common::copy_without_checksum(&model, &old)?;
    let info = |p: &Path| String::from_utf8_lossy(&chad(&["info", p.to_str().unwrap_or_default()]).stdout).into_owned();
    let text = info(&old);
    assert!(text.contains("integrity   unprotected") && text.contains(&format!("fix: chad model rewrite {}", old.display())), "{text}");
    assert!(info(&model).contains("integrity   checksum fnv1a64:"), "{}", info(&model));
    let new = dir.path().join("new.chad");
    let out = chad(&["model", "rewrite", old.to_str().unwrap_or_default(), new.to_str().unwrap_or_default()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("all finite; it had no checksum") && stdout.contains("checksum fnv1a64:"), "{stdout}");
    assert!(info(&new).contains("integrity   checksum fnv1a64:"), "{}", info(&new));
    let missing = chad(&["model", "rewrite", dir.path().join("nope.chad").to_str().unwrap_or_default(), new.to_str().unwrap_or_default()]);
    assert!(!missing.status.success() && String::from_utf8_lossy(&missing.stderr).contains("nope.chad"));
    Ok(())
}
