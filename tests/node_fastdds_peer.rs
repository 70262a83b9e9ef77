//! Wire compatibility with eProsima Fast DDS, the DDS under ROS 2's default RMW (`rmw_fastrtps_cpp`, Humble and
//! Jazzy): the real `local_planner` binary is driven by `launch_docs/interop/fastdds_peer.cpp`, a Fast DDS
//! program that publishes a 360-beam scan, odometry, `/tf`, a latched `/tf_static` and a plan as rmw_fastrtps
//! lays them out (`rt/` topics, `pkg::msg::dds_::Type_` names, little-endian CDR, ROS's QoS) and demands
//! `cmd_vel` at 10 ± 1 Hz, ≤ 0.5 m/s, toward the goal. A second run drives the `follow_path` action and a
//! parameter service with rmw_fastrtps's service layout; the action's status topic, read with rcl_action's QoS
//! (reliable, transient local, keep last 1), must match and show each goal's final status.
//!
//! Needs a C++ compiler and the Fast DDS library (`apt-get install g++ libfastrtps-dev`; `.ci/run` installs
//! them when apt can). Without them the test says so on stderr and passes: it cannot check anything then.

#[path = "common/mod.rs"]
mod common;
// Only the process helpers are used here; the harness it re-exports serves the other DDS tests.
#[allow(unused_imports)]
mod node_support;

use node_support::{enter_netns, run_peer_against_node, NETNS_VAR};
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// The peer executable, built once per test process before any scenario starts; `Err` (the reason) when
/// Fast DDS or g++ is missing. The re-executed test inside the network namespace reuses the outer process's
/// build, so no compiler runs next to a scenario and starves it.
fn peer_exe() -> Result<PathBuf, String> {
    static PEER: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    PEER.get_or_init(build_peer).clone()
}

fn build_peer() -> Result<PathBuf, String> {
    if !std::path::Path::new("/usr/include/fastdds/dds/domain/DomainParticipant.hpp").exists() {
        return Err("the Fast DDS headers are not installed (apt-get install libfastrtps-dev)".into());
    }
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_docs/interop/fastdds_peer.cpp");
    let exe = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fastdds_peer");
    if std::env::var_os(NETNS_VAR).is_some() && exe.exists() {
        return Ok(exe);
    }
    // Build beside the target and rename into place, so a peer another test process runs is never
    // overwritten while it runs.
    let tmp = exe.with_extension(format!("tmp{}", std::process::id()));
    let out = Command::new("g++")
        .args(["-std=c++17", "-O1", src, "-lfastrtps", "-lfastcdr", "-o"])
        .arg(&tmp)
        .output()
        .map_err(|e| format!("cannot run g++: {e}"))?;
    if !out.status.success() {
        // Headers present but the build fails: that is a bug in the peer, not a missing dependency.
        panic!("building {src} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    }
    std::fs::rename(&tmp, &exe).map_err(|e| format!("installing the peer at {}: {e}", exe.display()))?;
    Ok(exe)
}

/// Run the Fast DDS peer with `args` against the real `local_planner` (no `RMW_IMPLEMENTATION`: Fast DDS's
/// layout is the default).
fn run_against_fastdds_peer(test: &str, domain: u16, args: &[&str]) {
    let peer_exe = match peer_exe() {
        Ok(p) => p,
        Err(why) => {
            eprintln!("SKIPPED {test}: {why}");
            return;
        }
    };
    if !enter_netns(test, domain) {
        return;
    }
    let (_dir, model) = common::goal_seeking_model_file(2.0, 1.0);

    run_peer_against_node(Command::new(&peer_exe).args(args), &model, |node| {
        node.env_remove("RMW_IMPLEMENTATION"); // Fast DDS's layout is the default
    });
}

/// Topics: scan, odometry, TF and a plan in; `cmd_vel` at 10 ± 1 Hz, ≤ 0.5 m/s, toward the goal. Fast DDS's
/// discovery takes 2–3 s to match the node here, so the peer runs 10 s.
#[test]
fn node_drives_from_a_fastdds_peer() {
    run_against_fastdds_peer("node_drives_from_a_fastdds_peer", 71, &["drive", "10"]);
}

/// Services and actions as rmw_fastrtps lays them out (related sample identities, no payload header):
/// `get_parameters`, a `follow_path` goal that succeeds at the goal with feedback, and one cancelled to a stop.
#[test]
fn follow_path_and_parameters_from_a_fastdds_peer() {
    run_against_fastdds_peer("follow_path_and_parameters_from_a_fastdds_peer", 72, &["follow_path"]);
}
