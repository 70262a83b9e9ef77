//! Wire compatibility with Cyclone DDS, the DDS most ROS 2 robots run (`rmw_cyclonedds_cpp`), not only
//! with the node's own RustDDS: the real `local_planner` binary is driven by
//! `launch_docs/interop/cyclone_peer.py`, which publishes a 360-beam scan, odometry, `/tf`, a latched
//! `/tf_static` and a plan through Cyclone DDS's C library exactly as rmw_cyclonedds lays them out
//! (`rt/` topics, `pkg::msg::dds_::Type_` names, XCDR1) and demands `cmd_vel` at 10 ± 1 Hz, ≤ 0.5 m/s,
//! toward the goal.
//!
//! Needs Python's `cyclonedds` package (`pip install cyclonedds`; `.ci/run` installs it when pip can).
//! Without it the test says so on stderr and passes: it cannot check anything then.

#[path = "common/mod.rs"]
mod common;
// Only `enter_netns` is used here; the harness it re-exports serves the other DDS tests.
#[allow(unused_imports)]
mod node_support;

use node_support::enter_netns;
use std::process::{Command, Stdio};
use std::time::Duration;

fn cyclone_available() -> bool {
    Command::new("python3")
        .args(["-c", "import cyclonedds.core"])
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

#[test]
fn node_drives_from_a_cyclone_dds_peer() {
    const DOMAIN: u16 = 68;
    if !cyclone_available() {
        eprintln!("SKIPPED node_drives_from_a_cyclone_dds_peer: python3 with the cyclonedds package is not installed");
        return;
    }
    if !enter_netns("node_drives_from_a_cyclone_dds_peer", DOMAIN) {
        return;
    }
    let dir = std::env::temp_dir().join(format!("dfps_nav_cyclone_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("goal_seeking.safetensors");
    common::goal_seeking_model(2.0, 1.0).save(&model).unwrap();

    // The peer starts first, so its latched /tf_static reaches the node only as a late joiner would get it.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_docs/interop/cyclone_peer.py");
    let peer = Command::new("python3")
        .arg(script)
        .env("CYCLONE_PEER_SECS", "8")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Cyclone DDS peer");
    std::thread::sleep(Duration::from_secs(1));
    let mut node = Command::new(env!("CARGO_BIN_EXE_local_planner"))
        .args(["--ros-args", "-p", &format!("model_path:={}", model.display())])
        .env("RUST_LOG", "warn")
        .spawn()
        .expect("start local_planner");
    let out = peer.wait_with_output().expect("wait for the peer");
    let _ = Command::new("kill").args(["-INT", &node.id().to_string()]).status();
    let node_status = node.wait().expect("wait for local_planner");
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}");
    assert!(out.status.success(), "the Cyclone DDS peer failed ({}):\n{stdout}\n{stderr}", out.status);
    assert!(node_status.success(), "local_planner exited with {node_status} after SIGINT");
}
