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

/// `log(1 − tanh²u)`, computed without cancellation for large `|u|`: `2·(ln2 − |u| − ln(1 + e^{−2|u|}))`.
pub fn log_one_minus_tanh_sq(u: f64) -> f64 {
    let a = u.abs();
    2.0 * (std::f64::consts::LN_2 - a - (-2.0 * a).exp().ln_1p())
}

/// Log-density of the *executed* action of a tanh-squashed Gaussian, `a = a_max·tanh(u)` with
/// `u ~ N(μ, σ²)`, at the pre-squash sample `u` (what the trainer stores):
/// `log N(u; μ, σ) − Σ_j log(a_max·(1 − tanh²u_j))`. Finite for every finite `u`, however saturated `a` is.
/// The Jacobian does not depend on μ or σ, so [`log_prob_grad`] is also this function's gradient.
pub fn squashed_log_prob(mean: &[f32], log_std: &[f32], u: &[f32], a_max: f32) -> f64 {
    let jac: f64 = u.iter().map(|&x| (a_max as f64).ln() + log_one_minus_tanh_sq(x as f64)).sum();
    log_prob(mean, log_std, u) - jac
}

/// Nodes of 16-point Gauss–Hermite quadrature for the standard normal (`E[f(ε)] ≈ Σ w_k f(ε_k)`, exact for
/// polynomials up to degree 31).
const GH_NODES: [f64; 16] = [
    6.6308781983931295,
    5.472225705949343,
    4.492955302520012,
    3.6008736241715487,
    2.760245047630702,
    1.9519803457163336,
    1.1638291005549648,
    0.3867606045005574,
    -0.3867606045005574,
    -1.1638291005549648,
    -1.9519803457163336,
    -2.760245047630702,
    -3.6008736241715487,
    -4.492955302520012,
    -5.472225705949343,
    -6.6308781983931295,
];
/// Weights of [`GH_NODES`] (they sum to 1).
const GH_WEIGHTS: [f64; 16] = [
    1.4978147231618293e-10,
    1.3094732162868184e-07,
    1.5300032162487265e-05,
    0.0005259849265739091,
    0.0072669376011847316,
    0.047284752354014005,
    0.15833837275094903,
    0.286568521238012,
    0.286568521238012,
    0.15833837275094964,
    0.047284752354014005,
    0.0072669376011847316,
    0.0005259849265739091,
    1.5300032162487265e-05,
    1.309473216286828e-07,
    1.4978147231618293e-10,
];

/// Entropy of one axis of the tanh-squashed Gaussian, `H = ½ + ½ln2π + logσ + E_ε[log(a_max(1 − tanh²(μ+σε)))]`
/// (the Gaussian's entropy plus the expected log-Jacobian), with its derivatives `(H, ∂H/∂μ, ∂H/∂logσ)`. The
/// expectation has no closed form; 16-point Gauss–Hermite quadrature makes it a smooth, deterministic
/// function of (μ, σ), so its gradient is exact for what is computed. `∂/∂u log(1 − tanh²u) = −2 tanh u`:
/// the entropy falls as the mean moves into saturation, which is what keeps a squashed policy's mean off
/// the bounds when `ent_coef > 0`.
pub fn squashed_entropy_1d(mean: f64, log_std: f64, a_max: f64) -> (f64, f64, f64) {
    let sigma = log_std.exp();
    let (mut j, mut dj_dm, mut dj_dls) = (0.0, 0.0, 0.0);
    for (&e, &w) in GH_NODES.iter().zip(&GH_WEIGHTS) {
        let u = mean + sigma * e;
        let du = -2.0 * u.tanh();
        j += w * log_one_minus_tanh_sq(u);
        dj_dm += w * du;
        dj_dls += w * du * sigma * e;
    }
    (0.5 + HALF_LN_2PI + log_std + a_max.ln() + j, dj_dm, 1.0 + dj_dls)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squashed_log_prob_is_the_change_of_variables_and_finite_when_saturated() {
        // Against the 1-D density of a = tanh(u) by finite differences of the CDF: P(a ≤ x) = Φ((atanh x − μ)/σ).
        let (m, ls) = (0.4f32, -0.3f32);
        let phi = |z: f64| 0.5 * (1.0 + erf(z / std::f64::consts::SQRT_2));
        for &u in &[-1.2f32, 0.0, 0.7, 2.0] {
            let x = (u as f64).tanh();
            let h = 1e-5;
            let cdf = |x: f64| phi((x.atanh() - m as f64) / (ls as f64).exp());
            let density = (cdf(x + h) - cdf(x - h)) / (2.0 * h);
            let lp = squashed_log_prob(&[m, 0.0], &[ls, 0.0], &[u, 0.0], 1.0) - log_prob(&[0.0], &[0.0], &[0.0]);
            assert!((lp - density.ln()).abs() < 1e-4, "u={u}: {lp} vs {}", density.ln());
        }
        // A saturated sample (tanh(10) rounds to 1 in f32, so atanh of the executed action is infinite) keeps a
        // finite log-prob, as the trainer stores u: a high density, since the mass piles up at the bound.
        assert_eq!((10.0f32.tanh(), (-10.0f32).tanh()), (1.0, -1.0));
        let lp = squashed_log_prob(&[10.0, -10.0], &[0.0, 0.0], &[10.0, -10.0], 1.0);
        assert!(lp.is_finite() && lp > 30.0, "{lp}");
        let far = squashed_log_prob(&[0.0, 0.0], &[0.0, 0.0], &[30.0, -30.0], 1.0);
        assert!(far.is_finite(), "{far}");
    }

    /// Abramowitz–Stegun 7.1.26 is not exact enough; a series is, for the small arguments used here.
    fn erf(x: f64) -> f64 {
        let mut sum = 0.0;
        let mut term = x;
        for n in 0..200 {
            sum += term / (2 * n + 1) as f64;
            term *= -x * x / (n + 1) as f64;
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    }

    #[test]
    fn squashed_entropy_matches_monte_carlo_and_its_gradient_finite_differences() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        for &(m, ls) in &[(0.0, -1.0), (0.5, 0.2), (-1.5, 0.5)] {
            let (h, dm, dls) = squashed_entropy_1d(m, ls, 1.0);
            // Monte Carlo of −E[log p(a)] over samples of a = tanh(u).
            let n = 400_000;
            let mut mc = 0.0;
            for _ in 0..n {
                let (z, _) = {
                    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
                    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos(), 0.0)
                };
                let u = m + ls.exp() * z;
                mc -= -0.5 * z * z - ls - HALF_LN_2PI - log_one_minus_tanh_sq(u);
            }
            mc /= n as f64;
            assert!((h - mc).abs() < 0.01, "({m}, {ls}): quadrature {h} vs Monte Carlo {mc}");
            let e = 1e-5;
            let fd_m = (squashed_entropy_1d(m + e, ls, 1.0).0 - squashed_entropy_1d(m - e, ls, 1.0).0) / (2.0 * e);
            let fd_s = (squashed_entropy_1d(m, ls + e, 1.0).0 - squashed_entropy_1d(m, ls - e, 1.0).0) / (2.0 * e);
            assert!((fd_m - dm).abs() < 1e-6 && (fd_s - dls).abs() < 1e-6, "({m}, {ls}): {dm} {dls} vs {fd_m} {fd_s}");
        }
        // Small σ at μ = 0: the squash is the identity to first order, so H is the Gaussian's.
        let (h, _, _) = squashed_entropy_1d(0.0, -6.0, 1.0);
        assert!((h - (0.5 + HALF_LN_2PI - 6.0)).abs() < 1e-4);
        // log(1 − tanh²) is finite far out, where the naive formula is −inf.
        assert!((log_one_minus_tanh_sq(40.0) - 2.0 * (std::f64::consts::LN_2 - 40.0)).abs() < 1e-9);
    }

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
