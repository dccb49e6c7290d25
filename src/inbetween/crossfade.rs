//! `crossfade`: the plain dissolve (1 − t)·f_A + t·f_B, the baseline every other method has to
//! beat.

use super::Span;

/// The dissolve at each of the span's weights.
pub fn crossfade(res: usize, span: &Span) -> Vec<Vec<f32>> {
    let (fa, fb) = span.planar_keys(res);
    span.ts.iter().map(|&t| fa.iter().zip(fb.iter()).map(|(p, q)| (1.0 - t) * p + t * q).collect()).collect()
}
