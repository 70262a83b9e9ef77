//! Wire compatibility with Cyclone DDS, the DDS most ROS 2 robots run (`rmw_cyclonedds_cpp`), not only
//! with the node's own RustDDS: the real `local_planner` binary is driven by
//! `launch_docs/interop/cyclone_peer.py`, which publishes a 360-beam scan, odometry, `/tf`, a latched
//! `/tf_static` and a plan through Cyclone DDS's C library exactly as rmw_cyclonedds lays them out
//! (`rt/` topics, `pkg::msg::dds_::Type_` names, XCDR1) and demands `cmd_vel` at 10 ± 1 Hz, ≤ 0.5 m/s,
//! toward the goal, and a `/diagnostics` report that Cyclone decodes as ROS's DiagnosticArray and that says
//! the node is driving. A second run drives the `follow_path` action and the parameter services the same way,
//! with rmw_cyclonedds's service layout, and reads the action's status topic with rcl_action's QoS
//! (reliable, transient local, keep last 1), which rclcpp's action client must match before Nav2 sends a goal.
//! A third reads `ros_discovery_info`, the ROS graph that `ros2 node list` shows.
//!
//! Needs Python's `cyclonedds` package (`pip install cyclonedds`; `.ci/run` installs it when pip can).
//! Without it the test says so on stderr and passes: it cannot check anything then.

#[path = "common/mod.rs"]
mod common;
// Only the process helpers are used here; the harness it re-exports serves the other DDS tests.
#[allow(unused_imports)]
mod node_support;

use node_support::{enter_netns, run_peer_against_node};
use std::process::{Command, Stdio};

fn cyclone_available() -> bool {
    Command::new("python3")
        .args(["-c", "import cyclonedds.core"])
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Start the Cyclone peer with `scenario`, then the real `local_planner` (with `RMW_IMPLEMENTATION` set as a
/// Cyclone system sets it), and demand that the peer passes and the node leaves cleanly on SIGINT.
fn run_against_cyclone_peer(test: &str, domain: u16, scenario: &str, nav2_distro: &str) {
    if !cyclone_available() {
        eprintln!("SKIPPED {test}: python3 with the cyclonedds package is not installed");
        return;
    }
    if !enter_netns(test, domain) {
        return;
    }
    let (_dir, model) = common::goal_seeking_model_file(2.0, 1.0);

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_docs/interop/cyclone_peer.py");
    let mut peer = Command::new("python3");
    peer.args([script, scenario]).env("CYCLONE_PEER_SECS", "8").env("CYCLONE_PEER_NAV2_DISTRO", nav2_distro);
    run_peer_against_node(&mut peer, &model, |node| {
        node.args(["-p", &format!("nav2_distro:={nav2_distro}")]).env("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp");
    });
}

/// Topics: scan, odometry, TF and a plan in; `cmd_vel` at 10 ± 1 Hz, ≤ 0.5 m/s, toward the goal.
#[test]
fn node_drives_from_a_cyclone_dds_peer() {
    run_against_cyclone_peer("node_drives_from_a_cyclone_dds_peer", 68, "drive", "jazzy");
}

/// Services and actions, with rmw_cyclonedds's request header: `get_parameters` / `list_parameters` as
/// `ros2 param` calls them, and a `follow_path` goal that succeeds at the goal and one that is cancelled
/// to a stop, as Nav2's bt_navigator sends them; the status topic must match, show each goal EXECUTING and then
/// SUCCEEDED or CANCELED, and reach a late-joining reader.
#[test]
fn follow_path_and_parameters_from_a_cyclone_dds_peer() {
    run_against_cyclone_peer("follow_path_and_parameters_from_a_cyclone_dds_peer", 69, "follow_path", "jazzy");
}

/// What `ros2 node list` and `ros2 node info` read: `ros_discovery_info` in the GID layout of the distribution
/// the node was built for (16 bytes for Jazzy, 24 for Humble) must list the node on its own participant,
/// owning its `cmd_vel` writer and `scan` reader. A Humble reader against a Jazzy build fails here (its
/// samples do not deserialise), which is why the distribution is a build feature.
#[test]
fn ros_discovery_info_lists_the_node_for_a_cyclone_dds_peer() {
    let distro = dfps_nav::node::BUILD_DISTRO;
    run_against_cyclone_peer("ros_discovery_info_lists_the_node_for_a_cyclone_dds_peer", 73, "graph", distro);
}

/// The same with Humble's `FollowPath` layout (`nav2_distro: humble`): no `progress_checker_id` in the goal,
/// no error code in the result.
#[test]
fn follow_path_humble_layout_from_a_cyclone_dds_peer() {
    run_against_cyclone_peer("follow_path_humble_layout_from_a_cyclone_dds_peer", 70, "follow_path", "humble");
}
