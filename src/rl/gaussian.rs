//! The policy's action distribution: a diagonal Gaussian with a state-dependent mean (the actor MLP's output)
//! and a learned, state-independent log standard deviation, as in CleanRL's `ppo_continuous_action.py`.
//!
//! Every loss in the trainer (PPO clip, entropy, SIL, PSIL, FAL) touches the actor only through `log π(a|s)` or
//! the entropy, so these closed forms and their derivatives are the one place the actor head's gradient is
//! defined. Computed in f64 so finite-difference checks are meaningful.

use ndarray::Array2;

/// Gradient of one scalar actor-loss term with respect to the Gaussian head over a batch of `n` samples:
/// `d_mean` is `n × 2` (∂L/∂μ per sample, already divided by whatever the term averages over) and
/// `d_log_std` is ∂L/∂logσ. Every actor loss term (PPO clip, entropy, SIL, PSIL, FAL) returns its value with
/// one of these, so the unified objective (Eq. 9) is a weighted sum of `HeadGrad`s fed to one backward pass.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadGrad {
    /// ∂L/∂μ, one row per sample.
    pub d_mean: Array2<f32>,
    /// ∂L/∂logσ (shared across samples).
    pub d_log_std: [f64; 2],
}

impl HeadGrad {
    /// A zero gradient for `n` samples.
    pub fn zeros(n: usize) -> Self {
        Self { d_mean: Array2::zeros((n, 2)), d_log_std: [0.0; 2] }
    }
}

/// `0.5 · ln(2π)`.
pub const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// `log N(a; μ, diag(exp(log_std))²)` for one sample.
pub fn log_prob(mean: &[f32], log_std: &[f32], action: &[f32]) -> f64 {
    debug_assert_eq!(mean.len(), log_std.len());
    debug_assert_eq!(mean.len(), action.len());
    let mut lp = 0.0f64;
    for ((&m, &ls), &a) in mean.iter().zip(log_std).zip(action) {
        let ls = ls as f64;
        let z = (a as f64 - m as f64) * (-ls).exp();
        lp += -0.5 * z * z - ls - HALF_LN_2PI;
    }
    lp
}

/// Gradient of [`log_prob`]: writes `∂logπ/∂μ_j = (a_j − μ_j)/σ_j²` into `d_mean` and *adds*
/// `∂logπ/∂logσ_j = ((a_j − μ_j)/σ_j)² − 1`, scaled by `scale`, into `d_log_std`; `d_mean` is scaled too.
/// Accumulating lets a caller sum a weighted loss over a batch without temporaries.
pub fn log_prob_grad(
    mean: &[f32],
    log_std: &[f32],
    action: &[f32],
    scale: f64,
    d_mean: &mut [f32],
    d_log_std: &mut [f64],
) {
    for j in 0..mean.len() {
        let ls = log_std[j] as f64;
        let inv_var = (-2.0 * ls).exp();
        let diff = action[j] as f64 - mean[j] as f64;
        d_mean[j] = (scale * diff * inv_var) as f32;
        d_log_std[j] += scale * (diff * diff * inv_var - 1.0);
    }
}

/// Differential entropy of the diagonal Gaussian, `Σ_j (½ + ½ln2π + logσ_j)`; its gradient w.r.t. each
/// `logσ_j` is 1 and w.r.t. the mean 0.
pub fn entropy(log_std: &[f32]) -> f64 {
    log_std.iter().map(|&ls| 0.5 + HALF_LN_2PI + ls as f64).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_prob_matches_closed_form_standard_normal() {
        // N(0,1) in 2-D at the origin: -ln(2π).
        let lp = log_prob(&[0.0, 0.0], &[0.0, 0.0], &[0.0, 0.0]);
        assert!((lp + (2.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
        // σ = e^0.5, a − μ = 1: −½·e^{−1} − 0.5 − ½ln2π per axis.
        let lp1 = log_prob(&[1.0], &[0.5], &[2.0]);
        let expect = -0.5 * (-1.0f64).exp() - 0.5 - HALF_LN_2PI;
        assert!((lp1 - expect).abs() < 1e-6);
    }

    #[test]
    fn entropy_matches_closed_form() {
        // H = ½ ln(2πe σ²) per axis.
        let ls = [0.3f32, -0.7];
        let expect: f64 = ls
            .iter()
            .map(|&l| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * (2.0 * l as f64).exp()).ln())
            .sum();
        assert!((entropy(&ls) - expect).abs() < 1e-6);
    }

    #[test]
    fn log_prob_grad_matches_finite_differences() {
        let mean = [0.3f32, -0.2];
        let ls = [-0.4f32, 0.1];
        let a = [0.9f32, -1.1];
        let mut dm = [0.0f32; 2];
        let mut dl = [0.0f64; 2];
        log_prob_grad(&mean, &ls, &a, 1.0, &mut dm, &mut dl);
        let h = 1e-3f32;
        for j in 0..2 {
            let (mut mp, mut mm) = (mean, mean);
            mp[j] += h;
            mm[j] -= h;
            let fd = (log_prob(&mp, &ls, &a) - log_prob(&mm, &ls, &a)) / (2.0 * h as f64);
            assert!((fd - dm[j] as f64).abs() < 1e-3, "d_mean[{j}] {fd} vs {}", dm[j]);
            let (mut lp, mut lm) = (ls, ls);
            lp[j] += h;
            lm[j] -= h;
            let fd = (log_prob(&mean, &lp, &a) - log_prob(&mean, &lm, &a)) / (2.0 * h as f64);
            assert!((fd - dl[j]).abs() < 1e-3, "d_log_std[{j}] {fd} vs {}", dl[j]);
        }
    }
}
