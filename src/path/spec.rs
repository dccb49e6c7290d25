//! Keyframes with output times, as typed on the command line: `KEY@TIME`, where KEY is a
//! source frame number or an image path (see [`Keyframe`]) and TIME the output frame index;
//! lists are comma-separated (`12@0,340@24,95@60`) or one per line in a file, with `#`
//! comments. Interpolation between many keys (paper §3.2 generalised to a sequence).
//!
//! A keys file line may add a via column: `12@0  200,215` makes the segment that starts at
//! that key pass source frames 200 and 215 ([`super::via`]); on the command line the same is
//! `--via 1:200 --via 1:215` ([`ViaAt`]: segment 1, frame 200). Frames are written as the
//! artist reads them (`2:120` for frame 120 of take 2).

use std::str::FromStr;

use crate::keys::Keyframe;

/// A keyframe at an output frame time.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyAt {
    pub key: Keyframe,
    pub time: u32,
    /// Source frames the segment starting at this key must pass, in order.
    pub via: Vec<u32>,
}

impl KeyAt {
    /// `key` at output frame `time`, its segment passing no chosen frame.
    pub fn new(key: Keyframe, time: u32) -> Self {
        Self { key, time, via: Vec::new() }
    }
}

/// `--via SEGMENT:FRAME`: segment SEGMENT (1 the first, from the first key to the second)
/// passes source frame FRAME.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViaAt {
    pub segment: usize,
    pub frame: u32,
}

impl FromStr for ViaAt {
    type Err = SpecError;
    fn from_str(s: &str) -> Result<Self, SpecError> {
        let bad = || SpecError::BadVia(s.to_string());
        let (segment, frame) = s.trim().split_once(':').ok_or_else(bad)?;
        let segment = segment.trim().parse::<usize>().ok().filter(|&n| n >= 1).ok_or_else(bad)?;
        Ok(Self { segment, frame: crate::video::parse_number(frame).ok_or_else(bad)? })
    }
}

/// Adds each `--via` to the key that starts its segment, in the order given.
///
/// # Errors
/// A segment the keys do not have.
pub fn add_via(keys: &mut [KeyAt], via: &[ViaAt]) -> Result<(), SpecError> {
    for v in via {
        match keys.len().checked_sub(1).filter(|&segments| v.segment <= segments) {
            Some(_) => keys[v.segment - 1].via.push(v.frame),
            None => return Err(SpecError::NoSegment { segment: v.segment, segments: keys.len().saturating_sub(1) }),
        }
    }
    Ok(())
}

/// A key list that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    #[error("`{0}` is not KEY@TIME (e.g. 12@0 or pose.png@24)")]
    NotKeyAtTime(String),
    #[error("`{0}`: the time after `@` must be a frame index (0, 1, …)")]
    BadTime(String),
    #[error(transparent)]
    Key(#[from] crate::keys::KeyParseError),
    #[error("line {line}: {error}")]
    Line { line: usize, error: Box<SpecError> },
    #[error("need at least two keyframes, got {0}")]
    TooFewKeys(usize),
    #[error("keyframe times must increase: key {index} is at {time} after {previous}")]
    NotIncreasing { index: usize, time: u32, previous: u32 },
    #[error("`{0}` is not SEGMENT:FRAME (e.g. 1:200 for segment 1 through frame 200, or 1:2:120 through frame 120 of take 2)")]
    BadVia(String),
    #[error("`{0}`: the via column is frames separated by commas (e.g. 200,215 or 2:120)")]
    BadViaColumn(String),
    #[error("--via names segment {segment}, but the keys make {segments} (segment 1 runs from the first key to the second)")]
    NoSegment { segment: usize, segments: usize },
}

impl FromStr for KeyAt {
    type Err = SpecError;
    fn from_str(s: &str) -> Result<Self, SpecError> {
        let s = s.trim();
        // The last `@`: an image path may contain one.
        let (key, time) = s.rsplit_once('@').ok_or_else(|| SpecError::NotKeyAtTime(s.to_string()))?;
        let time = time.trim().parse::<u32>().map_err(|_| SpecError::BadTime(s.to_string()))?;
        Ok(Self::new(key.trim().parse()?, time))
    }
}

/// One line of a keys file: `KEY@TIME`, then optionally the via column (frames separated by
/// commas) after white space.
fn parse_line(line: &str) -> Result<KeyAt, SpecError> {
    let (key, rest) = line.rsplit_once('@').ok_or_else(|| SpecError::NotKeyAtTime(line.to_string()))?;
    let (time, via) = rest.trim().split_once(char::is_whitespace).unwrap_or((rest, ""));
    let mut at: KeyAt = format!("{key}@{time}").parse()?;
    let column = via.trim();
    if !column.is_empty() {
        let frames = column.split(',').map(crate::video::parse_number).collect::<Option<Vec<u32>>>();
        at.via = frames.ok_or_else(|| SpecError::BadViaColumn(column.to_string()))?;
    }
    Ok(at)
}

/// Parses a keys file: one `KEY@TIME [VIA,…]` per line; blank lines and `#` comments are
/// skipped.
pub fn parse_keys_file(text: &str) -> Result<Vec<KeyAt>, SpecError> {
    text.lines()
        .enumerate()
        .filter_map(|(i, line)| {
            let line = line.split('#').next().unwrap_or("").trim();
            (!line.is_empty()).then(|| parse_line(line).map_err(|e| SpecError::Line { line: i + 1, error: Box::new(e) }))
        })
        .collect()
}

/// Checks that there are at least two keys and their times strictly increase.
pub fn check_times(times: &[u32]) -> Result<(), SpecError> {
    if times.len() < 2 {
        return Err(SpecError::TooFewKeys(times.len()));
    }
    match times.windows(2).position(|w| w[1] <= w[0]) {
        Some(i) => Err(SpecError::NotIncreasing { index: i + 2, time: times[i + 1], previous: times[i] }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_keys_and_files() {
        assert_eq!("12@0".parse::<KeyAt>(), Ok(KeyAt::new(Keyframe::Frame(12), 0)));
        assert_eq!("a@b/pose.png@24".parse::<KeyAt>(), Ok(KeyAt::new(Keyframe::Image("a@b/pose.png".into()), 24)));
        assert!("12".parse::<KeyAt>().is_err());
        assert!("12@x".parse::<KeyAt>().is_err());
        let keys = parse_keys_file("# walk cycle\n12@0\n\n340@24  # contact\n").expect("parses");
        assert_eq!(keys.len(), 2);
        assert_eq!(keys[1], KeyAt::new(Keyframe::Frame(340), 24));
        assert!(parse_keys_file("12@0\nbad\n").is_err_and(|e| e.to_string().starts_with("line 2")));
        assert!(check_times(&[0, 24, 60]).is_ok());
        assert!(check_times(&[0, 24, 24]).is_err());
        assert!(check_times(&[3]).is_err());
    }

    #[test]
    fn a_via_column_and_via_flags_give_the_segment_its_frames() {
        let keys = parse_keys_file("12@0  200, 2:15\nmy pose.png@24\n340@40 7\n").expect("parses");
        assert_eq!(keys[0].via, vec![200, crate::video::parse_number("2:15").unwrap()]);
        assert_eq!((keys[1].key.clone(), keys[1].time, keys[1].via.len()), (Keyframe::Image("my pose.png".into()), 24, 0));
        assert_eq!(keys[2].via, vec![7]);
        assert!(parse_keys_file("12@0 x\n").is_err_and(|e| e.to_string().contains("via column")));
        let mut keys = vec![KeyAt::new(Keyframe::Frame(12), 0), KeyAt::new(Keyframe::Frame(340), 24)];
        let via: Vec<ViaAt> = ["1:200", "1:2:120"].iter().map(|v| v.parse().unwrap()).collect();
        add_via(&mut keys, &via).unwrap();
        assert_eq!(keys[0].via, vec![200, crate::video::parse_number("2:120").unwrap()]);
        assert_eq!(add_via(&mut keys, &["2:5".parse().unwrap()]), Err(SpecError::NoSegment { segment: 2, segments: 1 }));
        assert!("0:5".parse::<ViaAt>().is_err() && "5".parse::<ViaAt>().is_err() && "1:x".parse::<ViaAt>().is_err());
    }
}
