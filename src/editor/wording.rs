//! Counts, rates and positions as the artist reads them: "1 frame", "30.12 fps", "frame 36,
//! after the animation's 25 frames".

/// `n` things: "1 frame", "0 frames", "12 frames" (`one` is the singular; the plural adds s).
pub fn count(n: usize, one: &str) -> String {
    if n == 1 {
        format!("1 {one}")
    } else {
        format!("{n} {one}s")
    }
}

/// A frame rate to three decimals at most, trailing zeros dropped: "12", "29.97", "30.12".
pub fn fps(fps: f32) -> String {
    let s = format!("{fps:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.into()
    }
}

/// The animation viewer's heading for output frame `t` of an animation of `n` frames, `what`
/// the frame is (a keyframe, an in-between, a key held before the first or after the last).
pub fn frame_heading(t: u32, n: u32, what: &str) -> String {
    if t < n {
        format!("Animation — frame {t} of {n} ({what})")
    } else {
        format!("Animation — frame {t}, after the animation's {} ({what})", count(n as usize, "frame"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_rates_and_headings_read_as_written() {
        assert_eq!(count(1, "handle"), "1 handle");
        assert_eq!(count(0, "frame"), "0 frames");
        assert_eq!(count(12, "keyframe"), "12 keyframes");
        assert_eq!(fps(30.120_48), "30.12");
        assert_eq!(fps(12.0), "12");
        assert_eq!(fps(29.97), "29.97");
        assert_eq!(fps(23.976), "23.976");
        assert_eq!(fps(0.0), "0");
        assert_eq!(frame_heading(3, 25, "in-between"), "Animation — frame 3 of 25 (in-between)");
        assert_eq!(
            frame_heading(36, 25, "after the last key: showing key at 24 held"),
            "Animation — frame 36, after the animation's 25 frames (after the last key: showing key at 24 held)"
        );
        assert!(frame_heading(1, 1, "x").contains("1 frame ("), "{}", frame_heading(1, 1, "x"));
    }
}
