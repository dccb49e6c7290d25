//! A real window under Xvfb: `chad --screenshot` (the README's usage line, no subcommand)
//! starts the editor on the built-in demo, renders until the animation is on screen, writes a
//! screenshot and exits 0; the image must not be blank, and a healthy start prints no `error:`
//! line (no XDG_RUNTIME_DIR, as in a bare X session). Needs `xvfb-run` (installed by `.ci/run`); without it the test is skipped,
//! unless `CI=true`.
// Helpers of the tests: a failed unwrap or expect is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::time::Duration;

#[test]
fn editor_starts_on_the_demo_and_writes_a_screenshot() {
    let have_xvfb = Command::new("sh").args(["-c", "command -v xvfb-run"]).output().is_ok_and(|o| o.status.success());
    if !have_xvfb {
        assert_ne!(std::env::var("CI").as_deref(), Ok("true"), "CI=true but xvfb-run is missing");
        eprintln!("skipped: xvfb-run is not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("shot.png");
    let stderr = dir.path().join("stderr.txt");
    let mut child = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_chad"))
        .arg("--screenshot")
        .arg(&shot)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("NODEVICE_SELECT")
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .expect("start xvfb-run");
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            panic!("the editor did not exit within 240 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let printed = std::fs::read_to_string(&stderr).unwrap();
    assert!(status.success(), "chad --screenshot failed: {status}\n{printed}");
    let errors: Vec<&str> = printed.lines().filter(|l| l.trim_start().to_lowercase().starts_with("error")).collect();
    assert!(errors.is_empty(), "a healthy start printed errors:\n{}", errors.join("\n"));
    let img = image::open(&shot).expect("a PNG screenshot").to_rgb8();
    assert!(img.width() >= 800 && img.height() >= 500, "{}x{}", img.width(), img.height());
    // Not blank: many distinct colours (the demo's face), not one background.
    let mut colours: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 1000, "the screenshot looks blank ({} colours)", colours.len());
}

/// An X server of our own (so the editor itself, not a wrapper script, is the child we kill).
struct Xvfb(std::process::Child, String);

impl Xvfb {
    fn start() -> Self {
        use std::io::BufRead;
        let mut child = Command::new("Xvfb")
            .args(["-displayfd", "1", "-screen", "0", "1280x800x24", "-nolisten", "tcp"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("start Xvfb");
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        Xvfb(child, format!(":{}", line.trim()))
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn an_autosave_survives_kill_9_and_the_restarted_editor_opens_it() {
    let have_xvfb = Command::new("sh").args(["-c", "command -v Xvfb"]).output().is_ok_and(|o| o.status.success());
    if !have_xvfb {
        assert_ne!(std::env::var("CI").as_deref(), Ok("true"), "CI=true but Xvfb is missing");
        eprintln!("skipped: Xvfb is not installed");
        return;
    }
    let x = Xvfb::start();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("config");
    // The λ bench edits the document (detail transfer, λ flipped every 15 frames) for as long
    // as it runs; the editor autosaves 20 s after the first edit.
    let mut editor = Command::new(env!("CARGO_BIN_EXE_chad"))
        .args(["--bench", "lambda", "--bench-frames", "1000000", "--no-vsync", "--config-dir"])
        .arg(&config)
        .env("DISPLAY", &x.1)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start the editor");
    let autosave = config.join("autosave.chad");
    let t0 = std::time::Instant::now();
    while !autosave.exists() {
        assert!(t0.elapsed() < Duration::from_secs(150), "no autosave within 150 s");
        assert!(editor.try_wait().unwrap().is_none(), "the editor exited before autosaving");
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_millis(300));
    // kill -9: no chance to clean up or save anything more.
    editor.kill().unwrap();
    let _ = editor.wait();
    let recovered = chad::project::Project::load(&autosave).expect("the autosave loads after kill -9");
    assert_eq!(recovered.synthesis.method, chad::inbetween::Method::Detail, "the edit is in the autosave");
    let keys: Vec<(u32, u32)> = recovered.keys.iter().map(|k| (k.time, k.source_frame)).collect();
    let demo: Vec<(u32, u32)> = chad::editor::demo_project().keys.iter().map(|k| (k.time, k.source_frame)).collect();
    assert_eq!(keys, demo, "the autosave has the document's keys");
    assert!(recovered.source.is_absolute() && recovered.source.exists(), "the autosave's clip resolves: {}", recovered.source.display());
    // A restarted editor opens the recovered project and renders it.
    let shot = dir.path().join("shot.png");
    let status = Command::new(env!("CARGO_BIN_EXE_chad"))
        .arg(&autosave)
        .arg("--screenshot")
        .arg(&shot)
        .arg("--config-dir")
        .arg(&config)
        .env("DISPLAY", &x.1)
        .env_remove("WAYLAND_DISPLAY")
        .stderr(std::process::Stdio::null())
        .status()
        .expect("restart the editor");
    assert!(status.success() && shot.exists(), "the restarted editor did not open the autosave: {status}");
}
