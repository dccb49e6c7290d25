//! Keyframes with output times, as typed on the command line: `KEY@TIME`, where KEY is a
//! source frame number or an image path (see [`Keyframe`]) and TIME the output frame index;
//! lists are comma-separated (`12@0,340@24,95@60`) or one per line in a file, with `#`
//! comments. Interpolation between many keys (paper §3.2 generalised to a sequence).

use std::str::FromStr;

use crate::keys::Keyframe;

/// A keyframe at an output frame time.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyAt {
    pub key: Keyframe,
    pub time: u32,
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
}

impl FromStr for KeyAt {
    type Err = SpecError;
    fn from_str(s: &str) -> Result<Self, SpecError> {
        let s = s.trim();
        // The last `@`: an image path may contain one.
        let (key, time) = s.rsplit_once('@').ok_or_else(|| SpecError::NotKeyAtTime(s.to_string()))?;
        let time = time.trim().parse::<u32>().map_err(|_| SpecError::BadTime(s.to_string()))?;
        Ok(Self { key: key.trim().parse()?, time })
    }
}

/// Parses a keys file: one `KEY@TIME` per line; blank lines and `#` comments are skipped.
pub fn parse_keys_file(text: &str) -> Result<Vec<KeyAt>, SpecError> {
    text.lines()
        .enumerate()
        .filter_map(|(i, line)| {
            let line = line.split('#').next().unwrap_or("").trim();
            (!line.is_empty()).then(|| line.parse::<KeyAt>().map_err(|e| SpecError::Line { line: i + 1, error: Box::new(e) }))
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
        assert_eq!("12@0".parse::<KeyAt>(), Ok(KeyAt { key: Keyframe::Frame(12), time: 0 }));
        assert_eq!("a@b/pose.png@24".parse::<KeyAt>(), Ok(KeyAt { key: Keyframe::Image("a@b/pose.png".into()), time: 24 }));
        assert!("12".parse::<KeyAt>().is_err());
        assert!("12@x".parse::<KeyAt>().is_err());
        let keys = parse_keys_file("# walk cycle\n12@0\n\n340@24  # contact\n").expect("parses");
        assert_eq!(keys.len(), 2);
        assert_eq!(keys[1], KeyAt { key: Keyframe::Frame(340), time: 24 });
        assert!(parse_keys_file("12@0\nbad\n").is_err_and(|e| e.to_string().starts_with("line 2")));
        assert!(check_times(&[0, 24, 60]).is_ok());
        assert!(check_times(&[0, 24, 24]).is_err());
        assert!(check_times(&[3]).is_err());
    }
}
