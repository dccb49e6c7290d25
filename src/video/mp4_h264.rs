//! In-process MP4/H.264 reader: the `mp4` crate demuxes, OpenH264 (bundled
//! source, no system libraries) decodes.
//!
//! MP4 stores H.264 as AVCC (each NAL unit prefixed by its length, SPS/PPS in
//! the `avcC` box); OpenH264 wants Annex-B (start codes, parameter sets
//! in-band), so every sample is rewritten on the way in, with SPS/PPS put in
//! front of each sync sample.
//!
//! Frame order: samples are fed in decode order; OpenH264 (with automatic
//! flushing off) keeps its own POC-based reorder buffer and hands pictures back
//! in *presentation* order, some samples late, the rest on the final flush.
//! Checked against ffmpeg on the B-frame fixture (I P B B, decode order
//! 0 3 1 2 ...) and on all 1337 frames of the demo. Automatic flushing must stay
//! off: it would pull a P picture out of the buffer before the B pictures that
//! precede it. The sample tables are still read for each sample's display
//! index, so a decode error names the frame the user would see.
//!
//! A file cut short inside its sample data (`mdat`) still opens: the sample tables say where
//! each sample's bytes lie, and a sample that ends past the end of the file is gone. The frames
//! shown before the first such sample (in presentation order) are handed out, and
//! [`SourceInfo::truncation`] says how many of how many; no decoding is needed to know.

use std::collections::VecDeque;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use mp4::Mp4Reader;
use openh264::decoder::{Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;
use openh264::OpenH264API;

use super::error::VideoError;
use super::mp4_tables::{clean_starts, presentation_times, profile_name, read_sample, readable_part, sample_ends, DECODED_PROFILES};
use super::orient::Orientation;
use super::source::{FrameSource, SourceFrame, SourceInfo, SourceKind, Truncation};
use super::timing;

/// Why an MP4 could not be opened in-process.
pub(crate) enum OpenError {
    /// A valid MP4 whose video the built-in decoder does not read (the codec and profile are
    /// named: "HEVC/H.265 video in an MP4", "H.264 High 10 (profile 110) video"): try ffmpeg.
    NotH264(String),
    /// Anything else.
    Video(VideoError),
}

impl From<VideoError> for OpenError {
    fn from(e: VideoError) -> Self {
        OpenError::Video(e)
    }
}

/// Frames of the first H.264 video track of an MP4 file, numbered from 0 in
/// presentation order.
pub struct Mp4Source {
    info: SourceInfo,
    reader: Mp4Reader<BufReader<File>>,
    track_id: u32,
    sample_count: u32,
    /// Samples wholly inside the file, in decode order (all of them unless it was cut short).
    readable_samples: u32,
    /// Frames handed out: those whose samples are all among the readable ones.
    readable_frames: u32,
    length_size: usize,
    /// SPS and PPS from `avcC`, already in Annex-B form.
    params: Vec<u8>,
    /// Decode index -> presentation index (for error messages).
    rank: Vec<u32>,
    decoder: Decoder,
    /// 1-based id of the next sample to feed.
    next_sample: u32,
    /// Pictures received from the decoder so far.
    received: usize,
    /// Decoded pictures not yet handed out, in presentation order.
    pending: VecDeque<image::RgbImage>,
    /// Presentation index of the next picture to hand out.
    next_picture: u32,
    /// Where the rate varies, how many frames each picture fills ([`timing`]).
    grid: Option<timing::Grid>,
    /// A picture still to be handed out again, and how many more times.
    held: Option<(image::RgbImage, u32)>,
    /// The number of the next frame handed out.
    next_number: u32,
    flushed: bool,
    annexb: Vec<u8>,
    /// Decode indices where decoding can start afresh ([`clean_starts`]).
    starts: Vec<u32>,
}

fn find_video_track(path: &Path, reader: &Mp4Reader<BufReader<File>>) -> Result<u32, OpenError> {
    let mut other = None;
    let mut ids: Vec<u32> = reader.tracks().keys().copied().collect();
    ids.sort_unstable();
    for id in ids {
        let Some(track) = reader.tracks().get(&id) else {
            continue;
        };
        let stsd = &track.trak.mdia.minf.stbl.stsd;
        if stsd.avc1.is_some() {
            return Ok(id);
        }
        if stsd.hev1.is_some() {
            other.get_or_insert("HEVC/H.265 video in an MP4");
        } else if stsd.vp09.is_some() {
            other.get_or_insert("VP9 video in an MP4");
        } else if track.trak.mdia.hdlr.handler_type.to_string() == "vide" {
            other.get_or_insert("a non-H.264 video track in an MP4");
        }
    }
    match other {
        Some(what) => Err(OpenError::NotH264(what.to_string())),
        None => Err(VideoError::corrupt(path, None, "the file has no video track").into()),
    }
}

/// The stream's parameter sets (SPS, then PPS) in Annex B form, for the decoder ahead of the
/// first sample.
fn annex_b<'a>(nals: impl Iterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut params = Vec::new();
    for nal in nals {
        params.extend_from_slice(&[0, 0, 0, 1]);
        params.extend_from_slice(nal);
    }
    params
}

/// The samples in presentation order (by time, ties in decode order), and each sample's place
/// in it.
fn presentation_order(times: &[i64]) -> (Vec<usize>, Vec<u32>) {
    let mut order: Vec<usize> = (0..times.len()).collect();
    order.sort_by_key(|&i| (times[i], i));
    let mut rank = vec![0u32; times.len()];
    for (r, &i) in order.iter().enumerate() {
        rank[i] = r as u32;
    }
    (order, rank)
}

/// A sample larger than the file is a damaged size table (the parser would allocate it).
fn check_sample_sizes(path: &Path, (common, each): (u32, &[u32]), size: u64) -> Result<(), VideoError> {
    if u64::from(common) > size || each.iter().any(|&s| u64::from(s) > size) {
        return Err(VideoError::corrupt(path, None, "the MP4's sample-size table names samples larger than the file"));
    }
    Ok(())
}

/// OpenH264, asked to hold pictures back until they are due rather than flush after each.
fn start_decoder(path: &Path) -> Result<Decoder, VideoError> {
    Decoder::with_api_config(OpenH264API::from_source(), DecoderConfig::new().flush_after_decode(Flush::NoFlush))
        .map_err(|e| VideoError::corrupt(path, None, format!("cannot start the H.264 decoder: {e}")))
}

/// The MP4's boxes up to its sample data (up to `cut`, where a box tree was cut short), and
/// the file's size.
fn read_header(path: &Path, cut: Option<u64>) -> Result<(Mp4Reader<BufReader<File>>, u64), VideoError> {
    let truncated = || VideoError::Truncated { path: path.to_path_buf(), ffmpeg_tried: false };
    let file = File::open(path).map_err(|e| VideoError::io(path, e))?;
    let size = file.metadata().map_err(|e| VideoError::io(path, e))?.len();
    // A file cut inside its sample data: the boxes before the cut box are whole.
    let reader = Mp4Reader::read_header(BufReader::new(file), cut.unwrap_or(size)).map_err(|e| match e {
        // A box whose size runs past the end of the file: the file was cut short.
        mp4::Error::InvalidData(why) if why.contains("larger size than it") => truncated(),
        // The movie box was to come after the cut.
        mp4::Error::BoxNotFound(_) if cut.is_some() => truncated(),
        e => VideoError::corrupt(path, None, format!("not a readable MP4 ({e})")),
    })?;
    Ok((reader, size))
}

impl Mp4Source {
    /// Parses the container and sets up the decoder; decodes nothing yet.
    pub(crate) fn open(path: &Path) -> Result<Self, OpenError> {
        // The parser below hangs on some damaged box trees: check them first.
        let cut = super::mp4_boxes::check_box_tree(path)?;
        let truncated = || VideoError::Truncated { path: path.to_path_buf(), ffmpeg_tried: false };
        let (mut reader, size) = read_header(path, cut)?;
        let track_id = find_video_track(path, &reader)?;
        let track = reader.tracks().get(&track_id).ok_or_else(|| VideoError::corrupt(path, None, "video track vanished"))?;
        let Some(avc1) = track.trak.mdia.minf.stbl.stsd.avc1.as_ref() else {
            return Err(OpenError::NotH264("a non-H.264 video track".into()));
        };
        let avcc = &avc1.avcc;
        let profile = avcc.sequence_parameter_sets.first().and_then(|sps| sps.bytes.get(1)).copied().unwrap_or(avcc.avc_profile_indication);
        if !DECODED_PROFILES.contains(&profile) {
            return Err(OpenError::NotH264(format!("H.264 {} video in an MP4", profile_name(profile))));
        }
        let m = &track.trak.tkhd.matrix;
        let orientation = Orientation::from_matrix(m.a, m.b, m.c, m.d);
        let params = annex_b(avcc.sequence_parameter_sets.iter().chain(&avcc.picture_parameter_sets).map(|n| n.bytes.as_slice()));
        let length_size = usize::from(avcc.length_size_minus_one & 3) + 1;
        let (width, height) = orientation.shown_size((u32::from(track.width()), u32::from(track.height())));
        let sample_count = track.sample_count();
        let stsz = &track.trak.mdia.minf.stbl.stsz;
        check_sample_sizes(path, (stsz.sample_size, &stsz.sample_sizes), size)?;
        let mdhd = &track.trak.mdia.mdhd;
        let fps = (mdhd.duration > 0 && mdhd.timescale > 0 && sample_count > 0)
            .then(|| f64::from(sample_count) * f64::from(mdhd.timescale) / mdhd.duration as f64);
        let timescale = f64::from(mdhd.timescale.max(1));
        let times = presentation_times(path, &mut reader, track_id, sample_count)?;
        let (order, rank) = presentation_order(&times);
        let (readable_samples, readable_frames) = match reader.tracks().get(&track_id).and_then(|t| sample_ends(t, sample_count)) {
            Some(ends) => readable_part(&ends, &rank, size),
            // Cut, and the tables cannot say where: nothing can be trusted to be there.
            None if cut.is_some() => return Err(truncated().into()),
            None => (sample_count, sample_count),
        };
        let sorted: Vec<i64> = order.iter().map(|&i| times[i]).collect();
        let grid = timing::grid(&sorted);
        // The frames an artist sees are the grid's where the rate varies.
        let frames = |pictures: u32| grid.as_ref().map_or(pictures as usize, |g| g.frames_before(pictures as usize));
        let truncation = (readable_frames < sample_count)
            .then_some(Truncation { readable: frames(readable_frames), promised: Some(frames(sample_count)) });
        let (fps, mean_fps) = match &grid {
            Some(g) => (Some(timescale / g.step), Some(timescale / g.mean_step)),
            None => (fps, None),
        };
        let starts = reader.tracks().get(&track_id).map_or_else(Vec::new, |t| clean_starts(t, &rank, readable_samples));
        let decoder = start_decoder(path)?;
        Ok(Self {
            info: SourceInfo {
                truncation,
                orientation,
                variable_rate: mean_fps,
                ..SourceInfo::whole(path.to_path_buf(), SourceKind::Mp4, (width, height), Some(frames(sample_count)), fps)
            },
            reader,
            track_id,
            sample_count,
            readable_samples,
            readable_frames,
            length_size,
            params,
            rank,
            decoder,
            next_sample: 1,
            received: 0,
            pending: VecDeque::new(),
            next_picture: 0,
            grid,
            held: None,
            next_number: 0,
            flushed: false,
            annexb: Vec::new(),
            starts,
        })
    }

    /// Decodes until the first picture is ready (or the readable frames are all out), so that
    /// a stream the decoder cannot read fails on opening, where another reader can be tried.
    pub(crate) fn prime(&mut self) -> Result<(), VideoError> {
        while self.pending.is_empty() && self.next_picture < self.readable_frames {
            if self.next_sample <= self.readable_samples {
                self.feed()?;
            } else if !self.flushed {
                self.flush()?;
            } else {
                break;
            }
        }
        Ok(())
    }

    /// `image` as the next frame.
    fn number(&mut self, image: image::RgbImage) -> SourceFrame {
        let number = self.next_number;
        self.next_number += 1;
        SourceFrame { number, image }
    }

    fn path(&self) -> PathBuf {
        self.info.path.clone()
    }

    /// Queues a decoded picture.
    fn store(&mut self, img: image::RgbImage) -> Result<(), VideoError> {
        self.received += 1;
        if self.received > self.sample_count as usize {
            return Err(VideoError::corrupt(
                &self.path(),
                None,
                format!("decoder produced more pictures than the {} samples", self.sample_count),
            ));
        }
        self.pending.push_back(img);
        Ok(())
    }

    /// Rewrites one AVCC sample as Annex-B into `self.annexb`.
    fn write_annexb(&mut self, data: &[u8], sync: bool, frame: u32) -> Result<(), VideoError> {
        self.annexb.clear();
        if sync {
            self.annexb.extend_from_slice(&self.params);
        }
        let ls = self.length_size;
        let mut pos = 0;
        while pos + ls <= data.len() {
            let len = data[pos..pos + ls].iter().fold(0usize, |acc, &b| (acc << 8) | usize::from(b));
            pos += ls;
            if pos + len > data.len() {
                return Err(VideoError::corrupt(&self.info.path, Some(frame), "NAL unit runs past the end of its sample"));
            }
            self.annexb.extend_from_slice(&[0, 0, 0, 1]);
            self.annexb.extend_from_slice(&data[pos..pos + len]);
            pos += len;
        }
        Ok(())
    }

    /// Feeds the next sample; stores the picture the decoder returns, if any.
    fn feed(&mut self) -> Result<(), VideoError> {
        let id = self.next_sample;
        self.next_sample += 1;
        let frame = self.rank.get(id as usize - 1).copied().unwrap_or(id - 1);
        let sample = match read_sample(&mut self.reader, self.track_id, id) {
            Ok(Some(s)) => s,
            Ok(None) => return Err(VideoError::corrupt(&self.path(), Some(frame), "sample missing")),
            Err(e) => return Err(VideoError::corrupt(&self.path(), Some(frame), e)),
        };
        self.write_annexb(&sample.bytes, sample.is_sync || id == 1, frame)?;
        let orientation = self.info.orientation;
        let decoded = self
            .decoder
            .decode(&self.annexb)
            .map_err(|e| VideoError::corrupt(&self.info.path, Some(frame), format!("H.264: {e}")))?
            .map(|yuv| orientation.apply(yuv_to_rgb(&yuv)));
        if let Some(img) = decoded {
            self.store(img)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), VideoError> {
        self.flushed = true;
        let orientation = self.info.orientation;
        let imgs: Vec<image::RgbImage> = self
            .decoder
            .flush_remaining()
            .map_err(|e| VideoError::corrupt(&self.info.path, None, format!("H.264 flush: {e}")))?
            .iter()
            .map(|yuv| orientation.apply(yuv_to_rgb(yuv)))
            .collect();
        for img in imgs {
            self.store(img)?;
        }
        Ok(())
    }
}

fn yuv_to_rgb(yuv: &openh264::decoder::DecodedYUV<'_>) -> image::RgbImage {
    let (w, h) = yuv.dimensions();
    let mut buf = vec![0u8; w * h * 3];
    yuv.write_rgb8(&mut buf);
    image::RgbImage::from_raw(w as u32, h as u32, buf).unwrap_or_default()
}

impl FrameSource for Mp4Source {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    /// Starts decoding afresh at the last clean start at or before frame `number`, where that
    /// lies past every sample fed so far (at a constant rate; where it varies, frames and
    /// pictures differ and nothing is skipped).
    fn skip_to(&mut self, number: u32) -> Result<(), VideoError> {
        if self.grid.is_some() || self.held.is_some() {
            return Ok(());
        }
        let at = self.starts.partition_point(|&d| d <= number);
        let Some(&d) = at.checked_sub(1).and_then(|i| self.starts.get(i)) else { return Ok(()) };
        if d < self.next_sample || d >= self.readable_frames {
            return Ok(());
        }
        self.decoder = start_decoder(&self.info.path)?;
        self.pending.clear();
        (self.next_sample, self.received, self.next_picture, self.next_number, self.flushed) = (d + 1, d as usize, d, d, false);
        Ok(())
    }

    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError> {
        loop {
            if let Some((image, left)) = self.held.take() {
                if left > 1 {
                    self.held = Some((image.clone(), left - 1));
                }
                return Ok(Some(self.number(image)));
            }
            if let Some(image) = self.pending.pop_front() {
                let picture = self.next_picture as usize;
                self.next_picture += 1;
                match self.grid.as_ref().map_or(1, |g| g.repeats.get(picture).copied().unwrap_or(1)) {
                    0 => continue,
                    1 => return Ok(Some(self.number(image))),
                    n => {
                        self.held = Some((image.clone(), n - 1));
                        return Ok(Some(self.number(image)));
                    }
                }
            }
            if self.next_picture >= self.readable_frames {
                return Ok(None);
            }
            if self.next_sample <= self.readable_samples {
                self.feed()?;
            } else if !self.flushed {
                self.flush()?;
            } else {
                return Err(VideoError::corrupt(
                    &self.path(),
                    Some(self.next_number),
                    format!("the decoder returned only {} pictures for {} samples", self.received, self.readable_samples),
                ));
            }
        }
    }
}
