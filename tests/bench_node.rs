//! `dfps-nav bench node`, end to end and short. Both phases must run: the in-process node, then a child
//! `dfps-nav node` process that the benchmark starts, measures and stops with SIGINT. The JSON report must
//! carry every figure that docs/performance.md and launch_docs/README.md quote, each a number in its range.
//! No speed targets here: those live in the benchmark's own output. This test keeps the benchmark
//! runnable, since no other test runs it.

// Only its network-namespace helper is used here, not the harness it re-exports.
#[allow(unused_imports)]
mod node_support;

use node_support::enter_netns;
use std::process::Command;

#[test]
fn bench_node_runs_both_phases_and_reports_every_figure() {
    // Phase 1 uses this domain, phase 2 the next one.
    const DOMAIN: u16 = 80;
    if !enter_netns("bench_node_runs_both_phases_and_reports_every_figure", DOMAIN) {
        return;
    }
    // 20 Hz scans: a debug build keeps up on a loaded CI machine, where 200 Hz may not.
    let out = Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .args(["bench", "node", "--ticks", "60", "--scan-hz", "20", "--jitter-secs", "3", "--odom-hz", "30"])
        .args(["--domain", &DOMAIN.to_string(), "--json"])
        .output()
        .expect("run dfps-nav bench node");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench node failed ({}):\n{stderr}", out.status);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("bench node did not print one JSON object ({e}):\n{}", String::from_utf8_lossy(&out.stdout))
    });
    let num = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("no number `{k}` in {r}"));

    // Phase 1: every timed tick is a scan that came back as a command.
    assert_eq!(num("ticks"), 60.0, "{r}");
    assert!(num("scans_published") >= 60.0, "{r}");
    let (p50, p99, max) = (num("tick_latency_us_p50"), num("tick_latency_us_p99"), num("tick_latency_us_max"));
    assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{r}");
    // The whole tick, with the default 10-step local_plan rollout after the command.
    assert_eq!(num("local_plan_steps"), 10.0, "{r}");
    let (w50, w99, wmax) =
        (num("tick_with_views_us_p50"), num("tick_with_views_us_p99"), num("tick_with_views_us_max"));
    assert!(p50 <= w50 && w50 <= w99 && w99 <= wmax, "{r}");

    // Phase 2: the node process at 10 Hz (3 s of it), measured from outside, then stopped cleanly.
    assert_eq!(r["clean_shutdown"], true, "the node did not exit 0 with a final zero twist: {r}\n{stderr}");
    let hz = num("cmd_vel_hz");
    assert!((8.0..=12.0).contains(&hz), "cmd_vel at {hz} Hz: {r}");
    assert!(num("cmd_vel_received") >= 20.0, "{r}");
    for k in ["period_jitter_ms_p50", "period_jitter_ms_p99", "source_period_jitter_ms_p99"] {
        assert!(num(k) >= 0.0, "{k}: {r}");
    }
    assert_eq!(num("odom_hz"), 30.0, "{r}");
    let (rss, peak) = (num("rss_mb"), num("rss_peak_mb"));
    assert!(1.0 < rss && rss <= peak && peak < 1000.0, "{r}");
    // CPU and wake-ups are read from /proc: a process that ran 3 s at 10 Hz used some, and far from all,
    // of a core.
    for k in ["cpu_percent_one_core", "cpu_idle_percent_one_core", "wakeups_per_s", "wakeups_idle_per_s"] {
        let v = num(k);
        assert!(v > 0.0 && v < 1000.0, "{k} = {v}: {r}");
    }
    assert!(num("cpu_percent_one_core") < 100.0, "{r}");
    // The split by thread adds up, and RustDDS's threads (which handle every datagram) are a part of it.
    let (node, dds) = (num("cpu_node_thread_percent_one_core"), num("cpu_dds_threads_percent_one_core"));
    assert!(node > 0.0 && dds > 0.0, "{r}");
    assert!((node + dds - num("cpu_percent_one_core")).abs() < 1e-9, "{r}");
    let cost = num("bare_wakeup_cost_us");
    assert!(cost > 0.0 && cost < 10_000.0, "bare_wakeup_cost_us = {cost}: {r}");
    let floor = num("cpu_wakeup_floor_percent");
    assert!((floor - num("wakeups_per_s") * cost * 1e-4).abs() < 1e-9, "{r}");
}
