//! The fault-injection soak's CI version (#34 item 3; docs/soak.md): the `dfps-nav node` process, as deployed
//! (`use_sim_time`, the shipped model), drives the sim-robot over DDS in real time for two minutes while the
//! built-in `ci` schedule (configs/faults/ci.toml) injects every fault kind twice: scan dropouts, NaN and
//! NaN/inf bursts, a TF gap and stale TF stamps, odometry jumps, a plan republished at 50 Hz, the drivers'
//! publishers leaving and coming back, and a clock jump forward and back. Through launch_docs/soak.sh, the
//! script a user runs: every fault must stop the robot within 0.3 s and driving resume within 2 s of its clear
//! (the plan flood must not stop it at all), goals must be reached, and the node must live through it, not
//! grow, and exit cleanly on SIGINT.
//!
//! Runs inside `unshare -rn` (loopback only) on ROS_DOMAIN_ID 88.

#[allow(unused_imports)]
mod node_support;

use node_support::enter_netns;
use std::process::Command;
use std::time::Instant;

const DOMAIN: u16 = 88;

#[test]
fn ci_soak_every_fault_stops_the_robot_and_driving_resumes() {
    if !enter_netns("ci_soak_every_fault_stops_the_robot_and_driving_resumes", DOMAIN) {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let out = tempfile::tempdir().unwrap();
    let t0 = Instant::now();
    let run = Command::new("bash")
        .arg(format!("{root}/launch_docs/soak.sh"))
        .arg("ci")
        .arg(out.path())
        .current_dir(root)
        .env("DFPS_NAV", env!("CARGO_BIN_EXE_dfps-nav"))
        .env("RUST_LOG", "info,rustdds=off,ros2_client=off")
        .output()
        .expect("run launch_docs/soak.sh");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let node_log = std::fs::read_to_string(out.path().join("node.log")).unwrap_or_default();
    eprintln!("{stdout}{}", String::from_utf8_lossy(&run.stderr));
    eprintln!("soak wall time {:.0} s", t0.elapsed().as_secs_f64());
    assert!(!node_log.contains("panicked"), "the node panicked:\n{node_log}");
    assert!(stdout.contains("node exit status: 0"), "the node did not exit cleanly on SIGINT:\n{node_log}");
    assert!(run.status.success(), "the soak failed ({}); node log:\n{node_log}", run.status);

    // The report says what the exit status summarised; check the criteria from it, kind by kind.
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("soak.json")).unwrap()).unwrap();
    assert_eq!(rep["failures"].as_array().unwrap().len(), 0, "{:#}", rep["failures"]);
    assert_eq!(rep["node_alive"], true);
    assert!(rep["goals_reached"].as_u64().unwrap() >= 2, "a closed loop reaches goals: {}", rep["goals_reached"]);
    let kinds = rep["kinds"].as_array().unwrap();
    let names: Vec<&str> = kinds.iter().map(|k| k["kind"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "scan_dropout",
            "scan_nan",
            "scan_nan_inf",
            "tf_gap",
            "tf_stale",
            "odom_jump",
            "plan_flood",
            "publisher_restart",
            "clock_jump"
        ]
    );
    for k in kinds {
        let name = k["kind"].as_str().unwrap();
        assert!(k["measured"].as_u64().unwrap() >= 1, "{name}: never measured: {k:#}");
        assert_eq!(k["failed"], 0, "{name}: {k:#}");
        match k["expect"].as_str().unwrap() {
            "stop" => {
                assert_eq!(k["stopped"], k["measured"], "{name}: {k:#}");
                assert!(k["stop_latency_max_s"].as_f64().unwrap() <= 0.3, "{name}: {k:#}");
                assert_eq!(k["resumed"], k["measured"], "{name}: {k:#}");
            }
            "keep_driving" => assert_eq!(k["zero_commands"], 0, "{name}: {k:#}"),
            _ => assert!(k["longest_stop_s"].as_f64().unwrap() <= 2.0, "{name}: {k:#}"),
        }
    }
    let slope = rep["rss"]["slope_mb_per_h"].as_f64().expect("an RSS slope");
    assert!(slope <= rep["criteria"]["max_rss_growth_mb_per_h"].as_f64().unwrap(), "RSS slope {slope} MB/h");
    assert!(rep["rss"]["samples"].as_u64().unwrap() >= 100, "RSS sampled every second");
}
