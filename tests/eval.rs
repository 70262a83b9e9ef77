//! Evaluation: loads the policy from its file, is deterministic, and draws trajectories.

mod common;

use dfps_nav::eval::{evaluate, evaluate_file, EvalOptions};
use dfps_nav::sim::Scenario;

fn opts(seed: u64, episodes: usize) -> EvalOptions {
    EvalOptions { scenario: Scenario::StaticNoH, episodes, seed, ..Default::default() }
}

#[test]
fn same_seed_same_result_and_a_real_policy_scores() {
    let (_dir, path) = common::goal_seeking_model_file(2.0, 1.5);
    let a = evaluate_file(&path, &opts(777, 40)).unwrap();
    let b = evaluate_file(&path, &opts(777, 40)).unwrap();
    assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
    assert_eq!(a.records, b.records);
    let c = evaluate_file(&path, &opts(778, 40)).unwrap();
    assert_ne!(a.records, c.records, "another seed is another episode set");
    // The PD controller ignores obstacles: it reaches some goals and hits obstacles on others.
    let m = &a.metrics;
    assert_eq!(m.episodes, 40);
    assert!(m.sr > 0.05 && m.cr > 0.05, "sr {} cr {}", m.sr, m.cr);
    assert!((m.sr + m.cr + m.timeout - 1.0).abs() < 1e-12);
    assert!(m.sr_ci[0] <= m.sr && m.sr <= m.sr_ci[1]);
    assert!(m.spl > 0.0 && m.spl <= m.sr && m.sct > 0.0 && m.sct <= m.sr);
    let json: serde_json::Value = serde_json::to_value(&a).unwrap();
    for key in ["sr", "cr", "timeout", "spl", "sct", "sr_ci", "cr_ci", "episodes"] {
        assert!(json.get(key).is_some(), "--json must carry `{key}`");
    }
}

#[test]
fn stochastic_eval_samples_the_gaussian_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pd.safetensors");
    let mut model = common::goal_seeking_model(2.0, 1.5);
    model.log_std = [-1.0, -1.0];
    model.save(&path).unwrap();
    let sampled = EvalOptions { stochastic: true, ..opts(777, 20) };
    let a = evaluate_file(&path, &sampled).unwrap();
    let b = evaluate_file(&path, &sampled).unwrap();
    assert_eq!(a.records, b.records, "same seed, same noise, same episodes");
    let mean = evaluate_file(&path, &opts(777, 20)).unwrap();
    assert_ne!(a.records, mean.records, "sampled actions drive other paths than the mean");
    let json: serde_json::Value = serde_json::to_value(&a).unwrap();
    assert_eq!(json["policy"], "sampled");
    assert_eq!(serde_json::to_value(&mean).unwrap()["policy"], "mean");
}

#[test]
fn render_writes_success_and_failure_drawings() {
    let (dir, path) = common::goal_seeking_model_file(2.0, 1.5);
    let out = dir.path().join("fig5");
    let mut o = opts(5, 20);
    o.scenario = Scenario::Dynamic;
    o.render_dir = Some(out.clone());
    o.render_per_outcome = 2;
    evaluate_file(&path, &o).unwrap();
    let names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().any(|n| n.contains("success")), "{names:?}");
    assert!(names.iter().any(|n| n.contains("collision") || n.contains("timeout")), "{names:?}");
    let svg = std::fs::read_to_string(out.join(&names[0])).unwrap();
    assert!(svg.contains("<svg") && svg.contains("<polyline"), "an SVG drawing with trajectories");
}

#[test]
fn a_wrong_model_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.safetensors");
    std::fs::write(&path, b"not a model").unwrap();
    let e = evaluate_file(&path, &opts(1, 2)).unwrap_err().to_string();
    assert!(e.contains("garbage.safetensors") || e.to_lowercase().contains("safetensors"), "{e}");
    let missing = evaluate_file(&dir.path().join("nope.safetensors"), &opts(1, 2)).unwrap_err().to_string();
    assert!(missing.contains("nope.safetensors"), "{missing}");
}

/// The shipped weights without the symmetrised actor park short of the goal on an empty map (a fixed point of
/// the deterministic mean); `eval` says so in its timeout breakdown, and the planner's stall escape gets it going
/// again.
#[test]
fn timeouts_are_broken_down_and_the_stall_escape_gets_a_parked_policy_moving() {
    use dfps_nav::planner::escape::EscapeConfig;
    use dfps_nav::sim::config::Range;

    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dfps_nav.safetensors");
    let mut empty = opts(777, 60);
    empty.sim.static_count = Range::new(0, 0);
    empty.sim.trap_count = 0;
    let mut plain = dfps_nav::model::PolicyModel::load(&shipped).unwrap();
    plain.symmetric = false;
    let mean = evaluate(&plain, &empty).unwrap();
    let t = &mean.timeouts;
    assert!((t.parked + t.confined + t.wandering - mean.metrics.timeout).abs() < 1e-12, "{t:?}");
    assert!(t.parked > 0.0, "the mean policy parks on an empty map: {t:?}");
    assert!(t.parked_goal_distance_median.is_some_and(|d| d > 0.05), "{t:?}");

    let escape = EvalOptions { stall_escape: Some(EscapeConfig::default()), ..empty };
    let a = evaluate(&plain, &escape).unwrap();
    assert_eq!(a.records, evaluate(&plain, &escape).unwrap().records, "seeded per episode");
    assert_eq!(serde_json::to_value(&a).unwrap()["policy"], "mean + stall escape");
    assert!(
        a.metrics.sr > mean.metrics.sr + 0.1 && a.timeouts.parked < t.parked,
        "escape SR {} vs mean {}; parked {} vs {}",
        a.metrics.sr,
        mean.metrics.sr,
        a.timeouts.parked,
        t.parked
    );
}

/// `--goal-lookahead`: the policy sees the goal at most that far away on the straight line to it (the node's
/// view with `accept_goal_pose`); a bound beyond every goal changes nothing, a short one changes the episodes
/// but the goal is still reached.
#[test]
fn goal_lookahead_clips_the_goal_the_policy_sees() {
    let (_dir, path) = common::goal_seeking_model_file(2.0, 1.5);
    let base = evaluate_file(&path, &opts(777, 30)).unwrap();
    let far = evaluate_file(&path, &EvalOptions { goal_lookahead: Some(100.0), ..opts(777, 30) }).unwrap();
    assert_eq!(far.records, base.records);
    let near = evaluate_file(&path, &EvalOptions { goal_lookahead: Some(0.3), ..opts(777, 30) }).unwrap();
    assert_ne!(near.records, base.records, "a 0.3 m look-ahead must change what the policy does");
    assert!(near.metrics.sr > 0.05, "the goal is still reached: SR {}", near.metrics.sr);
}
