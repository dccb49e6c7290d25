//! γ's blend weights: soft weights from each candidate's disagreement with the code, and the
//! least-squares weights whose blend of the candidates' first components comes nearest to the
//! code's, held near the soft ones.

use super::Candidate;

/// Weights from disagreements `err`: `exp(−(e − e_min) / (spread · e_min))`, summing to 1.
pub(super) fn soft_weights(err: &[f32], spread: f32) -> Vec<f32> {
    let least = err.iter().copied().fold(f32::INFINITY, f32::min);
    let scale = (spread * least).max(1e-9);
    let raw: Vec<f32> = err.iter().map(|e| (-(e - least) / scale).exp()).collect();
    let total: f32 = raw.iter().sum();
    raw.iter().map(|w| w / total).collect()
}

/// The weights (summing to 1, none negative) whose blend of the candidates' first components
/// comes nearest to `z`'s, held near `prior` by a ridge: the least squares of
/// `‖Σ w_j a_j − z‖² + ρ ‖w − prior‖²` under `Σ w = 1`, negative weights then cut to 0.
pub(super) fn fitted_weights(candidates: &[Candidate], z: &[f32], prior: &[f32]) -> Vec<f32> {
    let k = candidates.len();
    let n = candidates[0].components.len();
    let mut g = vec![0f64; k * k];
    let mut b = vec![0f64; k];
    for i in 0..k {
        let ai = &candidates[i].components;
        b[i] = (0..n).map(|c| f64::from(ai[c]) * f64::from(z[c])).sum();
        for j in 0..k {
            let aj = &candidates[j].components;
            g[i * k + j] = (0..n).map(|c| f64::from(ai[c]) * f64::from(aj[c])).sum();
        }
    }
    let rho = 0.05 * (0..k).map(|i| g[i * k + i]).sum::<f64>() / k as f64 + 1e-9;
    for i in 0..k {
        g[i * k + i] += rho;
        b[i] += rho * f64::from(prior[i]);
    }
    // w = M⁻¹(b − ν1) with ν such that Σw = 1: solve M u = b and M v = 1.
    let (Some(u), Some(v)) = (solve(&g, &b, k), solve(&g, &vec![1.0; k], k)) else { return prior.to_vec() };
    let nu = (u.iter().sum::<f64>() - 1.0) / v.iter().sum::<f64>();
    let w: Vec<f64> = u.iter().zip(&v).map(|(a, b)| (a - nu * b).max(0.0)).collect();
    let total: f64 = w.iter().sum();
    if total.is_nan() || total <= 1e-9 {
        return prior.to_vec();
    }
    w.iter().map(|x| (x / total) as f32).collect()
}

/// `m x = r` for a symmetric positive definite `k × k` matrix, by Gaussian elimination with
/// partial pivoting; `None` when singular.
fn solve(m: &[f64], r: &[f64], k: usize) -> Option<Vec<f64>> {
    let mut a = m.to_vec();
    let mut x = r.to_vec();
    for col in 0..k {
        let piv = (col..k).max_by(|&i, &j| a[i * k + col].abs().total_cmp(&a[j * k + col].abs()))?;
        if a[piv * k + col].abs() < 1e-12 {
            return None;
        }
        for c in 0..k {
            a.swap(col * k + c, piv * k + c);
        }
        x.swap(col, piv);
        for row in col + 1..k {
            let f = a[row * k + col] / a[col * k + col];
            for c in col..k {
                a[row * k + c] -= f * a[col * k + c];
            }
            x[row] -= f * x[col];
        }
    }
    for col in (0..k).rev() {
        let s: f64 = (col + 1..k).map(|c| a[col * k + c] * x[c]).sum();
        x[col] = (x[col] - s) / a[col * k + col];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(components: &[f32]) -> Candidate {
        Candidate { picture: Vec::new(), components: components.to_vec() }
    }

    #[test]
    fn solve_matches_a_hand_solved_system() {
        // [[4, 1], [1, 3]] x = [1, 2]: x = [1/11, 7/11].
        let x = solve(&[4.0, 1.0, 1.0, 3.0], &[1.0, 2.0], 2).expect("regular");
        assert!((x[0] - 1.0 / 11.0).abs() < 1e-12 && (x[1] - 7.0 / 11.0).abs() < 1e-12, "{x:?}");
        assert!(solve(&[1.0, 2.0, 2.0, 4.0], &[1.0, 1.0], 2).is_none(), "a singular matrix is refused");
    }

    /// Two candidates at the corners of the code space and a code between them: the fitted
    /// weights are the code's mixture (up to the ridge's pull toward the prior), and a third
    /// candidate far from the code gets nothing.
    #[test]
    fn fitted_weights_find_the_mixture_of_the_code() {
        // G = I, ρ = 0.05, b = (0.3, 0.7), prior ½: w = (b + ρ/2) / (1 + ρ), ν = 0.
        let w = fitted_weights(&[candidate(&[1.0, 0.0]), candidate(&[0.0, 1.0])], &[0.3, 0.7], &[0.5, 0.5]);
        assert!((w[0] - 0.325 / 1.05).abs() < 1e-5 && (w[1] - 0.725 / 1.05).abs() < 1e-5, "{w:?}");
        let cands = [candidate(&[1.0, 0.0]), candidate(&[0.0, 1.0]), candidate(&[5.0, 5.0])];
        let w = fitted_weights(&cands, &[0.3, 0.7], &[1.0 / 3.0; 3]);
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6 && w.iter().all(|&x| x >= 0.0), "{w:?}");
        assert!(w[1] > w[0] && w[0] > 10.0 * w[2] && w[2] < 0.02, "{w:?}");
        // Soft weights: the candidate that agrees exactly takes all the weight.
        let soft = soft_weights(&[0.0, 2.0, 4.0], 0.5);
        assert_eq!(soft, vec![1.0, 0.0, 0.0]);
        let soft = soft_weights(&[1.0, 2.0], 1.0);
        assert!((soft[0] - 1.0 / (1.0 + (-1.0f32).exp())).abs() < 1e-6, "{soft:?}");
    }
}
