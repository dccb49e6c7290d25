//! The sample tables of an MP4 track, read without decoding: each sample's presentation time,
//! where its bytes end (so a file cut short says which frames are whole), and the H.264
//! profiles the built-in decoder reads.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use mp4::{Mp4Reader, Mp4Track};

use super::error::VideoError;

/// One sample through the `mp4` crate, whose reader panics on some inconsistent sample tables
/// (an `unwrap` on the sample's time, found by fuzzing): that panic becomes an error.
pub(crate) fn read_sample(reader: &mut Mp4Reader<BufReader<File>>, track: u32, id: u32) -> Result<Option<mp4::Mp4Sample>, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.read_sample(track, id)))
        .map_err(|_| "the MP4's sample tables disagree with each other".to_string())?
        .map_err(|e| e.to_string())
}

/// Presentation times (decode time + composition offset) of every sample,
/// computed from the `stts`/`ctts` tables, or by reading each sample's
/// metadata for fragmented files.
pub(crate) fn presentation_times(path: &Path, reader: &mut Mp4Reader<BufReader<File>>, id: u32, n: u32) -> Result<Vec<i64>, VideoError> {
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
pub(crate) fn sample_ends(track: &Mp4Track, n: u32) -> Option<Vec<u64>> {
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
pub(crate) fn readable_part(ends: &[u64], rank: &[u32], file_len: u64) -> (u32, u32) {
    let samples = ends.iter().take_while(|&&end| end <= file_len).count();
    let frames = rank.iter().skip(samples).copied().min().map_or(rank.len(), |r| r as usize);
    (samples as u32, frames as u32)
}

/// The decode indices (0-based, among the first `readable`) where decoding can start afresh and
/// still hand out every later picture in order: sync samples (every sample, where the track has
/// no sync table) before which exactly the pictures presented before them are decoded, so that
/// no picture decoded after the start is shown before it. `rank` is each sample's place in
/// presentation order. None for a fragmented file, whose sync flags are per fragment.
pub(crate) fn clean_starts(track: &Mp4Track, rank: &[u32], readable: u32) -> Vec<u32> {
    if !track.trafs.is_empty() {
        return Vec::new();
    }
    let sync = track.trak.mdia.minf.stbl.stss.as_ref().map(|s| s.entries.iter().map(|&id| id.saturating_sub(1)).collect::<Vec<u32>>());
    starts_among(sync.as_deref(), rank, readable)
}

/// [`clean_starts`] from the sync samples' decode indices (`None`: every sample is one).
fn starts_among(sync: Option<&[u32]>, rank: &[u32], readable: u32) -> Vec<u32> {
    let mut out = Vec::new();
    // The largest presentation place among the samples before d.
    let mut before: Option<u32> = None;
    for (d, &r) in rank.iter().enumerate().take(readable as usize) {
        let d = d as u32;
        let is_sync = sync.is_none_or(|s| s.binary_search(&d).is_ok());
        if is_sync && r == d && before.is_none_or(|m| m + 1 == d) {
            out.push(d);
        }
        before = Some(before.map_or(r, |m| m.max(r)));
    }
    out
}

/// The H.264 profiles OpenH264 decodes: Constrained Baseline / Baseline, Main and High, all
/// 8-bit 4:2:0. Every other (High 10, High 4:2:2, High 4:4:4, Extended) goes to ffmpeg.
pub(crate) const DECODED_PROFILES: [u8; 3] = [66, 77, 100];

/// An H.264 profile's name, as the standard's annex A and ffprobe give it, with its number.
pub(crate) fn profile_name(profile: u8) -> String {
    let name = match profile {
        44 => "CAVLC 4:4:4 Intra",
        66 => "Baseline",
        77 => "Main",
        88 => "Extended",
        100 => "High",
        110 => "High 10",
        122 => "High 4:2:2",
        244 => "High 4:4:4 Predictive",
        118 | 128 => "Multiview High",
        83 | 86 => "Scalable",
        _ => "unknown-profile",
    };
    format!("{name} (profile {profile})")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decoding may start at a sync sample only where the pictures decoded before it are exactly
    /// those shown before it: with B-frames (I P B B: presented I B B P) the I frames qualify,
    /// a sync sample whose leading pictures come after it does not, nor one past the readable.
    #[test]
    fn decoding_starts_only_where_nothing_before_is_shown_after() {
        // Decode order I0 P3 B1 B2 | I4 P7 B5 B6: places 0 3 1 2 | 4 7 5 6.
        let rank = [0, 3, 1, 2, 4, 7, 5, 6];
        assert_eq!(starts_among(Some(&[0, 4]), &rank, 8), vec![0, 4]);
        assert_eq!(starts_among(Some(&[0, 4]), &rank, 4), vec![0], "sample 4 is not readable");
        // Open GOP: I4 with leading B pictures decoded after it and shown before it.
        let open = [0, 2, 1, 5, 3, 4];
        assert_eq!(starts_among(Some(&[0, 3]), &open, 6), vec![0]);
        // No sync table: every sample is a sync sample (intra only).
        assert_eq!(starts_among(None, &[0, 1, 2], 3), vec![0, 1, 2]);
        // A sync sample in the middle of a reordered run.
        assert_eq!(starts_among(Some(&[0, 1, 2]), &rank[..4], 4), vec![0]);
    }
}
