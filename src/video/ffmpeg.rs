//! Reader for every other container/codec, through the external `ffmpeg`
//! program (looked up as `$CHAD_FFMPEG`, else `ffmpeg` on PATH).
//!
//! ffmpeg writes the frames to a pipe as binary PPM (`-c:v ppm`), which is
//! self-describing: each frame carries its own size, so rotation metadata or
//! odd sample aspect ratios cannot make us misread the stream. `ffprobe` (next
//! to the ffmpeg program) is asked, best effort, for fps and frame count.

use std::io::{BufReader, Read};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::thread::JoinHandle;

use super::error::VideoError;
use super::orient::Orientation;
use super::source::{FrameSource, SourceFrame, SourceInfo, SourceKind};

/// The ffmpeg program to run: `$CHAD_FFMPEG` if set, else `ffmpeg`.
pub fn ffmpeg_program() -> String {
    std::env::var("CHAD_FFMPEG").ok().filter(|s| !s.is_empty()).unwrap_or_else(|| "ffmpeg".to_string())
}

/// Whether `program` can be started (runs `program -version`).
pub fn ffmpeg_available(program: &str) -> bool {
    Command::new(program).arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

/// Frames decoded by an ffmpeg child process, numbered from 0.
pub struct FfmpegSource {
    info: SourceInfo,
    child: Child,
    stdout: BufReader<ChildStdout>,
    stderr: Option<JoinHandle<String>>,
    first: Option<image::RgbImage>,
    next: u32,
    done: bool,
}

impl FfmpegSource {
    /// Starts ffmpeg on `path` and reads the first frame (to learn the size).
    /// `what` names the format in the "ffmpeg missing" error.
    pub fn open(path: &Path, program: &str, what: &str) -> Result<Self, VideoError> {
        let probed = probe(program, path);
        // A variable-rate stream is laid at its regular rate, each frame the picture shown then
        // (as the built-in MP4 reader does): ffmpeg repeats and drops to that rate.
        let grid: Vec<String> = match (probed.variable_rate, &probed.regular) {
            (Some(_), Some(rate)) => vec!["-vsync".into(), "cfr".into(), "-r".into(), rate.clone()],
            _ => Vec::new(),
        };
        let mut child = Command::new(program)
            .args(["-nostdin", "-hide_banner", "-loglevel", "error", "-i"])
            .arg(path)
            .args(["-map", "0:v:0"])
            .args(&grid)
            .args(["-f", "image2pipe", "-c:v", "ppm", "-pix_fmt", "rgb24", "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound | std::io::ErrorKind::PermissionDenied => {
                    VideoError::FfmpegMissing { path: path.to_path_buf(), what: what.to_string(), program: program.to_string() }
                }
                _ => VideoError::io(path, e),
            })?;
        let stdout = child.stdout.take().map(BufReader::new);
        let stderr = child.stderr.take().map(|mut err| {
            std::thread::spawn(move || {
                let mut s = String::new();
                let _ = err.read_to_string(&mut s);
                s
            })
        });
        let Some(stdout) = stdout else {
            return Err(VideoError::corrupt(path, None, "could not read ffmpeg's output"));
        };
        let mut src = Self {
            info: SourceInfo {
                orientation: probed.orientation,
                variable_rate: probed.variable_rate,
                ..SourceInfo::whole(path.to_path_buf(), SourceKind::Ffmpeg, (0, 0), probed.frame_count, probed.fps)
            },
            child,
            stdout,
            stderr,
            first: None,
            next: 0,
            done: false,
        };
        match src.read_ppm()? {
            Some(img) => {
                src.info.width = img.width();
                src.info.height = img.height();
                src.first = Some(img);
                Ok(src)
            }
            None => Err(VideoError::FfmpegFailed { path: path.to_path_buf(), message: "no video frames came out".to_string() }),
        }
    }

    /// Ends the child and turns its exit status / stderr into an error, if any.
    fn finish(&mut self) -> Result<(), VideoError> {
        self.done = true;
        let status = self.child.wait().map_err(|e| VideoError::io(&self.info.path, e))?;
        let err = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        if status.success() {
            return Ok(());
        }
        let tail: Vec<&str> = err.lines().rev().take(4).collect();
        let message = tail.into_iter().rev().collect::<Vec<_>>().join(" / ");
        Err(VideoError::FfmpegFailed {
            path: self.info.path.clone(),
            message: if message.is_empty() { format!("ffmpeg exited with {status}") } else { message },
        })
    }

    /// Reads one binary PPM (P6, maxval 255) frame; `None` at a clean end.
    fn read_ppm(&mut self) -> Result<Option<image::RgbImage>, VideoError> {
        let mut magic = [0u8; 2];
        match read_full(&mut self.stdout, &mut magic) {
            Ok(0) => {
                self.finish()?;
                return Ok(None);
            }
            Ok(2) if &magic == b"P6" => {}
            Ok(_) => {
                self.finish()?;
                return Err(self.bad("unexpected data in ffmpeg's output"));
            }
            Err(e) => return Err(VideoError::io(&self.info.path, e)),
        }
        let w = self.header_number()?;
        let h = self.header_number()?;
        let maxval = self.header_number()?;
        if maxval != 255 || w == 0 || h == 0 {
            return Err(self.bad("unexpected PPM header from ffmpeg"));
        }
        let mut buf = vec![0u8; w as usize * h as usize * 3];
        match read_full(&mut self.stdout, &mut buf) {
            Ok(n) if n == buf.len() => {}
            Ok(_) => {
                self.finish()?;
                return Err(self.bad("ffmpeg's output ended inside a frame"));
            }
            Err(e) => return Err(VideoError::io(&self.info.path, e)),
        }
        Ok(image::RgbImage::from_raw(w, h, buf))
    }

    /// One decimal header field, skipping whitespace and comments before it
    /// and consuming the single whitespace byte after it.
    fn header_number(&mut self) -> Result<u32, VideoError> {
        let mut value: Option<u32> = None;
        let mut b = [0u8; 1];
        loop {
            if read_full(&mut self.stdout, &mut b).map_err(|e| VideoError::io(&self.info.path, e))? == 0 {
                return Err(self.bad("ffmpeg's output ended inside a frame header"));
            }
            match (b[0], value) {
                (b'#', None) => while read_full(&mut self.stdout, &mut b).unwrap_or(0) == 1 && b[0] != b'\n' {},
                (c, None) if c.is_ascii_whitespace() => {}
                (c, v) if c.is_ascii_digit() => {
                    let d = u32::from(c - b'0');
                    value = Some(v.unwrap_or(0).saturating_mul(10).saturating_add(d));
                }
                (c, Some(v)) if c.is_ascii_whitespace() => return Ok(v),
                _ => return Err(self.bad("malformed PPM header from ffmpeg")),
            }
        }
    }

    fn bad(&self, reason: &str) -> VideoError {
        VideoError::corrupt(&self.info.path, Some(self.next), reason)
    }
}

fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The ffprobe next to `program` (same folder, same naming).
fn ffprobe_for(program: &str) -> String {
    match program.rfind("ffmpeg") {
        Some(i) => format!("{}ffprobe{}", &program[..i], &program[i + 6..]),
        None => "ffprobe".to_string(),
    }
}

/// What ffprobe says of the first video stream, best effort (all unknown without ffprobe).
#[derive(Debug, Default, PartialEq)]
struct Probed {
    /// The regular rate (a variable-rate stream's grid) or, at a constant rate, the mean.
    fps: Option<f64>,
    /// Pictures in the stream (unknown for a variable-rate one: its grid's count differs).
    frame_count: Option<usize>,
    /// The regular rate as ffprobe writes it (`30000/1001`), for ffmpeg's `-r`.
    regular: Option<String>,
    /// The mean rate, where it differs from the regular one by more than 2 %.
    variable_rate: Option<f64>,
    /// The turn ffmpeg applies on decoding (it turns the pictures itself: `-autorotate` is on
    /// by default), from the stream's display matrix or its older `rotate` tag.
    orientation: Orientation,
}

fn probe(program: &str, path: &Path) -> Probed {
    let out = Command::new(ffprobe_for(program))
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .args(["stream=r_frame_rate,avg_frame_rate,nb_frames:stream_tags=rotate:stream_side_data=rotation"])
        .args(["-of", "default=noprint_wrappers=1"])
        .arg(path)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output();
    match out {
        Ok(out) => parse_probe(&String::from_utf8_lossy(&out.stdout)),
        Err(_) => Probed::default(),
    }
}

fn parse_probe(text: &str) -> Probed {
    let mut p = Probed::default();
    let mut regular = None;
    for line in text.lines() {
        if let Some(v) = line.strip_prefix("avg_frame_rate=") {
            p.fps = parse_rate(v);
        } else if let Some(v) = line.strip_prefix("r_frame_rate=") {
            regular = parse_rate(v).map(|r| (r, v.trim().to_string()));
        } else if let Some(v) = line.strip_prefix("nb_frames=") {
            p.frame_count = v.trim().parse().ok();
        } else if let Some(v) = line.strip_prefix("rotation=") {
            // The display matrix's angle, counter-clockwise.
            if let Ok(deg) = v.trim().parse::<f64>() {
                p.orientation = Orientation::new(-deg, false);
            }
        } else if let Some(v) = line.strip_prefix("TAG:rotate=") {
            // The older tag, clockwise; the matrix wins where both are given.
            if let (Ok(deg), true) = (v.trim().parse::<f64>(), p.orientation.is_upright()) {
                p.orientation = Orientation::new(deg, false);
            }
        }
    }
    if let (Some(mean), Some((rate, text))) = (p.fps, regular) {
        if (rate - mean).abs() > 0.02 * rate {
            (p.fps, p.variable_rate, p.frame_count) = (Some(rate), Some(mean), None);
        }
        p.regular = Some(text);
    }
    p
}

fn parse_rate(v: &str) -> Option<f64> {
    let (n, d) = v.trim().split_once('/')?;
    let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
    (n > 0.0 && d > 0.0).then(|| n / d)
}

impl FrameSource for FfmpegSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError> {
        let image = match self.first.take() {
            Some(img) => img,
            None if self.done => return Ok(None),
            None => match self.read_ppm()? {
                Some(img) => img,
                None => return Ok(None),
            },
        };
        let number = self.next;
        self.next += 1;
        Ok(Some(SourceFrame { number, image }))
    }
}

impl Drop for FfmpegSource {
    fn drop(&mut self) {
        if !self.done {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ffprobe_name_follows_ffmpeg() {
        assert_eq!(ffprobe_for("ffmpeg"), "ffprobe");
        assert_eq!(ffprobe_for("/opt/bin/ffmpeg-6"), "/opt/bin/ffprobe-6");
        assert_eq!(parse_rate("25/1"), Some(25.0));
        assert_eq!(parse_rate("0/0"), None);
    }

    #[test]
    fn ffprobes_rotation_is_read_from_the_matrix_or_the_tag() {
        let p = parse_probe("r_frame_rate=30/1\navg_frame_rate=30/1\nnb_frames=12\nrotation=-90\n");
        let regular = Some("30/1".to_string());
        assert_eq!(
            p,
            Probed { fps: Some(30.0), frame_count: Some(12), regular, variable_rate: None, orientation: Orientation::new(90.0, false) }
        );
        // A variable rate: the regular one is the grid's, the mean is said.
        let p = parse_probe("r_frame_rate=10/1\navg_frame_rate=80/11\nnb_frames=8\n");
        assert_eq!((p.fps, p.variable_rate, p.frame_count), (Some(10.0), Some(80.0 / 11.0), None));
        assert_eq!(parse_probe("TAG:rotate=270\n").orientation.degrees(), 270);
        assert_eq!(parse_probe("rotation=180\nTAG:rotate=90\n").orientation.degrees(), 180);
        assert!(parse_probe("nb_frames=N/A\n").orientation.is_upright());
    }

    #[test]
    fn missing_program_is_reported() {
        let f = std::env::temp_dir().join("chad_ffmpeg_missing_test.webm");
        let _ = std::fs::write(&f, b"not really webm");
        match FfmpegSource::open(&f, "/nonexistent/ffmpeg", ".webm") {
            Err(VideoError::FfmpegMissing { program, .. }) => assert_eq!(program, "/nonexistent/ffmpeg"),
            Err(e) => panic!("wrong error {e}"),
            Ok(_) => panic!("should fail"),
        }
        let _ = std::fs::remove_file(&f);
    }
}
