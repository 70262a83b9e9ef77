//! PSIL's score (Eq. 7) and loss (Eq. 8), and the SIL baseline's loss, checked by hand and against central
//! finite differences in f64.

use dfps_nav::contract::{ObservationContract, OBS_DIM};
use dfps_nav::rl::gaussian::{log_prob, HeadGrad};
use dfps_nav::rl::psil::{psil_loss, trajectory_score, PsilConfig};
use dfps_nav::rl::sil::{sil_loss, SilBuffer, SilConfig};
use dfps_nav::rl::trajectory::Trajectory;
use ndarray::{array, Array1, Array2};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

fn with_velocities(v: &[[f32; 2]]) -> Trajectory {
    let mut tr = Trajectory::new(OBS_DIM);
    for &vt in v {
        tr.push(&vec![0.5; OBS_DIM], &[0.0, 0.0], 0.0, vt);
    }
    tr
}

#[test]
fn eq7_score_on_a_known_velocity_sequence() {
    // ‖Δv‖ = 0.1, 0.1, 0.1 → Σ = 0.3; T = 4. S = 1/4 + 0.5/(0.3 + η).
    let tr = with_velocities(&[[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.2, 0.1]]);
    let s = trajectory_score(&tr, 1.0, 0.5, 1e-3).unwrap();
    assert!((s - (0.25 + 0.5 / 0.301)).abs() < 1e-6, "{s}");
    // A diagonal step counts its Euclidean norm: ‖(0.3, 0.4)‖ = 0.5.
    let s = trajectory_score(&with_velocities(&[[0.0, 0.0], [0.3, 0.4]]), 1.0, 0.5, 1e-3).unwrap();
    assert!((s - (0.5 + 0.5 / 0.501)).abs() < 1e-6, "{s}");
    // One step: no velocity change, the smoothness term is w_smooth/η (η caps it).
    let d = PsilConfig::default();
    let s = trajectory_score(&with_velocities(&[[0.2, 0.0]]), d.w_eff, d.w_smooth, d.eta).unwrap();
    assert!((s - (1.0 + 500.0)).abs() < 1e-9);
    assert!(trajectory_score(&with_velocities(&[]), 1.0, 0.5, 1e-3).is_err());
}

/// Check every entry of `g` against central differences of `f(means, log_std)`.
fn check_head_grad(g: &HeadGrad, m: &Array2<f32>, ls: &[f32; 2], f: impl Fn(&Array2<f32>, &[f32; 2]) -> f64) {
    let h = 1e-3f32;
    for i in 0..m.nrows() {
        for j in 0..2 {
            let (mut mp, mut mm) = (m.clone(), m.clone());
            mp[[i, j]] += h;
            mm[[i, j]] -= h;
            let fd = (f(&mp, ls) - f(&mm, ls)) / (2.0 * h as f64);
            let an = g.d_mean[[i, j]] as f64;
            assert!((fd - an).abs() < 1e-4 * (1.0 + an.abs()), "d_mean[{i},{j}] fd {fd} vs {an}");
        }
    }
    for j in 0..2 {
        let (mut lp, mut lm) = (*ls, *ls);
        lp[j] += h;
        lm[j] -= h;
        let fd = (f(m, &lp) - f(m, &lm)) / (2.0 * h as f64);
        let an = g.d_log_std[j];
        assert!((fd - an).abs() < 1e-4 * (1.0 + an.abs()), "d_log_std[{j}] fd {fd} vs {an}");
    }
}

#[test]
fn psil_loss_value_and_gradient() {
    let m = array![[0.3f32, -0.2], [0.1, 0.4], [-0.5, 0.0]];
    let a = array![[0.9f32, -1.1], [0.0, 0.2], [-0.3, 0.8]];
    let w = array![1.0f32, 0.5, 0.25];
    let ls = [-0.4f32, 0.1];
    let (l, g) = psil_loss(m.view(), &ls, a.view(), w.view()).unwrap();
    let by_hand: f64 =
        (0..3).map(|i| -(w[i] as f64) * log_prob(&[m[[i, 0]], m[[i, 1]]], &ls, &[a[[i, 0]], a[[i, 1]]])).sum::<f64>()
            / 3.0;
    assert!((l - by_hand).abs() < 1e-12);
    check_head_grad(&g, &m, &ls, |m, ls| psil_loss(m.view(), ls, a.view(), w.view()).unwrap().0);

    // Descending L_PSIL raises log π of the stored action.
    let lr = 0.05;
    let before = log_prob(&[m[[0, 0]], m[[0, 1]]], &ls, &[a[[0, 0]], a[[0, 1]]]);
    let m2 = [m[[0, 0]] - lr * g.d_mean[[0, 0]], m[[0, 1]] - lr * g.d_mean[[0, 1]]];
    let ls2 = [ls[0] - lr * g.d_log_std[0] as f32, ls[1] - lr * g.d_log_std[1] as f32];
    assert!(log_prob(&m2, &ls2, &[a[[0, 0]], a[[0, 1]]]) > before);
}

#[test]
fn sil_loss_gradients_and_positive_part() {
    let m = array![[0.3f32, -0.2], [0.1, 0.4], [-0.5, 0.0], [0.2, 0.2]];
    let a = array![[0.9f32, -1.1], [0.0, 0.2], [-0.3, 0.8], [0.1, 0.1]];
    let ls = [-0.4f32, 0.1];
    // Rows 0, 2, 3 beat the critic; row 1 does not.
    let returns = array![2.0f32, -1.0, 0.7, 1.5];
    let values = array![0.5f32, 0.0, 0.2, 1.0];
    let isw = array![1.0f32, 0.8, 0.6, 0.9];
    let cfg = SilConfig::default();
    let out = sil_loss(m.view(), &ls, a.view(), returns.view(), values.view(), isw.view(), &cfg).unwrap();
    let expect_adv = [1.5, 0.0, 0.7f32 as f64 - 0.2f32 as f64, 0.5];
    for (a, e) in out.advantages.iter().zip(expect_adv) {
        assert!((a - e).abs() < 1e-12, "{:?}", out.advantages);
    }
    assert_eq!(out.valid_fraction, 0.75);
    // Row 1 (R < V) contributes no gradient at all.
    assert_eq!((out.head.d_mean[[1, 0]], out.head.d_mean[[1, 1]], out.d_value[1]), (0.0, 0.0, 0.0));
    let f = |m: &Array2<f32>, ls: &[f32; 2], v: &Array1<f32>| {
        sil_loss(m.view(), ls, a.view(), returns.view(), v.view(), isw.view(), &cfg).unwrap().loss
    };
    // The policy term's advantage is a stop-gradient: differentiate the policy part w.r.t. the head…
    check_head_grad(&out.head, &m, &ls, |m, ls| {
        sil_loss(m.view(), ls, a.view(), returns.view(), values.view(), isw.view(), &cfg).unwrap().policy_loss
    });
    // …and the value term w.r.t. V (the policy term's dependence on V through A is stopped by design).
    let h = 1e-3f32;
    for i in 0..4 {
        let (mut vp, mut vm) = (values.clone(), values.clone());
        vp[i] += h;
        vm[i] -= h;
        let val = |v: &Array1<f32>| {
            sil_loss(m.view(), &ls, a.view(), returns.view(), v.view(), isw.view(), &cfg).unwrap().value_loss
        };
        let fd = (val(&vp) - val(&vm)) / (2.0 * h as f64);
        assert!((fd - out.d_value[i] as f64).abs() < 1e-6, "dV[{i}] fd {fd} vs {}", out.d_value[i]);
        assert!(out.d_value[i] <= 0.0, "SIL only ever pulls V up");
    }
    assert!((f(&m, &ls, &values) - out.loss).abs() < 1e-12);

    // −log π beyond max_nlogp: constant term, no gradient.
    let far = array![[9.0f32, 9.0]];
    let o = sil_loss(
        array![[0.0f32, 0.0]].view(),
        &[0.0, 0.0],
        far.view(),
        array![1.0f32].view(),
        array![0.0f32].view(),
        array![1.0f32].view(),
        &cfg,
    )
    .unwrap();
    assert_eq!(o.head.d_mean[[0, 0]], 0.0);
    assert!((o.policy_loss - cfg.max_nlogp).abs() < 1e-12);
}

#[test]
fn sil_buffer_stores_returns_and_reprioritises() {
    let cfg = SilConfig { capacity: 8, gamma: 0.5, ..Default::default() };
    let mut buf = SilBuffer::new(cfg, &ObservationContract::default()).unwrap();
    let mut tr = Trajectory::new(OBS_DIM);
    for (t, r) in [1.0f32, 0.0, 2.0].into_iter().enumerate() {
        let mut o = vec![0.5f32; OBS_DIM];
        o[0] = t as f32;
        tr.push(&o, &[0.0, 0.0], r, [0.0, 0.0]);
    }
    buf.add_trajectory(&tr).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let b = buf.sample(30, &mut rng).unwrap();
    for k in 0..b.len() {
        let expect = [1.5f32, 1.0, 2.0][b.obs[[k, 0]] as usize];
        assert_eq!(b.scalars[k], expect);
    }
    // After learning that only step 2 still beats the critic, almost every draw is step 2.
    buf.update_priorities(&[0, 1, 2], &[0.0, 0.0, 1.0]).unwrap();
    let b = buf.sample(100, &mut rng).unwrap();
    assert!(b.slots.iter().filter(|&&s| s == 2).count() >= 99);
    assert!(buf.update_priorities(&[5], &[1.0]).is_err());
}
