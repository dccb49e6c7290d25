//! Timing: easing curves applied to the parameter along a path segment (paper §3.2 leaves
//! timing to the animator; this is the control an in-betweener needs).
//!
//! Each curve maps [0, 1] onto [0, 1] monotonically with f(0) = 0 and f(1) = 1. The end
//! derivatives are chosen so that segments chain without a jump in speed: `ease-in` leaves
//! rest (f′(0) = 0) and arrives at cruise speed (f′(1) = 1), `ease-out` is its mirror
//! (f′(0) = 1, f′(1) = 0), `ease-in-out` is smoothstep (both 0) and `linear` is 1 at both ends.
//! So `ease-in`, `linear`…, `ease-out` across keys starts and stops at rest with no pause or
//! jerk at the interior keys (for segments of equal speed).

use std::fmt;

/// An easing curve for one segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Ease {
    /// f(u) = u: constant speed, no stop at the keys.
    #[default]
    Linear,
    /// f(u) = 2u² − u³: starts at rest, ends at speed 1.
    EaseIn,
    /// f(u) = 1 − ease_in(1 − u): starts at speed 1, ends at rest.
    EaseOut,
    /// Smoothstep f(u) = 3u² − 2u³: starts and ends at rest.
    EaseInOut,
}

impl Ease {
    /// All curves, in the order of their names.
    pub const ALL: [Ease; 4] = [Ease::Linear, Ease::EaseIn, Ease::EaseOut, Ease::EaseInOut];

    /// The eased parameter for `u` in [0, 1] (clamped outside).
    pub fn apply(self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        let ease_in = |u: f64| u * u * (2.0 - u);
        match self {
            Ease::Linear => u,
            Ease::EaseIn => ease_in(u),
            Ease::EaseOut => 1.0 - ease_in(1.0 - u),
            Ease::EaseInOut => u * u * (3.0 - 2.0 * u),
        }
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Ease::Linear => "linear",
            Ease::EaseIn => "ease-in",
            Ease::EaseOut => "ease-out",
            Ease::EaseInOut => "ease-in-out",
        }
    }
}

impl fmt::Display for Ease {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn names_round_trip() {
        for e in Ease::ALL {
            assert_eq!(Ease::from_str(e.name(), false), Ok(e));
            assert_eq!(serde_json::to_string(&e).unwrap(), format!("\"{}\"", e.name()));
        }
        assert!(Ease::from_str("bounce", false).is_err());
        assert_eq!(Ease::value_variants(), &Ease::ALL);
    }
}
