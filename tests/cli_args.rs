//! Numbers on the command line that would run nothing, or cannot be a rate or a duration, are refused with the
//! flag's name before any work starts. Before this, `eval --episodes 0` printed a report of 0/0 ratios and
//! `bench node --scan-hz 0` panicked. (`train --steps 0` stays allowed: with `--init-from` it writes the
//! warm-started policy without training.)

use dfps_nav::eval::{EvalError, EvalOptions};
use std::process::Command;

/// `dfps-nav ARGS` on loopback only (no command here gets as far as DDS; this keeps it so if one ever did).
fn dfps_nav(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("ROS_LOCALHOST_ONLY", "1")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", "76")
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn empty_counts_and_non_rates_are_refused_by_name() {
    let mut cases: Vec<(&[&str], &str)> = vec![
        (&["eval", "--episodes", "0"], "--episodes"),
        (&["eval", "--goal-lookahead=-0.5"], "--goal-lookahead"),
        (&["eval", "--goal-lookahead", "nan"], "--goal-lookahead"),
        (&["bench", "sim", "--steps", "0"], "--steps"),
        (&["bench", "sim", "--envs", "0"], "--envs"),
        (&["bench", "train", "--iterations", "0"], "--iterations"),
        (&["bench", "infer", "--calls", "0"], "--calls"),
        (&["bench", "infer", "--sleep-calls", "0"], "--sleep-calls"),
        (&["eval", "--goal", "carrot"], "--goal"),
        (&["eval", "--lookahead-distance", "0"], "--lookahead-distance"),
        (&["eval", "--controller", "mppi", "--mppi-samples", "1"], "samples"),
        (&["bench", "controller", "--decisions", "0"], "--decisions"),
        (&["eval", "--guard-margin", "0.1"], "--collision-guard"),
        (&["eval", "--shield-horizon", "1.0"], "--motion-shield tracked"),
        (&["eval", "--motion-shield", "sideways"], "--motion-shield"),
        (&["eval", "--collision-guard", "--guard-margin=-0.1"], "--guard-margin"),
        (&["eval", "--collision-guard", "--guard-decel", "0"], "--guard-decel"),
    ];
    if cfg!(feature = "replay") {
        cases.push((&["replay", "tests/fixtures/bags/corridor_mcap", "--rate", "0"], "--rate"));
        cases.push((&["replay", "tests/fixtures/bags/corridor_mcap", "--rate", "inf"], "--rate"));
    }
    if cfg!(feature = "node") {
        cases.extend([
            (&["demo", "--episodes", "0"][..], "--episodes"),
            (&["demo", "--domain", "233"], "--domain"),
            (&["sim-robot", "--episodes", "0"], "--episodes"),
            (&["sim-robot", "--step-timeout", "inf"], "--step-timeout"),
            (&["sim-robot", "--laser-mount-yaw", "nan"], "--laser-mount-yaw"),
            // The soak refuses a bad schedule before it touches DDS, naming the file and what is wrong.
            (
                &["sim-robot", "--faults", "tests/no_such_faults.toml"],
                "cannot read fault spec tests/no_such_faults.toml",
            ),
            (&["sim-robot", "--faults", "Cargo.toml"], "fault spec Cargo.toml"),
            (&["sim-robot", "--faults", "ci", "--duration", "0"], "--duration"),
            (&["sim-robot", "--node-pid", "1"], "--faults"),
            (&["sim-robot", "--faults", "ci", "--episodes", "3"], "--episodes"),
            (&["bench", "node", "--ticks", "0"], "--ticks"),
            (&["bench", "node", "--scan-hz", "0"], "--scan-hz"),
            (&["bench", "node", "--jitter-secs=-1"][..], "--jitter-secs"),
            (&["bench", "node", "--domain", "300"], "--domain"),
        ]);
    }
    for (args, flag) in cases {
        let (ok, stderr) = dfps_nav(args);
        assert!(!ok, "dfps-nav {args:?} succeeded");
        assert!(!stderr.contains("panicked"), "dfps-nav {args:?} panicked:\n{stderr}");
        assert!(stderr.contains(flag), "dfps-nav {args:?}: the error does not name {flag}:\n{stderr}");
    }
}

#[test]
fn defaults_still_pass_the_checks() {
    // The default values go through the same parsers: a one-episode evaluation of the shipped model runs.
    let (ok, stderr) = dfps_nav(&["eval", "--episodes", "1", "--json"]);
    assert!(ok, "{stderr}");
}

#[test]
fn library_callers_get_the_same_refusals() {
    let opts = EvalOptions { episodes: 0, ..EvalOptions::default() };
    assert!(matches!(opts.validate(), Err(EvalError::Options(m)) if m.contains("episodes")));
    let opts = EvalOptions { goal_lookahead: Some(f32::NAN), ..EvalOptions::default() };
    assert!(matches!(opts.validate(), Err(EvalError::Options(m)) if m.contains("goal_lookahead")));
    assert!(EvalOptions::default().validate().is_ok());
}

#[cfg(feature = "node")]
#[test]
fn bench_node_settings_are_checked_before_any_dds() {
    use dfps_nav::node::bench::BenchConfig;
    let ok = BenchConfig { ticks: 10, scan_hz: 200.0, jitter_secs: 5.0, odom_hz: 10.0, model: None, domain: 76 };
    assert!(ok.validate().is_ok());
    for bad in [
        BenchConfig { ticks: 0, ..ok.clone() },
        BenchConfig { scan_hz: 0.0, ..ok.clone() },
        BenchConfig { scan_hz: f64::INFINITY, ..ok.clone() },
        BenchConfig { jitter_secs: f64::NAN, ..ok.clone() },
        BenchConfig { jitter_secs: 0.2, ..ok.clone() },
        BenchConfig { odom_hz: 0.0, ..ok.clone() },
        BenchConfig { odom_hz: 5_000.0, ..ok.clone() },
    ] {
        let err = bad.validate().unwrap_err().to_string();
        assert!(!err.is_empty());
    }
}

/// A size no machine here can hold is refused at once, naming the keys to lower, before the trainer builds
/// a single environment or writes to `--out` (it used to allocate until it aborted or the OOM killer came).
#[test]
fn train_refuses_sizes_that_cannot_fit_before_it_allocates() {
    let out = std::env::temp_dir().join(format!("dfps_cli_train_mem_{}", std::process::id()));
    let out_s = out.to_str().unwrap();
    let cases: [(&str, &str); 4] = [
        ("num_envs=10000000", "lower num_envs or sim.horizon"),
        ("rollout_len=10000000000", "lower num_envs or rollout_len"),
        ("hidden=[100000000]", "or hidden"),
        // Not a memory size, but just as endless: evaluation runs each episode to its horizon.
        ("sim.horizon=4000000000", "over the limit of 100000"),
    ];
    for (set, want) in cases {
        let t0 = std::time::Instant::now();
        let args = ["train", "--config", "configs/dfps.toml", "--out", out_s, "--quiet", "--set", set];
        let (ok, stderr) = dfps_nav(&args);
        assert!(!ok, "train --set {set} succeeded");
        assert!(stderr.contains(want) && !stderr.contains("panicked"), "train --set {set}:\n{stderr}");
        assert!(t0.elapsed().as_secs() < 30, "train --set {set} took {:?} to be refused", t0.elapsed());
        assert!(!out.join("checkpoint.safetensors").exists(), "train --set {set} wrote a checkpoint");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// `eval` runs a model in its own goal protocol, says which one and which controller in the JSON, and warns
/// (without refusing) when told to feed the other protocol's goals.
#[test]
fn eval_echoes_goal_protocol_and_controller_and_warns_across_protocols() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
            .args(["eval", "--scenario", "static-noh", "--episodes", "2", "--json"])
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (v, String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (v, err) = run(&["--model", "models/dfps_nav_plan.safetensors"]);
    assert_eq!((v["goal"].as_str(), v["controller"].as_str()), (Some("plan"), Some("policy")));
    assert!((v["lookahead_distance"].as_f64().unwrap() - 0.8).abs() < 1e-6, "{v}");
    assert!(!err.contains("warning"), "{err}");
    let (v, err) = run(&["--model", "models/dfps_nav.safetensors", "--goal", "plan"]);
    assert_eq!(v["goal"].as_str(), Some("plan"));
    assert!(err.contains("warning") && err.contains("trained with goal protocol `direct`"), "{err}");
    let (v, err) = run(&["--model", "models/dfps_nav.safetensors", "--controller", "mppi", "--goal", "plan"]);
    assert_eq!(v["controller"].as_str(), Some("mppi"));
    assert!(!err.contains("warning"), "a baseline does not care what the model was trained on: {err}");
}
