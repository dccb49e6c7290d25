//! A real window under Xvfb: `chad --screenshot` (the README's usage line, no subcommand)
//! starts the editor on the built-in demo, renders until the animation is on screen, writes a
//! screenshot and exits 0; the image must not be blank, and a healthy start prints no `error:`
//! line (no XDG_RUNTIME_DIR, as in a bare X session). Needs `xvfb-run` (installed by `.ci/run`); without it the test is skipped,
//! unless `CI=true`.
// Helpers of the tests: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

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
