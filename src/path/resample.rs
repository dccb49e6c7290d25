//! Turning a chain of training codes into an evenly timed path (paper §3.2 takes z(t) along
//! a path in Z; here the path comes from the data): smoothing that trades closeness to the
//! data points against straightness, and arc-length resampling so that equal steps of the
//! (eased) parameter are equal distances in Z — even speed, no stalls where the chain's
//! points bunch up.

/// Smooths a chain with fixed ends: the interior points y minimise
/// Σᵢ |yᵢ − xᵢ|² + s · Σᵢ |yᵢ₊₁ − yᵢ|²
/// (data term plus a "membrane" term on the steps). `s = 0` returns the points unchanged
/// (the path goes through the data points); as `s` grows the chain relaxes towards the
/// straight line between its ends (evenly spaced). One interior corner between two fixed
/// points moves the fraction 2s/(1 + 2s) of the way to its neighbours' midpoint.
pub fn smooth(points: &[Vec<f64>], s: f64) -> Vec<Vec<f64>> {
    let n = points.len();
    if n < 3 || s <= 0.0 {
        return points.to_vec();
    }
    // Tridiagonal system over the m interior points: (1 + 2s)·yᵢ − s·yᵢ₋₁ − s·yᵢ₊₁ = xᵢ, the
    // fixed ends moved to the right-hand side. Same matrix for every dimension: the Thomas
    // algorithm's factors are computed once (the matrix is diagonally dominant, so stable).
    let m = n - 2;
    let (a, b) = (-s, 1.0 + 2.0 * s);
    let mut c_prime = vec![0.0; m];
    let mut denom = vec![0.0; m];
    for i in 0..m {
        let d = if i == 0 { b } else { b - a * c_prime[i - 1] };
        denom[i] = d;
        c_prime[i] = a / d;
    }
    let dim = points[0].len();
    let mut out = points.to_vec();
    let mut rhs = vec![0.0; m];
    for k in 0..dim {
        for i in 0..m {
            rhs[i] = points[i + 1][k];
        }
        rhs[0] += s * points[0][k];
        rhs[m - 1] += s * points[n - 1][k];
        // Forward sweep, then back substitution.
        for i in 0..m {
            let prev = if i == 0 { 0.0 } else { rhs[i - 1] };
            rhs[i] = (rhs[i] - a * prev) / denom[i];
        }
        for i in (0..m.saturating_sub(1)).rev() {
            rhs[i] -= c_prime[i] * rhs[i + 1];
        }
        for i in 0..m {
            out[i + 1][k] = rhs[i];
        }
    }
    out
}

/// A polyline parameterised by arc length.
#[derive(Debug, Clone)]
pub struct Polyline {
    points: Vec<Vec<f64>>,
    /// Cumulative length at each point (0 first).
    cum: Vec<f64>,
}

impl Polyline {
    /// The polyline through `points` (at least one).
    pub fn new(points: Vec<Vec<f64>>) -> Self {
        let mut cum = Vec::with_capacity(points.len());
        let mut total = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                total += super::curve::distance(&points[i - 1], p);
            }
            cum.push(total);
        }
        Self { points, cum }
    }

    /// Total length.
    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// The point at fraction `f` ∈ [0, 1] of the length (the first point if the length is 0).
    pub fn at(&self, f: f64) -> Vec<f64> {
        let total = self.length();
        if total <= 0.0 || self.points.len() < 2 {
            return self.points.first().cloned().unwrap_or_default();
        }
        let target = f.clamp(0.0, 1.0) * total;
        // First point whose cumulative length reaches the target.
        let j = self.cum.partition_point(|&c| c < target).clamp(1, self.points.len() - 1);
        let span = self.cum[j] - self.cum[j - 1];
        let w = if span > 0.0 { (target - self.cum[j - 1]) / span } else { 0.0 };
        super::curve::lerp(&self.points[j - 1], &self.points[j], w)
    }
}
