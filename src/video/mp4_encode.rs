//! MP4 encoding (H.264, yuv420p, a given frame rate) through an ffmpeg child process: the
//! frames are piped to it as raw RGB, it writes a temporary file beside the target
//! ([`crate::fs::TempPath`]), which replaces the target only when ffmpeg succeeded, so a failed
//! or cancelled encode leaves nothing behind. Without ffmpeg the error names the fix.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::fs::{FsError, TempPath};

/// Why an MP4 could not be written.
#[derive(Debug, thiserror::Error)]
pub enum Mp4Error {
    #[error("MP4 export needs ffmpeg, and `{program}` cannot be started: install ffmpeg (e.g. `apt-get install ffmpeg`), point $CHAD_FFMPEG at it, or untick MP4")]
    NoFfmpeg { program: String },
    #[error("ffmpeg failed to write {}: {why}", path.display())]
    Failed { path: PathBuf, why: String },
    #[error(transparent)]
    Fs(#[from] FsError),
    #[error("cancelled")]
    Cancelled,
}

/// Encodes `frames` (interleaved RGB8, `width × height` each) as an H.264 MP4 at `fps` into
/// `path` with the ffmpeg `program` ([`super::ffmpeg_program`] names the one to use). yuv420p
/// needs even sides: an odd one is padded by a pixel of the edge's colour. `keep_going` is
/// asked before every frame.
///
/// # Errors
/// [`Mp4Error::NoFfmpeg`] without ffmpeg, [`Mp4Error::Failed`] with ffmpeg's last words,
/// [`Mp4Error::Cancelled`] when `keep_going` said no.
pub fn write_mp4(
    program: &str,
    frames: impl IntoIterator<Item = Vec<u8>>,
    (width, height): (usize, usize),
    fps: f32,
    path: &Path,
    keep_going: &dyn Fn() -> bool,
) -> Result<(), Mp4Error> {
    if !super::ffmpeg_available(program) {
        return Err(Mp4Error::NoFfmpeg { program: program.to_string() });
    }
    let tmp = TempPath::beside(path)?;
    let failed = |why: String| Mp4Error::Failed { path: path.to_path_buf(), why };
    let mut child = Command::new(program)
        .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
        .arg(format!("{width}x{height}"))
        .arg("-r")
        .arg(format!("{fps}"))
        .args(["-i", "-"])
        .args(even_sides(width, height))
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4"])
        .arg(tmp.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| failed(e.to_string()))?;
    let fed = (|| -> Result<(), Mp4Error> {
        let mut stdin = child.stdin.take().ok_or_else(|| failed("no input pipe".into()))?;
        for rgb in frames {
            if !keep_going() {
                return Err(Mp4Error::Cancelled);
            }
            stdin.write_all(&rgb).map_err(|e| failed(format!("writing frames: {e}")))?;
        }
        Ok(())
    })();
    if fed.is_err() {
        let _ = child.kill();
    }
    let out = child.wait_with_output().map_err(|e| failed(e.to_string()));
    fed?;
    let out = out?;
    if !out.status.success() {
        let why = String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("no message").to_string();
        return Err(failed(format!("{} ({why})", out.status)));
    }
    Ok(tmp.persist()?)
}

/// The filter that pads an odd side by one pixel smeared from the edge (yuv420p halves both
/// sides), or none when both are even.
fn even_sides(width: usize, height: usize) -> Vec<String> {
    let (right, bottom) = (width % 2, height % 2);
    if right == 0 && bottom == 0 {
        return Vec::new();
    }
    vec!["-vf".into(), format!("pad=ceil(iw/2)*2:ceil(ih/2)*2,fillborders=mode=smear:right={right}:bottom={bottom}")]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_ffmpeg_the_error_names_the_fix_and_no_file_is_left() {
        let frames = vec![vec![128u8; 3 * 32 * 32]; 3];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mp4");
        let err = write_mp4("/nonexistent/ffmpeg", frames, (32, 32), 12.0, &path, &|| true).unwrap_err();
        assert!(err.to_string().contains("install ffmpeg"), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn an_mp4_is_h264_yuv420p_at_the_frame_rate_with_every_frame() {
        let program = super::super::ffmpeg_program();
        if !super::super::ffmpeg_available(&program) {
            assert_ne!(std::env::var("CI").as_deref(), Ok("true"), "CI=true but ffmpeg is missing");
            eprintln!("skipped: no ffmpeg");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mp4");
        // A bar moving across 10 frames.
        let res = 32;
        let frames: Vec<Vec<u8>> =
            (0..10).map(|k| (0..3 * res * 24).map(|q| if (q / 3 % res) / 3 == k { 230 } else { 25 }).collect()).collect();
        write_mp4(&program, frames.clone(), (res, 24), 12.0, &path, &|| true).unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "a temporary file was left");
        let probe = Command::new(program.replace("ffmpeg", "ffprobe"))
            .args(["-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries"])
            .arg("stream=codec_name,pix_fmt,r_frame_rate,nb_read_frames,width,height")
            .args(["-of", "default=noprint_wrappers=1"])
            .arg(&path)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&probe.stdout);
        for want in ["codec_name=h264", "pix_fmt=yuv420p", "r_frame_rate=12/1", "nb_read_frames=10", "width=32", "height=24"] {
            assert!(text.contains(want), "{want} missing in:\n{text}");
        }
        // Odd sides are padded by a pixel (yuv420p halves both).
        let odd = dir.path().join("odd.mp4");
        write_mp4(&program, vec![vec![90u8; 3 * 33 * 25]; 2], (33, 25), 12.0, &odd, &|| true).unwrap();
        let probe = Command::new(program.replace("ffmpeg", "ffprobe"))
            .args(["-v", "error", "-show_entries", "stream=width,height", "-of", "csv=p=0"])
            .arg(&odd)
            .output()
            .unwrap();
        assert_eq!(String::from_utf8_lossy(&probe.stdout).trim(), "34,26");
        std::fs::remove_file(&odd).unwrap();
        // A cancel before the first frame, or one halfway, leaves nothing new.
        let other = dir.path().join("b.mp4");
        assert!(matches!(write_mp4(&program, frames.clone(), (res, 24), 12.0, &other, &|| false), Err(Mp4Error::Cancelled)));
        let asked = std::sync::atomic::AtomicUsize::new(0);
        let halfway = || asked.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < 5;
        assert!(matches!(write_mp4(&program, frames, (res, 24), 12.0, &other, &halfway), Err(Mp4Error::Cancelled)));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
