//! Frames held out of training, for evaluation on data the model has not seen: every n-th
//! training frame (unseen one-step pairs) and the inner frames of chosen gaps (unseen
//! in-betweens whose gap ends serve as keyframes).

use serde::{Deserialize, Serialize};

/// Which training frames (indices after held-frame removal) are left out of training.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holdout {
    /// Hold out frame i when `i % n == n − 1`.
    pub every: Option<usize>,
    /// Gaps `(a, b)`: frames strictly between a and b are held out; a and b stay in.
    pub gaps: Vec<(usize, usize)>,
}

impl Holdout {
    /// Whether training frame `i` is held out.
    pub fn contains(&self, i: usize) -> bool {
        self.every.is_some_and(|n| n > 1 && i % n == n - 1) || self.gaps.iter().any(|&(a, b)| a < i && i < b)
    }

    /// Whether nothing is held out.
    pub fn is_empty(&self) -> bool {
        self.every.is_none() && self.gaps.is_empty()
    }

    /// Parses `A:B,C:D` gap lists.
    pub fn parse_gaps(s: &str) -> Result<Vec<(usize, usize)>, String> {
        s.split(',')
            .filter(|p| !p.trim().is_empty())
            .map(|p| {
                let (a, b) = p.split_once(':').ok_or_else(|| format!("gap `{p}`: expected A:B"))?;
                let (a, b) = (
                    a.trim().parse::<usize>().map_err(|e| format!("gap `{p}`: {e}"))?,
                    b.trim().parse::<usize>().map_err(|e| format!("gap `{p}`: {e}"))?,
                );
                if b < a + 2 {
                    return Err(format!("gap `{p}`: B must be at least A + 2"));
                }
                Ok((a, b))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_and_gaps() {
        let h = Holdout { every: Some(10), gaps: vec![(20, 24)] };
        let held: Vec<usize> = (0..30).filter(|&i| h.contains(i)).collect();
        assert_eq!(held, vec![9, 19, 21, 22, 23, 29]);
        assert_eq!(Holdout::parse_gaps("3:8, 10:12"), Ok(vec![(3, 8), (10, 12)]));
        assert!(Holdout::parse_gaps("3:4").is_err());
        assert!(Holdout::default().is_empty());
    }
}
