//! A check of an MP4's box tree before the `mp4` crate parses it. That parser loops for ever
//! on a box whose size is smaller than its own header (it seeks back to where it started), so a
//! damaged file would hang the editor; found by `tests/fuzz.rs`. Here every box the parser
//! descends into is walked by its size fields alone (headers only, no sample data is read), and
//! a box that is smaller than its header or runs past its parent is refused: past the end of
//! the file as [`VideoError::Truncated`], inside it as [`VideoError::Corrupt`].
//!
//! One cut is let through: a file that ends inside a top-level box holding no boxes the parser
//! reads (`mdat`, the sample data, is the usual last box). Its start is returned, so that the
//! parser stops before it and the sample table says which frames lie wholly before the cut.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::error::VideoError;

/// Boxes whose payload is a list of boxes (the ones the parser reads into), and how many bytes
/// of fixed fields come before the children.
fn children_offset(kind: &[u8; 4]) -> Option<u64> {
    match kind {
        b"moov" | b"trak" | b"mdia" | b"minf" | b"stbl" | b"dinf" | b"edts" | b"mvex" | b"moof" | b"traf" | b"udta" | b"ilst" => Some(0),
        // Full box header (version and flags), then boxes.
        b"meta" => Some(4),
        // Full box header + entry count, then sample entries.
        b"stsd" => Some(8),
        // Visual sample entries: 78 bytes of fields, then avcC, btrt, pasp, …
        b"avc1" | b"avc3" | b"hev1" | b"hvc1" => Some(78),
        _ => None,
    }
}

/// Nesting deeper than this is not an MP4 the parser would read anyway.
const MAX_DEPTH: usize = 16;

/// Walks the box tree of the file at `path`. Returns where the top-level box that the end of
/// the file cuts starts, when it is one of sample data (`None` for a whole file).
///
/// # Errors
/// [`VideoError::Truncated`] for a top-level box of boxes (`moov`, `moof`, …) that runs past the
/// end of the file, [`VideoError::Corrupt`] for a box smaller than its header, one that runs
/// past its parent, or nesting deeper than [`MAX_DEPTH`].
pub fn check_box_tree(path: &Path) -> Result<Option<u64>, VideoError> {
    let mut f = File::open(path).map_err(|e| VideoError::io(path, e))?;
    let size = f.metadata().map_err(|e| VideoError::io(path, e))?.len();
    walk(&mut f, path, 0, size, 0, true)
}

fn walk(f: &mut File, path: &Path, start: u64, end: u64, depth: usize, top: bool) -> Result<Option<u64>, VideoError> {
    if depth > MAX_DEPTH {
        return Err(VideoError::corrupt(path, None, "MP4 boxes nested too deep"));
    }
    let mut pos = start;
    while pos + 8 <= end {
        f.seek(SeekFrom::Start(pos)).map_err(|e| VideoError::io(path, e))?;
        let mut head = [0u8; 8];
        f.read_exact(&mut head).map_err(|e| VideoError::io(path, e))?;
        let small = u64::from(u32::from_be_bytes([head[0], head[1], head[2], head[3]]));
        let kind = [head[4], head[5], head[6], head[7]];
        let (size, header) = match small {
            // To the end of the file: only a top-level box may say so (inside a box the parser
            // would read the same header again for ever).
            0 if top => (end - pos, 8),
            0 => return Err(VideoError::corrupt(path, None, format!("MP4 box at byte {pos} inside another has size 0"))),
            1 => {
                let mut large = [0u8; 8];
                f.read_exact(&mut large).map_err(|_| VideoError::Truncated { path: path.to_path_buf(), ffmpeg_tried: false })?;
                (u64::from_be_bytes(large), 16)
            }
            s => (s, 8),
        };
        let name = String::from_utf8_lossy(&kind).into_owned();
        if size < header {
            return Err(VideoError::corrupt(
                path,
                None,
                format!("MP4 box `{name}` at byte {pos} is {size} bytes, less than its own header"),
            ));
        }
        if pos + size > end {
            return match (top, children_offset(&kind)) {
                (true, None) => Ok(Some(pos)),
                (true, Some(_)) => Err(VideoError::Truncated { path: path.to_path_buf(), ffmpeg_tried: false }),
                (false, _) => {
                    Err(VideoError::corrupt(path, None, format!("MP4 box `{name}` at byte {pos} runs past the box that holds it")))
                }
            };
        }
        if let Some(offset) = children_offset(&kind) {
            let inner = pos + header + offset;
            if inner <= pos + size {
                walk(f, path, inner, pos + size, depth + 1, false)?;
            }
        }
        pos += size;
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(kind: &[u8; 4], payload: &[u8]) -> Vec<u8> {
        let mut b = u32::try_from(8 + payload.len()).unwrap_or(u32::MAX).to_be_bytes().to_vec();
        b.extend_from_slice(kind);
        b.extend_from_slice(payload);
        b
    }

    fn check(bytes: &[u8]) -> Result<Option<u64>, VideoError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.mp4");
        std::fs::write(&p, bytes).unwrap();
        check_box_tree(&p)
    }

    #[test]
    fn a_sound_tree_passes_and_small_overlong_or_cut_boxes_are_refused() {
        let mdia = boxed(b"mdia", &boxed(b"mdhd", &[0; 24]));
        let moov = boxed(b"moov", &boxed(b"trak", &mdia));
        let file = [boxed(b"ftyp", b"isom\0\0\0\0"), moov, boxed(b"mdat", &[7; 40])].concat();
        assert_eq!(check(&file).ok(), Some(None));
        // A child of size 1… 7 (the parser's endless loop).
        let mut tiny = file.clone();
        let at = tiny.windows(4).position(|w| w == b"mdhd").unwrap() - 4;
        tiny[at..at + 4].copy_from_slice(&4u32.to_be_bytes());
        assert!(matches!(check(&tiny), Err(VideoError::Corrupt { .. })), "{:?}", check(&tiny));
        // A child of size 0 (to the end: only allowed at the top level).
        let mut zero = file.clone();
        zero[at..at + 4].copy_from_slice(&0u32.to_be_bytes());
        assert!(matches!(check(&zero), Err(VideoError::Corrupt { .. })));
        // A child that claims more than its parent holds.
        let mut long = file.clone();
        long[at..at + 4].copy_from_slice(&500u32.to_be_bytes());
        assert!(matches!(check(&long), Err(VideoError::Corrupt { .. })));
        // The file cut inside its last box, the sample data: let through, with where it starts.
        let mdat_at = file.windows(4).position(|w| w == b"mdat").unwrap() - 4;
        assert_eq!(check(&file[..file.len() - 10]).ok(), Some(Some(mdat_at as u64)));
        // Cut inside the movie box: nothing to read.
        assert!(matches!(check(&file[..mdat_at - 10]), Err(VideoError::Truncated { .. })));
    }
}
