//! Curves through keyframe codes in Z (paper §3.2 interpolates along a path z(t) in Z; this
//! file gives the smooth alternative to a straight line): a centripetal Catmull–Rom spline
//! (Barry–Goldman pyramid, knot spacing |P_{i+1} − P_i|^½), which passes through every point,
//! is C¹ in its knot parameter and, unlike the uniform variant, never loops or overshoots at
//! unevenly spaced points. The ends use reflected ghost points (P₋₁ = 2P₀ − P₁), so a spline
//! through only two points is the straight line between them.

/// Knot exponent of the centripetal parameterisation.
pub const CENTRIPETAL: f64 = 0.5;

/// A Catmull–Rom spline through `n` points (`n − 1` spans), in f64.
#[derive(Debug, Clone)]
pub struct CatmullRom {
    /// The points with one ghost point at each end: `n + 2` entries.
    points: Vec<Vec<f64>>,
    /// Knot of each entry of `points`, increasing.
    knots: Vec<f64>,
}

impl CatmullRom {
    /// The spline through `points` (at least one, all of one length) with knot exponent
    /// `alpha` (0.5: centripetal).
    pub fn new(points: &[Vec<f64>], alpha: f64) -> Self {
        let n = points.len();
        let mut all = Vec::with_capacity(n + 2);
        let reflect = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(a, b)| 2.0 * a - b).collect::<Vec<f64>>();
        if n >= 2 {
            all.push(reflect(&points[0], &points[1]));
            all.extend(points.iter().cloned());
            all.push(reflect(&points[n - 1], &points[n - 2]));
        } else {
            all.extend(points.iter().cloned());
        }
        let mut knots = vec![0.0];
        for w in all.windows(2) {
            // A tiny floor keeps coincident points from dividing by zero.
            let step = distance(&w[0], &w[1]).powf(alpha).max(1e-9);
            knots.push(knots[knots.len() - 1] + step);
        }
        Self { points: all, knots }
    }

    /// Number of spans (points − 1).
    pub fn spans(&self) -> usize {
        self.points.len().saturating_sub(3)
    }

    /// Knot of input point `i` (0 ≤ i ≤ spans).
    pub fn knot(&self, i: usize) -> f64 {
        self.knots[(i + 1).min(self.knots.len() - 1)]
    }

    /// The point at local parameter `u` ∈ [0, 1] of span `span` (from point `span` to
    /// `span + 1`), linear in the knot parameter.
    pub fn eval(&self, span: usize, u: f64) -> Vec<f64> {
        if self.spans() == 0 {
            return self.points.first().cloned().unwrap_or_default();
        }
        let span = span.min(self.spans() - 1);
        let t = &self.knots[span..span + 4];
        let tau = t[1] + u.clamp(0.0, 1.0) * (t[2] - t[1]);
        self.eval_span(span, tau)
    }

    /// The point at global knot parameter `tau` (clamped to the curve).
    pub fn at(&self, tau: f64) -> Vec<f64> {
        if self.spans() == 0 {
            return self.points.first().cloned().unwrap_or_default();
        }
        let tau = tau.clamp(self.knot(0), self.knot(self.spans()));
        let span = (0..self.spans()).find(|&s| tau <= self.knot(s + 1)).unwrap_or(self.spans() - 1);
        self.eval_span(span, tau)
    }

    /// `samples + 1` points of span `span`, evenly spaced in the knot parameter.
    pub fn sample_span(&self, span: usize, samples: usize) -> Vec<Vec<f64>> {
        (0..=samples.max(1)).map(|j| self.eval(span, j as f64 / samples.max(1) as f64)).collect()
    }

    /// `samples` points per span through the whole curve (shared ends counted once).
    pub fn sample_all(&self, samples: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.eval(0, 0.0)];
        for s in 0..self.spans() {
            out.extend(self.sample_span(s, samples).into_iter().skip(1));
        }
        out
    }

    fn eval_span(&self, span: usize, tau: f64) -> Vec<f64> {
        let [p0, p1, p2, p3] = [0, 1, 2, 3].map(|j| &self.points[span + j]);
        let [t0, t1, t2, t3] = [0, 1, 2, 3].map(|j| self.knots[span + j]);
        let lerp = |a: &[f64], b: &[f64], ta: f64, tb: f64| -> Vec<f64> {
            let w = (tau - ta) / (tb - ta);
            a.iter().zip(b).map(|(x, y)| (1.0 - w) * x + w * y).collect()
        };
        let a1 = lerp(p0, p1, t0, t1);
        let a2 = lerp(p1, p2, t1, t2);
        let a3 = lerp(p2, p3, t2, t3);
        let b1 = lerp(&a1, &a2, t0, t2);
        let b2 = lerp(&a2, &a3, t1, t3);
        lerp(&b1, &b2, t1, t2)
    }
}

/// Euclidean distance of two points.
pub fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// The straight line from `a` to `b` at `u` ∈ [0, 1].
pub fn lerp(a: &[f64], b: &[f64], u: f64) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| (1.0 - u) * x + u * y).collect()
}
