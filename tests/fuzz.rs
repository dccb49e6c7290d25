//! The loaders of untrusted files never panic: thousands of mutations (bit flips, cuts,
//! inserted and overwritten runs, duplicated slices) of a valid project file, model file and
//! MP4, and random file names, each loaded under `catch_unwind`. Every input must give a value
//! or an error; the number of inputs tried is printed. Deterministic (seeded), so a failure
//! names the case that reproduces it.

#![allow(clippy::expect_used, reason = "test helpers outside #[test] functions: a failed expect is the test failing")]

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use chad::model::rng::SplitMix64;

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

#[test]
fn the_project_loader_never_panics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (frames, model) = common::editor_fixture();
    let mut p = chad::project::Project::new(frames.clone(), model.clone(), chad::video::Preprocess::default(), 12.0);
    for (t, f) in [(0, 1), (8, 10), (20, 4)] {
        chad::project::apply(&mut p, &chad::project::Command::AddKey { time: t, source_frame: f }, &Default::default()).expect("key");
    }
    let path = dir.path().join("p.chad");
    p.save(&path).expect("save");
    let base = std::fs::read(&path).expect("read");
    let cases = 4000;
    let mut ok = 0usize;
    no_panics(1, &base, &dir.path().join("case.chad"), cases, |f| ok += usize::from(chad::project::Project::load(f).is_ok()));
    println!("project loader: {cases} mutated files, {ok} still valid, no panic");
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
