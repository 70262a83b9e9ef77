//! FAL (paper Eq. 3–6) on hand-worked trajectories, the B_FAL buffer, and the FAL loss's gradient.

use dfps_nav::contract::{ObservationContract, LIDAR_OFFSET, OBS_DIM};
use dfps_nav::rl::fal::{
    evaluation_scores, fal_loss, label_trajectory, segments, weight_fractions, FalBuffer, FalConfig,
};
use dfps_nav::rl::gaussian::log_prob;
use dfps_nav::rl::trajectory::Trajectory;
use dfps_nav::sim::Outcome;
use ndarray::{array, Array1, Array2};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// A collided trajectory with the given rewards; step `t` has goal `[t, −t]` and LiDAR 0.5 m, action `[t, 0.5]`.
fn failed(rewards: &[f32]) -> Trajectory {
    let mut tr = Trajectory::new(OBS_DIM);
    for (t, &r) in rewards.iter().enumerate() {
        let mut o = vec![0.5f32; OBS_DIM];
        o[0] = t as f32;
        o[1] = -(t as f32);
        o[2] = 0.0;
        o[3] = 0.0;
        tr.push(&o, &[t as f32, 0.5], r, [0.0, 0.0]);
    }
    tr.outcome = Some(Outcome::Collision);
    tr
}

/// Rewards whose Eq. 3 scores are exactly `e` (integers, so every comparison below is exact):
/// `r_t = (T−t)·E_t − (T−t−1)·E_{t+1}`.
fn rewards_for_scores(e: &[f32]) -> Vec<f32> {
    let t_len = e.len();
    (0..t_len)
        .map(|t| {
            let rem = (t_len - t) as f32;
            let next = if t + 1 < t_len { (rem - 1.0) * e[t + 1] } else { 0.0 };
            rem * e[t] - next
        })
        .collect()
}

#[test]
fn eq3_scores_are_mean_future_reward() {
    let e = evaluation_scores(&failed(&[1.0, 2.0, 3.0, 6.0]));
    let expect = [12.0 / 4.0, 11.0 / 3.0, 9.0 / 2.0, 6.0];
    for (a, b) in e.iter().zip(expect) {
        assert!((a - b).abs() < 1e-12, "{e:?}");
    }
    assert!(evaluation_scores(&failed(&[])).is_empty());
}

/// Segments of 4: flat, then rising (mean 2, one step above it), then falling (mean −1, one step below it).
/// Steps that *equal* their segment mean get no weight (Eq. 5's inequalities are strict).
#[test]
fn eq5_rise_then_fall_marks_imitate_and_avoid() {
    let target = [0., 0., 0., 0., 1., 3., 2., 2., 1., 1., -1., -5.];
    let rewards = rewards_for_scores(&target);
    assert_eq!(rewards, vec![0., 0., 0., -8., -13., 9., 2., 6., 1., 5., 3., -5.]);
    let tr = failed(&rewards);
    let e = evaluation_scores(&tr);
    for (a, b) in e.iter().zip(target) {
        assert!((a - b as f64).abs() < 1e-12);
    }
    let s = segments(&e, 4);
    assert_eq!(s.len(), 3);
    assert_eq!(s[0].trend, None);
    assert_eq!(s[1].trend, Some(2.0));
    assert_eq!(s[2].trend, Some(-3.0));
    let w = label_trajectory(&tr, 4);
    assert_eq!(w, vec![0, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 1]);
}

/// A longer rise and fall: every above-mean step of the rising segment imitates, every below-mean step of
/// the falling one avoids, and the first segment (no trend) is never marked.
#[test]
fn eq5_marks_all_salient_steps_and_never_the_first_segment() {
    let target = [5., -5., 5., -5., 0., 4., 2., 6., 3., 1., -2., -6.];
    let w = label_trajectory(&failed(&rewards_for_scores(&target)), 4);
    // Segment means: 0, 3 (rising), −1 (falling).
    assert_eq!(w, vec![0, 0, 0, 0, 0, -1, 0, -1, 0, 0, 1, 1]);
}

/// The short tail (T mod seg_len steps) is its own segment with its own mean and trend: here the collision
/// drags the 3-step tail down and its below-mean steps are avoided.
#[test]
fn short_tail_is_its_own_segment() {
    let target = [0., 0., 0., 0., 0., 0., 0., 0., 1., 0., -4.];
    let tr = failed(&rewards_for_scores(&target));
    let e = evaluation_scores(&tr);
    let s = segments(&e, 4);
    assert_eq!(s.len(), 3);
    assert_eq!((s[2].start, s[2].end), (8, 11));
    assert_eq!(s[2].mean, -1.0);
    assert_eq!(label_trajectory(&tr, 4), vec![0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]);
    // A one-step tail can carry no weight.
    let w = label_trajectory(&failed(&rewards_for_scores(&[0., 0., 0., 0., -9.])), 4);
    assert_eq!(w, vec![0; 5]);
}

#[test]
fn buffer_keeps_only_marked_samples_with_their_weights() {
    let cfg = FalConfig { capacity: 100, batch_size: 8, seg_len: 4, ..Default::default() };
    let mut buf = FalBuffer::new(cfg, &ObservationContract::default()).unwrap();
    let target = [0., 0., 0., 0., 1., 3., 2., 2., 1., 1., -1., -5.];
    let stats = buf.add_trajectory(&failed(&rewards_for_scores(&target))).unwrap();
    assert_eq!((stats.steps, stats.imitate, stats.avoid), (12, 1, 1));
    assert_eq!(buf.len(), 2);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let b = buf.sample(200, &mut rng).unwrap();
    assert_eq!(b.obs.dim(), (200, OBS_DIM));
    assert_eq!(b.actions.dim(), (200, 2));
    for k in 0..b.len() {
        // Step 5 imitates, step 11 avoids: the row's goal x is its step index.
        let step = b.obs[[k, 0]];
        let expect = if step == 5.0 { -1.0 } else { 1.0 };
        assert!(step == 5.0 || step == 11.0, "unmarked step {step} in B_FAL");
        assert_eq!(b.weights[k], expect);
        assert_eq!(b.actions[[k, 0]], step);
        assert!((b.obs[[k, LIDAR_OFFSET]] - 0.5).abs() <= 1.0001 / 510.0, "u8 bound R/510");
    }
    let (imitate, avoid) = weight_fractions(b.weights.view());
    assert!((imitate + avoid - 1.0).abs() < 1e-12);
    assert!(imitate > 0.35 && imitate < 0.65, "uniform sampling of 2 samples: {imitate}");
    // A trajectory of the wrong width is refused and stores nothing.
    let mut bad = Trajectory::new(10);
    bad.push(&[0.0; 10], &[0.0, 0.0], -1.0, [0.0, 0.0]);
    assert!(buf.add_trajectory(&bad).is_err());
    assert_eq!(buf.len(), 2);
}

fn loss_at(m: &Array2<f32>, ls: &[f32], a: &Array2<f32>, w: &Array1<f32>, floor: Option<f64>) -> f64 {
    fal_loss(m.view(), ls, a.view(), w.view(), floor).unwrap().0
}

#[test]
fn fal_gradient_matches_central_differences() {
    let m = array![[0.3f32, -0.2], [0.1, 0.4], [-0.5, 0.0]];
    let a = array![[0.9f32, -1.1], [0.0, 0.2], [-0.3, 0.8]];
    let w = array![-1.0f32, 1.0, 1.0];
    let ls = [-0.4f32, 0.1];
    for floor in [None, Some(-5.0)] {
        let (_, g) = fal_loss(m.view(), &ls, a.view(), w.view(), floor).unwrap();
        let h = 1e-3f32;
        for i in 0..3 {
            for j in 0..2 {
                let (mut mp, mut mm) = (m.clone(), m.clone());
                mp[[i, j]] += h;
                mm[[i, j]] -= h;
                let fd = (loss_at(&mp, &ls, &a, &w, floor) - loss_at(&mm, &ls, &a, &w, floor)) / (2.0 * h as f64);
                assert!((fd - g.d_mean[[i, j]] as f64).abs() < 1e-4, "d_mean[{i},{j}] fd {fd} vs {}", g.d_mean[[i, j]]);
            }
        }
        for j in 0..2 {
            let (mut lp, mut lm) = (ls, ls);
            lp[j] += h;
            lm[j] -= h;
            let fd = (loss_at(&m, &lp, &a, &w, floor) - loss_at(&m, &lm, &a, &w, floor)) / (2.0 * h as f64);
            assert!((fd - g.d_log_std[j]).abs() < 1e-4, "d_log_std[{j}] fd {fd} vs {}", g.d_log_std[j]);
        }
    }
}

/// One gradient-descent step on L_FAL raises log π of an imitated action and lowers it for an avoided one.
#[test]
fn imitate_raises_and_avoid_lowers_log_prob() {
    let m = array![[0.2f32, -0.1]];
    let a = array![[0.7f32, 0.3]];
    let ls = [0.0f32, 0.0];
    for (w, rises) in [(-1.0f32, true), (1.0, false)] {
        let (_, g) = fal_loss(m.view(), &ls, a.view(), array![w].view(), Some(-5.0)).unwrap();
        let lr = 0.05;
        let m2 = [m[[0, 0]] - lr * g.d_mean[[0, 0]], m[[0, 1]] - lr * g.d_mean[[0, 1]]];
        let ls2 = [ls[0] - lr * g.d_log_std[0] as f32, ls[1] - lr * g.d_log_std[1] as f32];
        let before = log_prob(&[m[[0, 0]], m[[0, 1]]], &ls, &[a[[0, 0]], a[[0, 1]]]);
        let after = log_prob(&m2, &ls2, &[a[[0, 0]], a[[0, 1]]]);
        assert_eq!(after > before, rises, "w = {w}: log π {before} → {after}");
    }
}

/// What the guard does to training: gradient descent on a lone avoid term drives log π → −∞ without it,
/// and stops at the floor with it.
#[test]
fn guard_bounds_the_avoid_term() {
    let a = [0.5f32, -0.5];
    let run = |floor: Option<f64>| {
        let (mut m, mut ls) = ([0.4f32, -0.4], [0.0f32, 0.0]);
        for _ in 0..2000 {
            let (_, g) =
                fal_loss(array![[m[0], m[1]]].view(), &ls, array![[a[0], a[1]]].view(), array![1.0f32].view(), floor)
                    .unwrap();
            for j in 0..2 {
                m[j] -= 0.1 * g.d_mean[[0, j]];
                ls[j] -= 0.1 * g.d_log_std[j] as f32;
            }
        }
        eprintln!("floor {floor:?}: mean {m:?}, log_std {ls:?}");
        (log_prob(&m, &ls, &a), ls[0].max(ls[1]))
    };
    let (unguarded, ls_unguarded) = run(None);
    let (guarded, ls_guarded) = run(Some(-5.0));
    eprintln!("after 2000 SGD steps: unguarded log π = {unguarded}, guarded = {guarded}");
    assert!(unguarded < -8.0, "unguarded avoid term should keep pushing: log π = {unguarded}");
    // The shared log-std is what runs away: σ grows without bound unguarded, stops near
    // log σ = (−floor − ln 2π)/2 ≈ 1.58 guarded.
    assert!(ls_unguarded > 10.0, "unguarded log σ {ls_unguarded}");
    assert!(ls_guarded < 1.7, "guarded log σ {ls_guarded}");
    assert!((-5.2..=-4.8).contains(&guarded), "guarded avoid term should stop at the floor: log π = {guarded}");
    // Below the floor the guarded term is a constant: zero gradient, loss = w·floor.
    let (l, g) = fal_loss(
        array![[5.0f32, 5.0]].view(),
        &[0.0, 0.0],
        array![[0.0f32, 0.0]].view(),
        array![1.0f32].view(),
        Some(-5.0),
    )
    .unwrap();
    assert_eq!(l, -5.0);
    assert_eq!(g.d_mean[[0, 0]], 0.0);
    assert_eq!(g.d_log_std, [0.0, 0.0]);
}

#[test]
fn loss_rejects_mismatched_shapes() {
    let m = array![[0.0f32, 0.0]];
    let a = array![[0.0f32, 0.0], [1.0, 1.0]];
    assert!(fal_loss(m.view(), &[0.0, 0.0], a.view(), array![1.0f32].view(), None).is_err());
}
