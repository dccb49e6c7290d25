//! The loaders of untrusted files never panic: thousands of mutations (bit flips, cuts,
//! inserted and overwritten runs, duplicated slices) of a valid project file, pose file, keys
//! file and `--keys` list, model file and MP4, and random file names, each loaded under
//! `catch_unwind`. Every input must give a value or an error; the number of inputs tried is
//! printed. The document loaders (project, pose, keys) are held to more: an error says what is
//! wrong in a message that names the file or the text, a value passes the checks its type
//! promises, and loading writes nothing (the folder holds the case file alone, unchanged).
//! Deterministic (seeded), so a failure names the case that reproduces it.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use chad::rng::SplitMix64;

/// One random mutation of `base`.
fn mutate(rng: &mut SplitMix64, base: &[u8]) -> Vec<u8> {
    let mut b = base.to_vec();
    let n = b.len().max(1);
    match rng.below(6) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(n).min(b.len().saturating_sub(1));
                if let Some(v) = b.get_mut(i) {
                    *v ^= 1 << rng.below(8);
                }
            }
        }
        1 => b.truncate(rng.below(n)),
        2 => {
            let at = rng.below(n);
            let run: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.below(256) as u8).collect();
            b.splice(at.min(b.len())..at.min(b.len()), run);
        }
        3 => {
            let at = rng.below(n).min(b.len());
            for v in b.iter_mut().skip(at).take(1 + rng.below(32)) {
                *v = rng.below(256) as u8;
            }
        }
        4 => {
            let (a, len) = (rng.below(n).min(b.len()), 1 + rng.below(64));
            let slice: Vec<u8> = b.iter().skip(a).take(len).copied().collect();
            let at = rng.below(n).min(b.len());
            b.splice(at..at, slice);
        }
        _ => {
            // A digit or a structural byte changed (JSON numbers, box sizes).
            let i = rng.below(n).min(b.len().saturating_sub(1));
            if let Some(v) = b.get_mut(i) {
                let set = b"0123456789{}[]\",:-.e";
                *v = set[rng.below(set.len())];
            }
        }
    }
    b
}

/// Runs `load` on `cases` mutations of `base` written to `file`; panics with the first case
/// that panicked. A case that runs for more than [`HANG_SECS`] (a loader that loops for ever)
/// aborts the test binary with the case kept, rather than hanging CI. Returns how many loaded.
fn no_panics(seed: u64, base: &[u8], file: &Path, cases: usize, mut load: impl FnMut(&Path)) -> usize {
    let mut rng = SplitMix64::new(seed);
    let mut fine = 0;
    let progress = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let watchdog = {
        let (progress, file) = (progress.clone(), file.to_path_buf());
        std::thread::spawn(move || {
            let mut last = (0, std::time::Instant::now());
            loop {
                std::thread::sleep(std::time::Duration::from_millis(200));
                let now = progress.load(std::sync::atomic::Ordering::SeqCst);
                if now == usize::MAX {
                    return;
                }
                if now != last.0 {
                    last = (now, std::time::Instant::now());
                } else if last.1.elapsed().as_secs() >= HANG_SECS {
                    let keep = file.with_extension(format!("hang-{now}"));
                    let _ = std::fs::copy(&file, &keep);
                    eprintln!("case {now} of seed {seed} hangs (over {HANG_SECS} s); the input is kept at {}", keep.display());
                    std::process::abort();
                }
            }
        })
    };
    for case in 0..cases {
        progress.store(case, std::sync::atomic::Ordering::SeqCst);
        let bytes = mutate(&mut rng, base);
        // A new file each time: truncating one that holds data makes ext4 flush it to disk on
        // close (its `auto_da_alloc`), some milliseconds a case.
        let _ = std::fs::remove_file(file);
        std::fs::write(file, &bytes).expect("write a case");
        if catch_unwind(AssertUnwindSafe(|| load(file))).is_err() {
            let keep = file.with_extension(format!("panic-{case}"));
            let _ = std::fs::write(&keep, &bytes);
            panic!("case {case} of seed {seed} panicked; the input is kept at {}", keep.display());
        }
        fine += 1;
    }
    progress.store(usize::MAX, std::sync::atomic::Ordering::SeqCst);
    let _ = watchdog.join();
    fine
}

/// Longest a single case may take.
const HANG_SECS: u64 = 20;

/// Every file in `dir` with its bytes, by name.
fn folder(dir: &Path) -> Vec<(std::ffi::OsString, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .expect("read the folder")
        .map(|e| {
            let e = e.expect("an entry");
            (e.file_name(), std::fs::read(e.path()).expect("read an entry"))
        })
        .collect();
    v.sort();
    v
}

/// Runs `load` on the case file and checks that the folder is as it was: nothing written,
/// renamed or removed (the case file left as it was written).
fn loads_without_writing<T>(file: &Path, load: impl FnOnce(&Path) -> T) -> T {
    let dir = file.parent().expect("the case file's folder");
    let before = folder(dir);
    let value = load(file);
    assert_eq!(folder(dir), before, "loading wrote to {}", dir.display());
    value
}

/// The cases each document loader gets.
const DOCUMENT_CASES: usize = 10_000;

/// Mutations of a project with keys, a posed key and export settings: each loads or is refused
/// with an error naming the file; one that loads holds what `validate` promises (keys in time
/// order, ids unique, finite settings and handles, an export prefix without a path).
#[test]
fn the_project_loader_never_panics_explains_its_refusals_and_writes_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases_dir = dir.path().join("cases");
    std::fs::create_dir(&cases_dir).expect("mkdir");
    // The loader reads neither the clip nor the model: plain paths will do.
    let mut p = chad::project::Project::new("clip.mp4".into(), "clip.model.chad".into(), chad::video::Preprocess::default(), 12.0);
    for (t, f) in [(0, 1), (8, 10), (20, 4)] {
        chad::project::apply(&mut p, &chad::project::Command::AddKey { time: t, source_frame: f }, &Default::default()).expect("key");
    }
    p.keys[1].pose = vec![chad::pose::Handle::drag([10.0, 12.0], [14.5, 12.0]), chad::pose::Handle::pin([30.0, 40.0])];
    let path = dir.path().join("p.chad");
    p.save(&path).expect("save");
    let base = std::fs::read(&path).expect("read");
    let case = cases_dir.join("case.chad");
    let mut ok = 0usize;
    no_panics(1, &base, &case, DOCUMENT_CASES, |f| match loads_without_writing(f, chad::project::Project::load) {
        Ok(doc) => {
            ok += 1;
            assert!(doc.keys.windows(2).all(|w| w[0].time < w[1].time), "keys out of order");
            assert!(doc.fps.is_finite() && doc.fps > 0.0 && doc.synthesis.lambda.is_finite() && doc.synthesis.alpha.is_finite());
            assert!(doc.keys.iter().flat_map(|k| &k.pose).all(|h| h.from.iter().chain(&h.to).all(|v| v.is_finite())));
            assert!(!doc.export.prefix.contains(['/', '\\']) && doc.export.padding <= 9);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("case.chad") && msg.len() > "case.chad: ".len() + 8, "an unclear refusal: {msg:?}");
        }
    });
    println!("project loader: {DOCUMENT_CASES} mutated files, {ok} still valid, the rest refused by name; no panic, nothing written");
}

/// Mutations of a pose file: each loads or is refused naming the file; one that loads has at
/// most the handles a pose may have, all finite.
#[test]
fn the_pose_file_loader_never_panics_explains_its_refusals_and_writes_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases_dir = dir.path().join("cases");
    std::fs::create_dir(&cases_dir).expect("mkdir");
    let handles = vec![
        chad::pose::Handle::drag([10.0, 12.0], [14.5, 12.25]),
        chad::pose::Handle::pin([30.0, 40.0]),
        chad::pose::Handle::drag([64.0, 3.5], [60.0, 9.0]),
    ];
    let path = dir.path().join("pose.json");
    chad::pose::PoseFile::new("12".into(), handles).save(&path).expect("save");
    let base = std::fs::read(&path).expect("read");
    let mut ok = 0usize;
    no_panics(6, &base, &cases_dir.join("case.json"), DOCUMENT_CASES, |f| match loads_without_writing(f, chad::pose::PoseFile::load) {
        Ok(pose) => {
            ok += 1;
            assert!(pose.handles.len() <= chad::pose::MAX_HANDLES);
            assert!(pose.handles.iter().all(|h| h.from.iter().chain(&h.to).all(|v| v.is_finite())), "{pose:?}");
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("case.json") && msg.len() > "case.json: ".len() + 8, "an unclear refusal: {msg:?}");
        }
    });
    println!("pose loader: {DOCUMENT_CASES} mutated files, {ok} still valid, the rest refused by name; no panic, nothing written");
}

/// The keys a keys file holds: one per line that is not blank or a comment.
fn key_lines(text: &str) -> usize {
    text.lines().filter(|l| !l.split('#').next().unwrap_or("").trim().is_empty()).count()
}

/// Mutations of a keys file, read as `chad interpolate --keys-file` reads it: each parses or is
/// refused naming the line; one that parses has a key for every line that is not blank or a
/// comment, each of whose KEY@TIME (before any via column) parses on its own, as a `--keys`
/// item, to the same key.
#[test]
fn the_keys_file_parser_never_panics_and_explains_its_refusals() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases_dir = dir.path().join("cases");
    std::fs::create_dir(&cases_dir).expect("mkdir");
    let base = b"# a walk cycle\n12@0\n\n340@24   # contact\nposes/reach.json@30\nref shots/a@b.png@48\n95@60\n";
    let mut ok = 0usize;
    no_panics(7, base, &cases_dir.join("keys.txt"), DOCUMENT_CASES, |f| {
        let Ok(text) = loads_without_writing(f, |p| std::fs::read_to_string(p)) else {
            return; // not UTF-8: the CLI says so with the file's name (`reading FILE`)
        };
        match chad::path::parse_keys_file(&text) {
            Ok(keys) => {
                ok += 1;
                assert_eq!(keys.len(), key_lines(&text), "{text:?}");
                let lines = text.lines().map(|l| l.split('#').next().unwrap_or("").trim()).filter(|l| !l.is_empty());
                for (key, line) in keys.iter().zip(lines) {
                    // The line's KEY@TIME, before any via column after white space, is a
                    // `--keys` item.
                    let (k, rest) = line.rsplit_once('@').expect("a parsed line has an @");
                    let item = format!("{k}@{}", rest.split_whitespace().next().unwrap_or(""));
                    let plain = chad::path::KeyAt { via: Vec::new(), ..key.clone() };
                    assert_eq!(item.parse::<chad::path::KeyAt>().as_ref(), Ok(&plain), "{line:?}");
                }
            }
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with("line ") && msg.len() > "line 1: ".len() + 8, "an unclear refusal: {msg:?}");
            }
        }
    });
    println!("keys-file parser: {DOCUMENT_CASES} mutated files, {ok} still valid, the rest refused by line; no panic, nothing written");
}

/// Mutations of a `--keys` list, split at commas as clap's `value_delimiter` does: each item
/// parses or is refused with a message that quotes it; a frame key that parses prints back to
/// text that parses to the same key.
#[test]
fn the_keys_list_parser_never_panics_and_quotes_what_it_refuses() {
    let mut rng = SplitMix64::new(8);
    let base = b"12@0,340@24,poses/reach.json@30,a@b.png@48,95@60";
    let (mut items, mut ok) = (0usize, 0usize);
    for case in 0..DOCUMENT_CASES {
        let bytes = mutate(&mut rng, base);
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let parsed = catch_unwind(|| text.split(',').map(|s| (s.to_string(), s.parse::<chad::path::KeyAt>())).collect::<Vec<_>>())
            .unwrap_or_else(|_| panic!("case {case} panicked on {text:?}"));
        for (item, result) in parsed {
            items += 1;
            match result {
                Ok(key) => {
                    ok += 1;
                    if let chad::keys::Keyframe::Frame(n) = key.key {
                        assert_eq!(format!("{n}@{}", key.time).parse::<chad::path::KeyAt>().as_ref(), Ok(&key), "{item:?}");
                    }
                }
                Err(e) => {
                    // The whole item, or its key when only the key is wrong.
                    let item = item.trim();
                    let key = item.rsplit_once('@').map_or(item, |(k, _)| k.trim());
                    let msg = e.to_string();
                    assert!(
                        msg.contains(&format!("`{item}`")) || msg.contains(&format!("`{key}`")),
                        "an unclear refusal of {item:?}: {msg:?}"
                    );
                    assert!(msg.len() > item.len() + 8, "an unclear refusal of {item:?}: {msg:?}");
                }
            }
        }
    }
    println!("--keys parser: {DOCUMENT_CASES} mutated lists, {items} items, {ok} valid, the rest refused quoting the item; no panic");
}

#[test]
fn the_model_header_parser_and_loader_never_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (_, model) = common::editor_fixture();
    let base = std::fs::read(model).expect("model");
    // Mutations aimed at the header (its first few kilobytes) and anywhere in the file.
    let head: Vec<u8> = base[..base.len().min(16 * 1024)].to_vec();
    let cases = 3000;
    no_panics(2, &head, &dir.path().join("h.chad"), cases, |f| {
        let _ = chad::model::ModelMeta::read(f);
    });
    let full = 400;
    let mut damaged = 0usize;
    no_panics(3, &base, &dir.path().join("m.chad"), full, |f| {
        if let Err(chad::model::ModelError::Damaged { .. }) = chad::model::Model::load(f) {
            damaged += 1;
        }
    });
    println!("model header: {cases} mutated headers; model loader: {full} mutated files ({damaged} refused as damaged); no panic");
}

#[test]
fn the_folder_name_parser_never_panics_and_takes_the_last_digit_run() {
    let mut rng = SplitMix64::new(4);
    let alphabet: Vec<char> = "0123456789_-.aZé日 \u{1F600}".chars().collect();
    let cases = 50_000;
    for _ in 0..cases {
        let name: String = (0..rng.below(24)).map(|_| alphabet[rng.below(alphabet.len())]).collect();
        let got = catch_unwind(|| chad::video::number_in_name(&name)).unwrap_or_else(|_| panic!("panicked on {name:?}"));
        // Reference: the last maximal run of ASCII digits, if it fits a u32.
        let runs: Vec<String> = name.split(|c: char| !c.is_ascii_digit()).filter(|r| !r.is_empty()).map(str::to_string).collect();
        let want = runs.last().and_then(|r| r.parse::<u32>().ok());
        assert_eq!(got, want, "{name:?}");
    }
    println!("folder-name parser: {cases} random names, all equal to the reference");
}

#[test]
fn the_mp4_demuxer_and_decoder_never_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/testsrc_bframes.mp4")).expect("fixture");
    let cases = 5000;
    let mut opened = 0usize;
    no_panics(5, &base, &dir.path().join("case.mp4"), cases, |f| {
        // No ffmpeg fallback: the in-process demuxer and H.264 decoder alone.
        if let Ok(mut src) = chad::video::open_source_with(f, "/nonexistent/ffmpeg") {
            opened += 1;
            for _ in 0..3 {
                if !matches!(src.next_frame(), Ok(Some(_))) {
                    break;
                }
            }
        }
    });
    println!("MP4 demuxer + decoder: {cases} mutated files ({opened} still opened), no panic");
}
