//! MP4 export (H.264, yuv420p, the project's frame rate) through an ffmpeg child process: the
//! frames are piped to it as raw RGB, it writes a temporary file beside the target, and the
//! file is renamed into place only when ffmpeg succeeded, so a failed or cancelled export
//! leaves nothing behind. Without ffmpeg the error names the fix.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use super::{Cancel, JobError};
use crate::pixels::Rgba;

/// Why an MP4 could not be written.
#[derive(Debug, thiserror::Error)]
pub enum Mp4Error {
    #[error("MP4 export needs ffmpeg, and `{program}` cannot be started: install ffmpeg (e.g. `apt-get install ffmpeg`), point $CHAD_FFMPEG at it, or untick MP4")]
    NoFfmpeg { program: String },
    #[error("ffmpeg failed to write {}: {why}", path.display())]
    Failed { path: PathBuf, why: String },
}

/// Encodes `frames` (planar f32, `res × res`) as an H.264 MP4 at `fps` into `path`.
///
/// # Errors
/// [`Mp4Error::NoFfmpeg`] without ffmpeg, [`Mp4Error::Failed`] with ffmpeg's last words,
/// [`JobError::Cancelled`] when `cancel` is set between frames.
pub fn write_mp4(frames: &[Vec<f32>], res: usize, fps: f32, path: &Path, cancel: &Cancel) -> Result<(), JobError> {
    encode(&crate::video::ffmpeg_program(), frames, res, fps, path, cancel)
}

/// [`write_mp4`] with the ffmpeg program named.
fn encode(program: &str, frames: &[Vec<f32>], res: usize, fps: f32, path: &Path, cancel: &Cancel) -> Result<(), JobError> {
    if !crate::video::ffmpeg_available(program) {
        return Err(Mp4Error::NoFfmpeg { program: program.to_string() }.into());
    }
    let tmp = path.with_extension(format!("mp4.tmp-{}", std::process::id()));
    let failed = |why: String| -> JobError { Mp4Error::Failed { path: path.to_path_buf(), why }.into() };
    let mut child = Command::new(program)
        .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
        .arg(format!("{res}x{res}"))
        .arg("-r")
        .arg(format!("{fps}"))
        .args(["-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4"])
        .arg(&tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| failed(e.to_string()))?;
    let fed = (|| -> Result<(), JobError> {
        let mut stdin = child.stdin.take().ok_or_else(|| failed("no input pipe".into()))?;
        for f in frames {
            if cancel.is_cancelled() {
                return Err(JobError::Cancelled);
            }
            let rgba = Rgba::from_planar(f, res);
            let rgb: Vec<u8> = rgba.pixels.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
            stdin.write_all(&rgb).map_err(|e| failed(format!("writing frames: {e}")))?;
        }
        Ok(())
    })();
    if fed.is_err() {
        let _ = child.kill();
    }
    let out = child.wait_with_output().map_err(|e| failed(e.to_string()));
    let done = fed.and_then(|()| {
        let out = out?;
        if out.status.success() {
            Ok(())
        } else {
            let why = String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("no message").to_string();
            Err(failed(format!("{} ({why})", out.status)))
        }
    });
    match done.and_then(|()| std::fs::rename(&tmp, path).map_err(|e| failed(format!("renaming into place: {e}")))) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_ffmpeg_the_error_names_the_fix_and_no_file_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mp4");
        let frames = vec![vec![0.5f32; 3 * 32 * 32]; 3];
        let err = encode("/nonexistent/ffmpeg", &frames, 32, 12.0, &path, &Cancel::default()).unwrap_err();
        assert!(err.to_string().contains("install ffmpeg"), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn an_mp4_is_h264_yuv420p_at_the_frame_rate_with_every_frame() {
        let program = crate::video::ffmpeg_program();
        if !crate::video::ffmpeg_available(&program) {
            assert_ne!(std::env::var("CI").as_deref(), Ok("true"), "CI=true but ffmpeg is missing");
            eprintln!("skipped: no ffmpeg");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mp4");
        // A bar moving across 10 frames.
        let res = 32;
        let frames: Vec<Vec<f32>> =
            (0..10).map(|k| (0..3 * res * res).map(|q| if (q % res) / 3 == k { 0.9 } else { 0.1 }).collect()).collect();
        encode(&program, &frames, res, 12.0, &path, &Cancel::default()).unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "a temporary file was left");
        let probe = Command::new(program.replace("ffmpeg", "ffprobe"))
            .args(["-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries"])
            .arg("stream=codec_name,pix_fmt,r_frame_rate,nb_read_frames,width")
            .args(["-of", "default=noprint_wrappers=1"])
            .arg(&path)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&probe.stdout);
        for want in ["codec_name=h264", "pix_fmt=yuv420p", "r_frame_rate=12/1", "nb_read_frames=10", "width=32"] {
            assert!(text.contains(want), "{want} missing in:\n{text}");
        }
        // A cancel before the first frame leaves nothing.
        let cancel = Cancel::default();
        cancel.cancel();
        let other = dir.path().join("b.mp4");
        assert!(matches!(encode(&program, &frames, res, 12.0, &other, &cancel), Err(JobError::Cancelled)));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
