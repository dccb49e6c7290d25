//! The paper's label schedule for the discriminator (§4.1): soft labels — real frames
//! ~ U[0, 0.1], synthetic frames ~ U[0.9, 1] — and, with probability 0.1, a batch whose real
//! and synthetic labels are swapped. Noisy, occasionally wrong labels keep the discriminator
//! from becoming confident too early, which would starve the generator of gradient.

use crate::rng::SplitMix64;

/// Probability that a batch's labels are swapped.
pub const FLIP_PROBABILITY: f64 = 0.1;

/// Labels for one discriminator batch.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchLabels {
    pub real: Vec<f32>,
    pub fake: Vec<f32>,
    pub flipped: bool,
}

/// Draws soft labels for `n` real and `n` synthetic samples.
pub fn draw(rng: &mut SplitMix64, n: usize) -> BatchLabels {
    let flipped = rng.uniform() < FLIP_PROBABILITY;
    let mut real: Vec<f32> = (0..n).map(|_| (rng.uniform() * 0.1) as f32).collect();
    let mut fake: Vec<f32> = (0..n).map(|_| (0.9 + rng.uniform() * 0.1) as f32).collect();
    if flipped {
        std::mem::swap(&mut real, &mut fake);
    }
    BatchLabels { real, fake, flipped }
}

/// The generator's target: the discriminator should call its frames real (label 0).
pub const GENERATOR_TARGET: f32 = 0.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_ranges_and_flip_rate() {
        let mut rng = SplitMix64::new(42);
        let trials = 4000;
        let mut flips = 0;
        for _ in 0..trials {
            let l = draw(&mut rng, 8);
            let (real, fake) = if l.flipped { (&l.fake, &l.real) } else { (&l.real, &l.fake) };
            assert!(real.iter().all(|&v| (0.0..=0.1).contains(&v)), "{real:?}");
            assert!(fake.iter().all(|&v| (0.9..=1.0).contains(&v)), "{fake:?}");
            if l.flipped {
                assert!(l.real.iter().all(|&v| v >= 0.9));
                flips += 1;
            }
        }
        // Binomial(4000, 0.1): mean 400, sd 19; allow 5 sd.
        assert!((305..=495).contains(&flips), "{flips} flips in {trials}");
        // Labels are spread over their ranges, not constant.
        let l = draw(&mut SplitMix64::new(1), 1000);
        let mean: f32 = l.real.iter().sum::<f32>() / 1000.0;
        let expect = if l.flipped { 0.95 } else { 0.05 };
        assert!((mean - expect).abs() < 0.01, "{mean}");
    }
}
