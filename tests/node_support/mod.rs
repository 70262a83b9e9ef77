//! Shared harness for the node's DDS tests: network-namespace isolation, a synthetic robot (scan, odom,
//! TF, plan publishers) and a `cmd_vel` recorder.
#![allow(dead_code)]

pub use dfps_nav::node::harness::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// Set in the re-executed test process that runs inside the private network namespace.
pub const NETNS_VAR: &str = "DFPS_NAV_TEST_IN_NETNS";

/// Run the calling test inside `unshare -rn` (a private network namespace with only loopback), so no
/// DDS packet can leave the machine and parallel tests or other engineers' runs cannot cross-talk.
///
/// Returns `true` when the caller should run the test body now (we are inside the namespace, or unshare is
/// unavailable and the body runs with loopback-only settings), `false` when a child process already ran
/// it successfully. Panics when the child failed.
pub fn enter_netns(test_name: &str, domain: u16) -> bool {
    let vars = [
        ("ROS_DOMAIN_ID", domain.to_string()),
        ("ROS_LOCALHOST_ONLY", "1".to_string()),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST".to_string()),
    ];
    if std::env::var_os(NETNS_VAR).is_some() {
        // The re-executed process runs this one test on one thread: setting the environment is safe, and
        // node processes it starts inherit it.
        for (k, v) in &vars {
            std::env::set_var(k, v);
        }
        return true;
    }
    let usable = Command::new("unshare")
        .args(["-rn", "sh", "-c", "ip link set lo up && ip link set lo multicast on"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !usable {
        eprintln!("note: `unshare -rn` unavailable; running {test_name} on loopback-only DDS in the host namespace");
        // Tests in one binary use distinct domains but share the environment; the in-process ones pass
        // their DdsEnv explicitly, so only spawned node processes read these (one such test per binary).
        for (k, v) in &vars {
            std::env::set_var(k, v);
        }
        return true;
    }
    let exe = std::env::current_exe().expect("test executable path");
    let status = Command::new("unshare")
        .arg("-rn")
        .arg("sh")
        .arg("-c")
        .arg("ip link set lo up && ip link set lo multicast on && exec \"$0\" \"$@\"")
        .arg(&exe)
        .args([test_name, "--exact", "--nocapture", "--test-threads=1"])
        .env(NETNS_VAR, "1")
        .envs(vars.iter().map(|(k, v)| (k, v)))
        .status()
        .expect("run the test inside unshare");
    assert!(status.success(), "{test_name} failed inside the network namespace ({status})");
    false
}

/// RustDDS's own ERROR lines while the node's participant is torn down after SIGINT, harmless at exit:
/// `leave_multicast_group` on an interface the namespace lacks, and an endpoint removal whose 20 ms send to
/// the participant's event loop timed out on a full channel (seen once on a loaded machine). The node drops
/// its readers and writers only when it exits.
fn rustdds_teardown(line: &str) -> bool {
    line.contains("leave_multicast_group")
        || ((line.contains("Cannot remove Reader") || line.contains("Cannot remove Writer"))
            && line.contains("TrySendError::Full"))
}

/// Run an interop `peer`, a separate process that plays robot, global planner and Nav2 and prints PASS or
/// FAIL, against the real `local_planner` loading `model`. The node starts a second after the peer, so the
/// peer's latched `/tf_static` reaches it only as a late joiner gets it; `node` adds arguments or
/// environment to its command. Panics unless the peer exits 0, the node exits 0 on SIGINT, and the node
/// logged no ERROR line (RustDDS's harmless teardown messages at exit aside, [`rustdds_teardown`]:
/// `RUST_LOG=warn` here replaces the node's default filter that hides them).
pub fn run_peer_against_node(peer: &mut Command, model: &Path, node: impl FnOnce(&mut Command)) {
    let peer = peer.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("start the peer");
    std::thread::sleep(Duration::from_secs(1));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_local_planner"));
    // DFPS_TEST_NODE_LOG=info shows the node's goal and stop decisions when a peer test fails.
    let log_filter = std::env::var("DFPS_TEST_NODE_LOG").unwrap_or_else(|_| "warn".into());
    cmd.args(["--ros-args", "-p", &format!("model_path:={}", model.display())]).env("RUST_LOG", log_filter);
    node(&mut cmd);
    let mut node = cmd.stderr(Stdio::piped()).spawn().expect("start local_planner");
    // Drain the node's log while it runs, so a full pipe never blocks it.
    let node_log = {
        let mut err = node.stderr.take().expect("piped stderr");
        std::thread::spawn(move || {
            let mut log = String::new();
            let _ = std::io::Read::read_to_string(&mut err, &mut log);
            log
        })
    };
    let out = peer.wait_with_output().expect("wait for the peer");
    let _ = Command::new("kill").args(["-INT", &node.id().to_string()]).status();
    let node_status = node.wait().expect("wait for local_planner");
    let node_log = node_log.join().expect("node log reader");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{node_log}{stdout}");
    assert!(out.status.success(), "the peer failed ({}):\n{stdout}\n{stderr}", out.status);
    assert!(node_status.success(), "local_planner exited with {node_status} after SIGINT");
    let errors: Vec<&str> = node_log.lines().filter(|l| l.contains(" ERROR ") && !rustdds_teardown(l)).collect();
    assert!(errors.is_empty(), "local_planner logged {} ERROR lines:\n{}", errors.len(), errors.join("\n"));
}
