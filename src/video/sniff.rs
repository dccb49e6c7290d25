//! What a file's first bytes say it is, so that a file named `.mp4` that is no video (a web
//! page saved under the video's name, a text file renamed) is told apart from a video cut
//! short or damaged, and a video in another container than its name says reaches ffmpeg.

/// The verdict on a file's first bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Sniffed {
    /// ISO base media (MP4, MOV, M4V, 3GP): it starts with a top-level box these files do.
    IsoBmff,
    /// An animated (or still) GIF.
    Gif,
    /// Another video container, named; ffmpeg reads it.
    Container(&'static str),
    /// Certainly no video: what it is instead ("text (it starts “<html>”)").
    NotVideo(String),
    /// Nothing recognised: a raw stream ffmpeg may still read.
    Unknown,
}

/// The first bytes a caller should read.
pub(crate) const SNIFF_LEN: usize = 64;

/// Judges `head`, the first up to [`SNIFF_LEN`] bytes of a file.
pub(crate) fn sniff(head: &[u8]) -> Sniffed {
    const BOXES: [&[u8; 4]; 8] = [b"ftyp", b"moov", b"mdat", b"free", b"wide", b"skip", b"pnot", b"uuid"];
    if head.is_empty() {
        return Sniffed::NotVideo("an empty file (0 bytes)".into());
    }
    if head.len() >= 8 && BOXES.iter().any(|b| &head[4..8] == *b) {
        return Sniffed::IsoBmff;
    }
    let starts = |m: &[u8]| head.starts_with(m);
    if starts(b"GIF8") {
        return Sniffed::Gif;
    }
    let container = match () {
        () if starts(&[0x1A, 0x45, 0xDF, 0xA3]) => Some("a Matroska/WebM video"),
        () if starts(b"RIFF") && head.get(8..12) == Some(b"AVI ") => Some("an AVI video"),
        () if starts(b"OggS") => Some("an Ogg video"),
        () if starts(b"FLV") => Some("an FLV video"),
        () if starts(b"YUV4MPEG2") => Some("a Y4M video"),
        () if starts(&[0x30, 0x26, 0xB2, 0x75]) => Some("a WMV/ASF video"),
        () if starts(&[0, 0, 1, 0xBA]) => Some("an MPEG program stream"),
        () if starts(&[0, 0, 0, 1]) || starts(&[0, 0, 1]) => Some("a raw H.264/H.265 stream"),
        () => None,
    };
    if let Some(c) = container {
        return Sniffed::Container(c);
    }
    let other = match () {
        () if starts(b"\x89PNG") => Some("a PNG image"),
        () if starts(&[0xFF, 0xD8, 0xFF]) => Some("a JPEG image"),
        () if starts(b"%PDF") => Some("a PDF document"),
        () if starts(b"PK\x03\x04") => Some("a ZIP archive"),
        () if starts(b"RIFF") && head.get(8..12) == Some(b"WAVE") => Some("a WAV sound file"),
        () if starts(b"ID3") => Some("an MP3 sound file"),
        () if head.iter().all(|&b| b == 0) => Some("nothing but zero bytes (a file that was never written, or wiped)"),
        () => None,
    };
    if let Some(o) = other {
        return Sniffed::NotVideo(o.into());
    }
    if let Some(text) = as_text(head) {
        return Sniffed::NotVideo(format!("text (it starts “{text}”)"));
    }
    Sniffed::Unknown
}

/// The start of `head` as a line of text when it is text (UTF-8 without control bytes other
/// than whitespace), shortened for a message.
fn as_text(head: &[u8]) -> Option<String> {
    // A multi-byte character may be cut at the end of the sniffed bytes.
    let valid = match std::str::from_utf8(head) {
        Ok(s) => s,
        Err(e) if e.error_len().is_none() && e.valid_up_to() > 0 => std::str::from_utf8(&head[..e.valid_up_to()]).ok()?,
        Err(_) => return None,
    };
    if valid.chars().any(|c| c.is_control() && !c.is_whitespace()) {
        return None;
    }
    let line: String = valid.split_whitespace().collect::<Vec<_>>().join(" ").chars().take(24).collect();
    Some(if line.chars().count() < valid.trim().chars().count() { format!("{}…", line.trim_end()) } else { line })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn videos_are_told_from_files_that_are_none() {
        assert_eq!(sniff(b"\0\0\0\x20ftypisom\0\0\x02\0"), Sniffed::IsoBmff);
        assert_eq!(sniff(b"\0\0\0\x08wide\0\0\0\0mdat"), Sniffed::IsoBmff);
        assert_eq!(sniff(b"GIF89a\x10\0"), Sniffed::Gif);
        assert_eq!(sniff(&[0x1A, 0x45, 0xDF, 0xA3, 0x9F]), Sniffed::Container("a Matroska/WebM video"));
        assert_eq!(sniff(b"RIFF\0\0\0\0AVI LIST"), Sniffed::Container("an AVI video"));
        assert_eq!(sniff(b"hello, this is a note I renamed"), Sniffed::NotVideo("text (it starts “hello, this is a note I…”)".into()));
        assert_eq!(sniff(b"<!DOCTYPE html>\n<html>"), Sniffed::NotVideo("text (it starts “<!DOCTYPE html> <html>”)".into()));
        assert_eq!(sniff(b"\x89PNG\r\n\x1a\n"), Sniffed::NotVideo("a PNG image".into()));
        assert_eq!(sniff(b""), Sniffed::NotVideo("an empty file (0 bytes)".into()));
        assert!(matches!(sniff(&[0; 32]), Sniffed::NotVideo(w) if w.contains("zero bytes")));
        // A multi-byte character cut by the end of the sniffed bytes is still text.
        assert!(matches!(sniff("café café".as_bytes().split_at(4).0), Sniffed::NotVideo(w) if w.starts_with("text")));
        assert_eq!(sniff(&[0x12, 0x99, 0x03, 0xF0, 0x80]), Sniffed::Unknown);
    }
}
