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

use mp4::{Mp4Reader, Mp4Track};
use openh264::decoder::{Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;
use openh264::OpenH264API;

use super::error::VideoError;
use super::source::{FrameSource, SourceFrame, SourceInfo, SourceKind, Truncation};

/// Why an MP4 could not be opened in-process.
pub(crate) enum OpenError {
    /// A valid MP4 whose video is not H.264 (the codec is named): try ffmpeg.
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
    next_out: u32,
    flushed: bool,
    annexb: Vec<u8>,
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

/// One sample through the `mp4` crate, whose reader panics on some inconsistent sample tables
/// (an `unwrap` on the sample's time, found by fuzzing): that panic becomes an error.
fn read_sample(reader: &mut Mp4Reader<BufReader<File>>, track: u32, id: u32) -> Result<Option<mp4::Mp4Sample>, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.read_sample(track, id)))
        .map_err(|_| "the MP4's sample tables disagree with each other".to_string())?
        .map_err(|e| e.to_string())
}

/// Presentation times (decode time + composition offset) of every sample,
/// computed from the `stts`/`ctts` tables, or by reading each sample's
/// metadata for fragmented files.
fn presentation_times(path: &Path, reader: &mut Mp4Reader<BufReader<File>>, id: u32, n: u32) -> Result<Vec<i64>, VideoError> {
    if let Some(times) = reader.tracks().get(&id).and_then(|t| table_times(t, n)) {
        return Ok(times);
    }
    (1..=n)
        .map(|s| match read_sample(reader, id, s) {
            Ok(Some(smp)) => Ok(smp.start_time as i64 + i64::from(smp.rendering_offset)),
            Ok(None) => Err(VideoError::corrupt(path, Some(s - 1), "sample missing")),
            Err(e) => Err(VideoError::corrupt(path, Some(s - 1), e)),
        })
        .collect()
}

/// Presentation times from `stts`/`ctts`, for non-fragmented files.
fn table_times(track: &Mp4Track, n: u32) -> Option<Vec<i64>> {
    let stbl = &track.trak.mdia.minf.stbl;
    let stts_total: u64 = stbl.stts.entries.iter().map(|e| u64::from(e.sample_count)).sum();
    if track.trafs.is_empty() && stts_total >= u64::from(n) {
        // Only the n samples there are: a damaged table may claim billions (found by fuzzing).
        let mut dts = Vec::with_capacity(n as usize);
        let mut t: i64 = 0;
        'entries: for e in &stbl.stts.entries {
            for _ in 0..e.sample_count {
                if dts.len() == n as usize {
                    break 'entries;
                }
                dts.push(t);
                t = t.saturating_add(i64::from(e.sample_delta));
            }
        }
        if let Some(ctts) = &stbl.ctts {
            let offsets = ctts.entries.iter().flat_map(|e| std::iter::repeat_n(i64::from(e.sample_offset), e.sample_count as usize));
            for (d, off) in dts.iter_mut().zip(offsets) {
                *d = d.saturating_add(off);
            }
        }
        return Some(dts);
    }
    None
}

/// Where each sample's bytes end in the file, in decode order, from the sample-to-chunk,
/// chunk-offset and sample-size tables (`None` for a fragmented file, or tables that do not
/// add up to `n` samples). Bounded by the tables' real lengths, whatever counts they claim.
fn sample_ends(track: &Mp4Track, n: u32) -> Option<Vec<u64>> {
    if !track.trafs.is_empty() {
        return None;
    }
    let stbl = &track.trak.mdia.minf.stbl;
    let chunks: Vec<u64> = match (&stbl.stco, &stbl.co64) {
        (Some(stco), _) => stco.entries.iter().map(|&o| u64::from(o)).collect(),
        (None, Some(co64)) => co64.entries.clone(),
        (None, None) => return None,
    };
    let stsz = &stbl.stsz;
    let size =
        |i: usize| if stsz.sample_size > 0 { Some(u64::from(stsz.sample_size)) } else { stsz.sample_sizes.get(i).map(|&s| u64::from(s)) };
    let n = n as usize;
    let mut ends = Vec::with_capacity(n.min(chunks.len().saturating_mul(64)));
    let entries = &stbl.stsc.entries;
    for (e, entry) in entries.iter().enumerate() {
        let last_chunk = entries.get(e + 1).map_or(chunks.len() as u64, |next| u64::from(next.first_chunk).saturating_sub(1));
        for chunk in u64::from(entry.first_chunk)..=last_chunk {
            let mut at = *chunks.get(usize::try_from(chunk.checked_sub(1)?).ok()?)?;
            for _ in 0..entry.samples_per_chunk {
                if ends.len() == n {
                    return Some(ends);
                }
                at = at.checked_add(size(ends.len())?)?;
                ends.push(at);
            }
        }
    }
    (ends.len() == n).then_some(ends)
}

/// How much of a file `file_len` bytes long can be read: the samples (decode order) before the
/// first one that ends past the end of the file, and the frames (presentation order) before
/// the first frame whose sample is not among them. `rank` maps decode to presentation index.
fn readable_part(ends: &[u64], rank: &[u32], file_len: u64) -> (u32, u32) {
    let samples = ends.iter().take_while(|&&end| end <= file_len).count();
    let frames = rank.iter().skip(samples).copied().min().map_or(rank.len(), |r| r as usize);
    (samples as u32, frames as u32)
}

impl Mp4Source {
    /// Parses the container and sets up the decoder; decodes nothing yet.
    pub(crate) fn open(path: &Path) -> Result<Self, OpenError> {
        // The parser below hangs on some damaged box trees: check them first.
        let cut = super::mp4_boxes::check_box_tree(path)?;
        let truncated = || VideoError::Truncated { path: path.to_path_buf(), ffmpeg_tried: false };
        let file = File::open(path).map_err(|e| VideoError::io(path, e))?;
        let size = file.metadata().map_err(|e| VideoError::io(path, e))?.len();
        // A file cut inside its sample data: the boxes before the cut box are whole.
        let mut reader = Mp4Reader::read_header(BufReader::new(file), cut.unwrap_or(size)).map_err(|e| match e {
            // A box whose size runs past the end of the file: the file was cut short.
            mp4::Error::InvalidData(why) if why.contains("larger size than it") => truncated(),
            // The movie box was to come after the cut.
            mp4::Error::BoxNotFound(_) if cut.is_some() => truncated(),
            e => VideoError::corrupt(path, None, format!("not a readable MP4 ({e})")),
        })?;
        let track_id = find_video_track(path, &reader)?;
        let track = reader.tracks().get(&track_id).ok_or_else(|| VideoError::corrupt(path, None, "video track vanished"))?;
        let Some(avc1) = track.trak.mdia.minf.stbl.stsd.avc1.as_ref() else {
            return Err(OpenError::NotH264("a non-H.264 video track".into()));
        };
        let avcc = &avc1.avcc;
        let mut params = Vec::new();
        for nal in avcc.sequence_parameter_sets.iter().chain(&avcc.picture_parameter_sets) {
            params.extend_from_slice(&[0, 0, 0, 1]);
            params.extend_from_slice(&nal.bytes);
        }
        let length_size = usize::from(avcc.length_size_minus_one & 3) + 1;
        let (width, height) = (u32::from(track.width()), u32::from(track.height()));
        let sample_count = track.sample_count();
        // A sample larger than the file is a damaged size table (the parser would allocate it).
        let stsz = &track.trak.mdia.minf.stbl.stsz;
        if u64::from(stsz.sample_size) > size || stsz.sample_sizes.iter().any(|&s| u64::from(s) > size) {
            return Err(VideoError::corrupt(path, None, "the MP4's sample-size table names samples larger than the file").into());
        }
        let mdhd = &track.trak.mdia.mdhd;
        let fps = (mdhd.duration > 0 && mdhd.timescale > 0 && sample_count > 0)
            .then(|| f64::from(sample_count) * f64::from(mdhd.timescale) / mdhd.duration as f64);
        let times = presentation_times(path, &mut reader, track_id, sample_count)?;
        let mut order: Vec<usize> = (0..times.len()).collect();
        order.sort_by_key(|&i| (times[i], i));
        let mut rank = vec![0u32; times.len()];
        for (r, &i) in order.iter().enumerate() {
            rank[i] = r as u32;
        }
        let (readable_samples, readable_frames) = match reader.tracks().get(&track_id).and_then(|t| sample_ends(t, sample_count)) {
            Some(ends) => readable_part(&ends, &rank, size),
            // Cut, and the tables cannot say where: nothing can be trusted to be there.
            None if cut.is_some() => return Err(truncated().into()),
            None => (sample_count, sample_count),
        };
        let truncation = (readable_frames < sample_count)
            .then_some(Truncation { readable: readable_frames as usize, promised: Some(sample_count as usize) });
        let decoder = Decoder::with_api_config(OpenH264API::from_source(), DecoderConfig::new().flush_after_decode(Flush::NoFlush))
            .map_err(|e| VideoError::corrupt(path, None, format!("cannot start the H.264 decoder: {e}")))?;
        Ok(Self {
            info: SourceInfo {
                truncation,
                ..SourceInfo::whole(path.to_path_buf(), SourceKind::Mp4, (width, height), Some(sample_count as usize), fps)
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
            next_out: 0,
            flushed: false,
            annexb: Vec::new(),
        })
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
        let decoded = self
            .decoder
            .decode(&self.annexb)
            .map_err(|e| VideoError::corrupt(&self.info.path, Some(frame), format!("H.264: {e}")))?
            .map(|yuv| yuv_to_rgb(&yuv));
        if let Some(img) = decoded {
            self.store(img)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), VideoError> {
        self.flushed = true;
        let imgs: Vec<image::RgbImage> = self
            .decoder
            .flush_remaining()
            .map_err(|e| VideoError::corrupt(&self.info.path, None, format!("H.264 flush: {e}")))?
            .iter()
            .map(yuv_to_rgb)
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

    fn next_frame(&mut self) -> Result<Option<SourceFrame>, VideoError> {
        loop {
            if let Some(image) = self.pending.pop_front() {
                let number = self.next_out;
                self.next_out += 1;
                return Ok(Some(SourceFrame { number, image }));
            }
            if self.next_out >= self.readable_frames {
                return Ok(None);
            }
            if self.next_sample <= self.readable_samples {
                self.feed()?;
            } else if !self.flushed {
                self.flush()?;
            } else {
                return Err(VideoError::corrupt(
                    &self.path(),
                    Some(self.next_out),
                    format!("the decoder returned only {} pictures for {} samples", self.received, self.readable_samples),
                ));
            }
        }
    }
}
