//! The baseline/ablation configs parse, switch on the right experience modules, and a short training run with
//! the flagship's modules fills B_PSIL and B_FAL and produces non-zero L_PSIL and L_FAL terms.

use std::path::Path;

use dfps_nav::rl::config::TrainConfig;
use dfps_nav::rl::psil::experience_modules;
use dfps_nav::rl::train::Trainer;

/// Small buffers so building the modules does not reserve paper-size memory in a test.
const SMALL: [&str; 3] = ["psil_buffer_size=50000", "fal_buffer_size=50000", "sil_buffer_size=50000"];

fn load(name: &str, extra: &[&str]) -> TrainConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(name);
    let sets: Vec<String> = SMALL.iter().chain(extra).map(|s| s.to_string()).collect();
    TrainConfig::load(&path, &sets).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn module_names(cfg: &TrainConfig) -> Vec<&'static str> {
    experience_modules(cfg).unwrap().iter().map(|m| m.name()).collect()
}

#[test]
fn configs_switch_on_the_right_modules() {
    let dfps = load("dfps.toml", &[]);
    assert_eq!(module_names(&dfps), vec!["psil", "fal"]);
    assert_eq!((dfps.lambda_psil, dfps.lambda_fal, dfps.fal_segment_len), (1.0, 0.1, 10));
    assert_eq!(module_names(&load("ppo_psil.toml", &[])), vec!["psil"]);
    assert_eq!(module_names(&load("ppo_fal.toml", &[])), vec!["fal"]);
    let sil = load("ppo_sil.toml", &[]);
    assert_eq!(module_names(&sil), vec!["sil"]);
    assert_eq!((sil.sil_coef, sil.sil_value_coef), (0.1, 0.01));
    // The weights the trainer applies are the configs' λ.
    let w: Vec<f64> = experience_modules(&dfps).unwrap().iter().map(|m| m.weight()).collect();
    assert_eq!(w, vec![1.0, 0.1]);
    // The Table IV sweep is an override.
    for seg in [5, 10, 15, 20] {
        let c = load("ppo_fal.toml", &[&format!("fal_segment_len={seg}")]);
        assert_eq!(c.fal_segment_len, seg);
    }
    // Invalid module settings are reported, not panicked on.
    let bad = load("ppo_fal.toml", &["fal_segment_len=1"]);
    let e = experience_modules(&bad).err().expect("seg_len 1 must be refused").to_string();
    assert!(e.contains("seg_len"), "{e}");
}

/// End to end at toy scale: the flagship's modules receive trajectories from the real rollout and their
/// losses enter the update.
#[test]
fn short_dfps_run_fills_buffers_and_trains_on_them() {
    let cfg = load(
        "dfps.toml",
        &[
            "num_envs=16",
            "rollout_len=128",
            "minibatch_size=1024",
            "epochs=1",
            "hidden=[16, 16]",
            "total_steps=40000",
            "psil_batch_size=256",
            "fal_batch_size=256",
            // Close goals so a fresh random policy reaches some (successes feed PSIL).
            "sim.min_start_goal_distance=0.2",
            "sim.horizon=200",
        ],
    );
    let modules = experience_modules(&cfg).unwrap();
    let mut t = Trainer::new(cfg, modules).unwrap();
    let (mut psil_term, mut fal_term) = (0.0f64, 0.0f64);
    for _ in 0..20 {
        let r = t.iterate().unwrap();
        psil_term = psil_term.max(r.update.term("psil").unwrap_or(0.0).abs());
        fal_term = fal_term.max(r.update.term("fal").unwrap_or(0.0).abs());
        if psil_term > 0.0 && fal_term > 0.0 {
            break;
        }
    }
    let lens: Vec<(&str, usize)> = t.modules.iter().map(|m| (m.name(), m.len())).collect();
    eprintln!("after {} iterations: {lens:?}, L_PSIL {psil_term:.4}, L_FAL {fal_term:.4}", t.iteration);
    assert!(lens.iter().all(|&(_, n)| n > 0), "buffers after {} iterations: {lens:?}", t.iteration);
    assert!(psil_term > 0.0 && psil_term.is_finite(), "L_PSIL never non-zero: {psil_term}");
    assert!(fal_term > 0.0 && fal_term.is_finite(), "L_FAL never non-zero: {fal_term}");
}

/// Trajectories are routed by outcome: success → PSIL, collision → FAL (marked steps only), SIL takes all,
/// timeouts feed no DFPS module.
#[test]
fn modules_route_trajectories_by_outcome() {
    use dfps_nav::contract::OBS_DIM;
    use dfps_nav::rl::fal::label_trajectory;
    use dfps_nav::rl::trajectory::Trajectory;
    use dfps_nav::sim::Outcome;

    let cfg = load("dfps.toml", &["sil_coef=0.1", "fal_segment_len=4"]);
    let mut mods = experience_modules(&cfg).unwrap();
    let make = |outcome, rewards: &[f32]| {
        let mut tr = Trajectory::new(OBS_DIM);
        for &r in rewards {
            tr.push(&vec![0.5; OBS_DIM], &[0.1, 0.2], r, [0.1, 0.0]);
        }
        tr.outcome = Some(outcome);
        tr
    };
    let rewards = [0., 0., 0., -8., -13., 9., 2., 6., 1., 5., 3., -5.];
    let success = make(Outcome::Success, &[1.0; 7]);
    let collision = make(Outcome::Collision, &rewards);
    let timeout = make(Outcome::Timeout, &[0.0; 5]);
    for tr in [&success, &collision, &timeout] {
        mods.iter_mut().for_each(|m| m.on_trajectory(tr));
    }
    let marked = label_trajectory(&collision, 4).iter().filter(|&&w| w != 0).count();
    let lens: Vec<(&str, usize)> = mods.iter().map(|m| (m.name(), m.len())).collect();
    assert_eq!(lens, vec![("psil", 7), ("fal", marked), ("sil", 7 + 12 + 5)]);
    assert_eq!(marked, 2);
}

/// `psil_detach_std` / `fal_detach_std`: the module's gradient on the policy mean is unchanged and its
/// gradient on log σ is zero; without the switch both are non-zero (PSIL's pull on σ is what kept the
/// shipped run's entropy rising, docs/fal_psil.md).
#[test]
fn detach_std_keeps_a_module_off_log_sigma_only() {
    use dfps_nav::contract::OBS_DIM;
    use dfps_nav::rl::experience::TrainRng;
    use dfps_nav::rl::trajectory::Trajectory;
    use dfps_nav::sim::Outcome;
    use ndarray::Array2;
    use rand::SeedableRng;

    let make = |outcome, rewards: &[f32]| {
        let mut tr = Trajectory::new(OBS_DIM);
        for (t, &r) in rewards.iter().enumerate() {
            // Actions well over one σ from the mean below, so ∂/∂log σ is far from zero.
            tr.push(&vec![0.5; OBS_DIM], &[0.9 - 0.03 * t as f32, -0.4 + 0.05 * t as f32], r, [0.1, 0.0]);
        }
        tr.outcome = Some(outcome);
        tr
    };
    let success = make(Outcome::Success, &[1.0; 7]);
    let collision = make(Outcome::Collision, &[0., 0., 0., -8., -13., 9., 2., 6., 1., 5., 3., -5.]);
    let grads = |detach: bool| {
        let d = detach.to_string();
        let cfg =
            load("dfps.toml", &["fal_segment_len=4", &format!("psil_detach_std={d}"), &format!("fal_detach_std={d}")]);
        let mut mods = experience_modules(&cfg).unwrap();
        let mut out = Vec::new();
        for m in mods.iter_mut() {
            m.on_trajectory(&success);
            m.on_trajectory(&collision);
            let mut rng = TrainRng::seed_from_u64(3);
            let batch = m.sample(4, &mut rng).unwrap_or_else(|| panic!("{} buffer is empty", m.name()));
            // Off-centre, so the imitate and avoid terms of mirrored actions do not cancel.
            let mean = Array2::<f32>::from_shape_fn((batch.actions.nrows(), 2), |(_, j)| [0.2, 0.1][j]);
            let l = m.loss(&batch, mean.view(), [-1.0, -1.0], None);
            out.push((m.name(), l.value, l.head.d_mean.clone(), l.head.d_log_std));
        }
        out
    };
    let (full, detached) = (grads(false), grads(true));
    for ((name, v, dm, dls), (_, v2, dm2, dls2)) in full.iter().zip(&detached) {
        assert_eq!(v, v2, "{name}: the loss value does not depend on the switch");
        assert_eq!(dm, dm2, "{name}: the mean's gradient does not depend on the switch");
        assert!(dls.iter().all(|g| g.abs() > 1e-6), "{name}: full gradient reaches log σ: {dls:?}");
        assert_eq!(*dls2, [0.0, 0.0], "{name}: detached");
    }
    assert_eq!(full.iter().map(|m| m.0).collect::<Vec<_>>(), vec!["psil", "fal"]);
}

/// `configs/dfps_finetune.toml` starts from the committed shipped checkpoint (path relative to the checkout,
/// where `cargo test` runs), which fits its network and contract, and schedules σ rather than learning it.
#[test]
fn finetune_config_warm_starts_from_the_shipped_checkpoint() {
    let cfg = load("dfps_finetune.toml", &["num_envs=4"]);
    assert_eq!(cfg.init_from.as_deref(), Some(Path::new("models/runs/ship/checkpoint.safetensors")));
    assert_eq!((cfg.log_std_at(0), cfg.log_std_at(cfg.total_steps)), (Some(-1.0), Some(-2.0)));
    let ck = dfps_nav::rl::checkpoint::Checkpoint::load(cfg.init_from.as_ref().unwrap()).unwrap();
    let t = Trainer::new(cfg.clone(), experience_modules(&cfg).unwrap()).unwrap();
    assert_eq!(t.agent.actor, ck.agent.actor);
    assert_eq!(t.agent.log_std, [-1.0, -1.0]);
}

/// The VMAS-drag configs (results/drag/README.md) run in damped dynamics, and the fine-tune starts from the
/// shipped checkpoint although that was trained without drag: only `drag` may differ in a warm start.
#[test]
fn drag_configs_train_in_vmas_dynamics_and_warm_start_across_the_change() {
    let scratch = load("dfps_drag.toml", &["num_envs=4"]);
    assert_eq!(scratch.sim.contract.drag, 0.25);
    assert!(scratch.init_from.is_none());
    let cfg = load("dfps_drag_finetune.toml", &["num_envs=4"]);
    assert_eq!(cfg.sim.contract.drag, 0.25);
    let ck = dfps_nav::rl::checkpoint::Checkpoint::load(cfg.init_from.as_ref().unwrap()).unwrap();
    assert_eq!(ck.config().unwrap().sim.contract.drag, 0.0, "the shipped run had no drag");
    let t = Trainer::new(cfg.clone(), experience_modules(&cfg).unwrap()).unwrap();
    assert_eq!(t.agent.actor, ck.agent.actor);
    assert_eq!(t.policy_model().contract.drag, 0.25, "the fine-tuned policy carries the new dynamics");
}

/// The deployment model's two stages (results/plan/README.md) train on plan goals and warm-start across the
/// protocol change: stage 1 from the direct-goal shipped checkpoint, stage 2 from stage 1's committed one.
#[test]
fn plan_configs_train_on_plan_goals_and_warm_start_across_the_protocol() {
    for (file, from_goal) in [("plan_finetune.toml", "direct"), ("plan_finetune_near_goal.toml", "plan")] {
        let cfg = load(file, &["num_envs=4"]);
        assert_eq!(cfg.sim.contract.goal, msg_bridge::GoalProtocol::Plan, "{file}");
        let ck = dfps_nav::rl::checkpoint::Checkpoint::load(cfg.init_from.as_ref().unwrap()).unwrap();
        assert_eq!(ck.config().unwrap().sim.contract.goal.as_str(), from_goal, "{file}");
        let t = Trainer::new(cfg.clone(), experience_modules(&cfg).unwrap()).unwrap();
        assert_eq!(t.agent.actor, ck.agent.actor, "{file}");
        let m = t.policy_model();
        assert_eq!((m.contract.goal, m.contract.lookahead_distance), (msg_bridge::GoalProtocol::Plan, 0.8));
    }
    assert_eq!(load("plan_finetune_near_goal.toml", &[]).sim.near_goal_start_fraction, 0.2);
}
