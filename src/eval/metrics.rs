//! The paper's evaluation metrics (Section IV-A): SR, CR, SPL, SCT, with 95% Wilson intervals for the rates.

use crate::sim::{EpisodeRecord, Outcome};
use serde::{Deserialize, Serialize};

/// Aggregate metrics over a set of episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Success rate.
    pub sr: f64,
    /// Collision rate (walls included).
    pub cr: f64,
    /// Timeout rate.
    pub timeout: f64,
    /// Success weighted by path length: `(1/N) Σ S_i · L_i / max(P_i, L_i)`.
    pub spl: f64,
    /// Success weighted by completion time: `(1/N) Σ S_i · T_opt,i / max(T_act,i, T_opt,i)`, `T_opt = L/v_max`.
    pub sct: f64,
    /// 95% Wilson interval of SR.
    pub sr_ci: [f64; 2],
    /// 95% Wilson interval of CR.
    pub cr_ci: [f64; 2],
    /// Number of episodes N.
    pub episodes: usize,
    /// Mean travelled path length P over all episodes (m).
    pub mean_path_length: f64,
    /// Mean episode time over all episodes (s).
    pub mean_time_s: f64,
}

/// 95% Wilson score interval for `k` successes in `n` trials.
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Metrics of `records`; `v_max` gives T_opt.
pub fn compute(records: &[EpisodeRecord], v_max: f32) -> Metrics {
    let n = records.len();
    let count = |o: Outcome| records.iter().filter(|r| r.outcome == o).count();
    let (ks, kc, kt) = (count(Outcome::Success), count(Outcome::Collision), count(Outcome::Timeout));
    let nf = n.max(1) as f64;
    let mut spl = 0.0;
    let mut sct = 0.0;
    for r in records.iter().filter(|r| r.outcome == Outcome::Success) {
        let l = r.start_goal_distance as f64;
        spl += l / (r.path_length as f64).max(l);
        let t_opt = l / v_max as f64;
        sct += t_opt / (r.time_s as f64).max(t_opt);
    }
    Metrics {
        sr: ks as f64 / nf,
        cr: kc as f64 / nf,
        timeout: kt as f64 / nf,
        spl: spl / nf,
        sct: sct / nf,
        sr_ci: wilson_interval(ks, n),
        cr_ci: wilson_interval(kc, n),
        episodes: n,
        mean_path_length: records.iter().map(|r| r.path_length as f64).sum::<f64>() / nf,
        mean_time_s: records.iter().map(|r| r.time_s as f64).sum::<f64>() / nf,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(outcome: Outcome, l: f32, p: f32, t: f32) -> EpisodeRecord {
        EpisodeRecord {
            env: 0,
            episode: 0,
            outcome,
            steps: (t / 0.1).round() as u32,
            path_length: p,
            start_goal_distance: l,
            time_s: t,
            episode_return: 0.0,
        }
    }

    #[test]
    fn spl_sct_sr_cr_on_hand_made_episodes() {
        let records = [
            // Straight at full speed: L = P = 1 m, T = 2 s = T_opt → 1 and 1.
            rec(Outcome::Success, 1.0, 1.0, 2.0),
            // A detour twice the straight line, at half speed: L/P = 0.5, T_opt/T = 4/16 = 0.25.
            rec(Outcome::Success, 2.0, 4.0, 16.0),
            // A failure counts zero in SPL and SCT.
            rec(Outcome::Collision, 1.5, 0.7, 1.4),
            rec(Outcome::Timeout, 1.2, 9.0, 100.0),
        ];
        let m = compute(&records, 0.5);
        assert_eq!(m.episodes, 4);
        assert!((m.sr - 0.5).abs() < 1e-12);
        assert!((m.cr - 0.25).abs() < 1e-12);
        assert!((m.timeout - 0.25).abs() < 1e-12);
        assert!((m.spl - (1.0 + 0.5) / 4.0).abs() < 1e-9, "spl {}", m.spl);
        assert!((m.sct - (1.0 + 0.25) / 4.0).abs() < 1e-9, "sct {}", m.sct);
        // A path shorter than L (cannot happen physically, but max() guards it) caps at 1.
        let m2 = compute(&[rec(Outcome::Success, 1.0, 0.9, 1.0)], 0.5);
        assert!((m2.spl - 1.0).abs() < 1e-12 && (m2.sct - 1.0).abs() < 1e-12);
    }

    #[test]
    fn wilson_interval_matches_reference_values() {
        // 92 of 100: the textbook Wilson 95% interval is [0.850, 0.959].
        let [lo, hi] = wilson_interval(92, 100);
        assert!((lo - 0.8498).abs() < 1e-3 && (hi - 0.9588).abs() < 1e-3, "{lo} {hi}");
        // 0 of 200 is not a zero-width interval.
        let [lo, hi] = wilson_interval(0, 200);
        assert!(lo.abs() < 1e-12, "{lo}");
        assert!(hi > 0.015 && hi < 0.02, "{hi}");
    }
}
