//! PER-style proportional sampling: sum-tree frequencies against priorities (χ²), importance weights against
//! their formula, and B_PSIL's FIFO eviction keeping the priorities consistent.

use dfps_nav::contract::{ObservationContract, OBS_DIM};
use dfps_nav::rl::psil::{importance_weights, trajectory_score, PsilBuffer, PsilConfig};
use dfps_nav::rl::sum_tree::SumTree;
use dfps_nav::rl::trajectory::Trajectory;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Pearson's χ² of observed counts against expected probabilities (categories with p = 0 must be empty).
fn chi_squared(counts: &[u64], probs: &[f64], n: u64) -> f64 {
    let mut chi = 0.0;
    for (&c, &p) in counts.iter().zip(probs) {
        if p == 0.0 {
            assert_eq!(c, 0, "a zero-priority leaf was sampled");
            continue;
        }
        let e = p * n as f64;
        chi += (c as f64 - e).powi(2) / e;
    }
    chi
}

#[test]
fn sum_tree_frequencies_match_priorities() {
    // 300 leaves over 5 blocks (not a power of two), priorities 0..12 with zeros, rewritten once ring-style.
    let cap = 300;
    let mut t = SumTree::new(cap).unwrap();
    for i in 0..cap {
        t.set(i, ((i * 7) % 13) as f64).unwrap();
    }
    t.set_run(250, 100, 3.5).unwrap(); // wraps: leaves 250..300 and 0..50
    let probs: Vec<f64> = (0..cap).map(|i| t.probability(i)).collect();
    assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    let df = probs.iter().filter(|&&p| p > 0.0).count() as f64 - 1.0;
    // χ²(df) has mean df and sd √(2df); 6 sd above the mean is p ≈ 1e-7 for these df.
    let threshold = df + 6.0 * (2.0 * df).sqrt();

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let n = 400_000u64;
    let mut counts = vec![0u64; cap];
    for _ in 0..n {
        counts[t.find(rng.random::<f64>() * t.total()).unwrap()] += 1;
    }
    let chi = chi_squared(&counts, &probs, n);
    assert!(chi < threshold, "independent draws: χ² = {chi:.1} ≥ {threshold:.1} (df {df})");

    // Stratified batches are marginally proportional too.
    let mut counts = vec![0u64; cap];
    for _ in 0..(n / 1000) {
        for i in t.sample_stratified(1000, &mut rng).unwrap() {
            counts[i] += 1;
        }
    }
    let chi_s = chi_squared(&counts, &probs, n);
    assert!(chi_s < threshold, "stratified draws: χ² = {chi_s:.1} ≥ {threshold:.1}");

    // Negative control: uniform sampling over the positive leaves is rejected by the same statistic.
    let positive: Vec<usize> = (0..cap).filter(|&i| probs[i] > 0.0).collect();
    let mut counts = vec![0u64; cap];
    for _ in 0..n {
        counts[positive[rng.random_range(0..positive.len())]] += 1;
    }
    let chi_u = chi_squared(&counts, &probs, n);
    assert!(chi_u > 10.0 * threshold, "uniform sampling should fail: χ² = {chi_u:.1}");
}

#[test]
fn importance_weights_match_formula() {
    // N = 4, P = [1/2, 1/4, 1/8], β = 0.5: raw (N·P)^−β = [2^−½, 1, 2^½], normalised by the max 2^½.
    let w = importance_weights(&[0.5, 0.25, 0.125], 4, 0.5);
    let expect = [0.5f32, std::f32::consts::FRAC_1_SQRT_2, 1.0];
    for (a, b) in w.iter().zip(expect) {
        assert!((a - b).abs() < 1e-6, "{w:?}");
    }
    // β = 0: no correction; β = 1 with equal probabilities: all ones.
    assert_eq!(importance_weights(&[0.5, 0.1], 10, 0.0), vec![1.0, 1.0]);
    assert_eq!(importance_weights(&[0.25, 0.25], 4, 1.0), vec![1.0, 1.0]);
}

/// A success of `len` steps whose velocity changes by `dv` each step (Eq. 7's smoothness term is (len−1)·dv).
/// Step `t` of trajectory `id` has goal `[id, t]`.
fn success(id: f32, len: usize, dv: f32) -> Trajectory {
    let mut tr = Trajectory::new(OBS_DIM);
    for t in 0..len {
        let mut o = vec![0.8f32; OBS_DIM];
        o[0] = id;
        o[1] = t as f32;
        let sign = if t % 2 == 0 { 1.0 } else { -1.0 };
        tr.push(&o, &[0.1, -0.1], 0.5, [sign * dv / 2.0, 0.0]);
    }
    tr
}

#[test]
fn psil_priorities_follow_scores_through_fifo_eviction() {
    let alpha = 0.6;
    let cfg = PsilConfig { capacity: 50, batch_size: 64, alpha, ..Default::default() };
    let mut buf = PsilBuffer::new(cfg.clone(), &ObservationContract::default()).unwrap();
    let trajs = [success(0.0, 20, 0.2), success(1.0, 20, 0.05), success(2.0, 20, 0.01)];
    let scores: Vec<f64> = trajs.iter().map(|t| buf.add_trajectory(t).unwrap()).collect();
    for (t, s) in trajs.iter().zip(&scores) {
        assert_eq!(*s, trajectory_score(t, cfg.w_eff, cfg.w_smooth, cfg.eta).unwrap());
    }
    assert!(scores[0] < scores[1] && scores[1] < scores[2], "smoother successes score higher: {scores:?}");
    assert_eq!(buf.len(), 50);
    // The third trajectory overwrote slots 40..50 and 0..10: trajectory 0 keeps 10 samples, 1 and 2 have 20.
    let live = [10.0, 20.0, 20.0];
    let mass: Vec<f64> = (0..3).map(|k| live[k] * scores[k].powf(alpha)).collect();
    let total: f64 = mass.iter().sum();
    for slot in 0..50 {
        let owner = match slot {
            0..10 | 40..50 => 2,
            10..20 => 0,
            _ => 1,
        };
        let expect = scores[owner].powf(alpha) / total;
        assert!((buf.probability(slot) - expect).abs() < 1e-6 * expect, "slot {slot}");
    }

    // Sampled composition matches the priority mass, and the IS weights match (N·P)^−β / max.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let beta = cfg.beta_at(0.25);
    let mut counts = [0u64; 3];
    let rounds = 300;
    for _ in 0..rounds {
        let b = buf.sample(64, beta, &mut rng).unwrap();
        assert_eq!(b.obs.dim(), (64, OBS_DIM));
        let raw: Vec<f64> = b.slots.iter().map(|&s| (50.0 * buf.probability(s)).powf(-beta)).collect();
        let max = raw.iter().cloned().fold(0.0, f64::max);
        for (k, &s) in b.slots.iter().enumerate() {
            assert!((b.weights[k] as f64 - raw[k] / max).abs() < 1e-6);
            let id = b.obs[[k, 0]] as usize;
            counts[id] += 1;
            // Every row is the stored step of its trajectory, with its score as the scalar.
            // (Recovered from the f32 priority S^α, so within f32 rounding, not bit-exact.)
            let want = scores[id] as f32;
            assert!((b.scalars[k] - want).abs() <= 1e-5 * want.abs(), "{} vs {want}", b.scalars[k]);
            let _ = s;
        }
    }
    let probs: Vec<f64> = mass.iter().map(|m| m / total).collect();
    let chi = chi_squared(&counts, &probs, rounds * 64);
    assert!(chi < 2.0 + 6.0 * 2.0, "trajectory composition χ² = {chi:.2}, counts {counts:?}");
}

#[test]
fn sampling_an_empty_buffer_is_an_error_not_a_panic() {
    let cfg = PsilConfig { capacity: 10, ..Default::default() };
    let buf = PsilBuffer::new(cfg, &ObservationContract::default()).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let e = buf.sample(4, 0.4, &mut rng).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
}
