//! Frames placed at their timestamps. A phone records at a variable rate: it drops to half the
//! rate in the dark, or leaves a frame out now and then. Numbered one after another, such a
//! clip's frames would not be the frames a player shows: a second of it would be 15 frames in
//! one place and 30 in another, and a key "one second later" would land anywhere. So a
//! variable-rate clip is laid on a grid at its regular rate, each grid frame showing the
//! picture a player shows then: a picture shown twice as long fills two frames (a held repeat,
//! which training drops and every frame number still finds), and of two pictures that fall on
//! one grid frame the later is shown.

/// How a clip's pictures, in presentation order, fill the frames of its regular-rate grid.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Grid {
    /// Grid frames each picture fills (0: shown too briefly, replaced by the next one).
    pub repeats: Vec<u32>,
    /// The regular frame interval in the timestamps' units.
    pub step: f64,
    /// The mean interval over the whole clip, in the same units.
    pub mean_step: f64,
}

impl Grid {
    /// Grid frames in all.
    #[cfg(test)]
    pub fn frames(&self) -> usize {
        self.repeats.iter().map(|&r| r as usize).sum()
    }

    /// Grid frames filled by the first `pictures` pictures.
    pub fn frames_before(&self, pictures: usize) -> usize {
        self.repeats.iter().take(pictures).map(|&r| r as usize).sum()
    }
}

/// The grid of a clip whose pictures are shown at `times` (sorted, presentation order), or
/// `None` for a clip at a constant rate (every interval within half a frame of the regular
/// one, as the rounding jitter of a 29.97 fps clip's timestamps is): it is left as it is.
pub(crate) fn grid(times: &[i64]) -> Option<Grid> {
    if times.len() < 3 {
        return None;
    }
    let deltas: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]) as f64).collect();
    let mut sorted = deltas.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    if median <= 0.0 {
        return None;
    }
    // The regular interval: the mean of the intervals near the median (no drift from a
    // rounded median over a long clip).
    let regular: Vec<f64> = deltas.iter().copied().filter(|d| (d - median).abs() <= 0.1 * median).collect();
    let step = regular.iter().sum::<f64>() / regular.len().max(1) as f64;
    if deltas.iter().all(|d| (d - step).abs() < 0.5 * step) {
        return None;
    }
    let slot = |t: i64| ((t - times[0]) as f64 / step).round() as i64;
    let last = times.len() - 1;
    let repeats =
        (0..times.len()).map(|i| if i == last { 1 } else { u32::try_from(slot(times[i + 1]) - slot(times[i])).unwrap_or(0) }).collect();
    let mean_step = (times[last] - times[0]) as f64 / last as f64;
    Some(Grid { repeats, step, mean_step })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_rate_with_rounding_jitter_is_left_alone() {
        // 29.97 fps in milliseconds: 33, 34, 33, 33, 34, …
        let times: Vec<i64> = (0..300).map(|i| (f64::from(i) * 1001.0 / 30.0).round() as i64).collect();
        assert_eq!(grid(&times), None);
        assert_eq!(grid(&[0, 40]), None);
    }

    #[test]
    fn a_dropped_frame_is_held_and_a_burst_keeps_the_later_picture() {
        // 10 fps in ms: a frame left out after 200, two pictures 1 ms apart at 300.
        let times = [0, 100, 200, 400, 500, 600, 601, 700];
        let g = grid(&times).expect("variable");
        // The mean of the intervals near the median (100, 100, 100, 100, 99).
        assert!((g.step - 99.8).abs() < 1e-9, "{}", g.step);
        assert_eq!(g.repeats, vec![1, 1, 2, 1, 1, 0, 1, 1]);
        assert_eq!((g.frames(), g.frames_before(3)), (8, 4));
        assert!((g.mean_step - 100.0).abs() < 1e-9);
        // A phone halving its rate in the dark, over a long clip: no drift.
        let mut times: Vec<i64> = (0..100).map(|i| i * 33).collect();
        times.extend((1..=50).map(|i| 99 * 33 + i * 66));
        let g = grid(&times).expect("variable");
        assert_eq!(g.repeats[..99], vec![1; 99][..]);
        assert_eq!(g.repeats[99..149], vec![2; 50][..]);
        assert_eq!(g.frames(), 200);
    }
}
