//! `dfps-nav bench node`: the node's timing and footprint over DDS loopback.
//!
//! Two phases, both with the real planner and a synthetic robot ([`super::harness`]) on a loopback-only
//! DDS domain:
//!
//! 1. **Latency, in-process.** The node runs on its own thread in scan-triggered mode
//!    ([`RunOptions::tick_on_scan`]) while the harness publishes 360-beam scans at `scan_hz`; for each
//!    scan the node records the time from taking the sample off the DDS reader to `cmd_vel` having been
//!    written (decode → `on_scan` → `step` → CDR encode → DDS write), and to the tick's views having been
//!    written after it (the rollout of `local_plan_steps` policy steps for `local_plan`, and
//!    `~/policy_scan`: the whole tick). The node runs with its default parameters, so with
//!    `local_plan_steps` = 10; the report says how many. The node's own 10 Hz timer keeps
//!    running alongside and its tick times give the in-process period jitter under that load.
//! 2. **10 Hz, separate process.** The node runs as a child process (`dfps-nav node`, the code
//!    `local_planner` runs) with scans at 10 Hz; the harness timestamps every `cmd_vel` on arrival (period
//!    jitter as a base controller sees it, DDS delivery included) and reads the child's CPU time and RSS
//!    from `/proc`, so those numbers are the node's alone, not the harness's. Ends with SIGINT and checks
//!    that a final zero twist arrives and the process exits 0.

use super::harness::{self, World};
use super::planner_api::PlannerCore;
use super::run::{block_on_local, run as run_node, NodeError, NodeSetup, RunOptions};
use super::Wire;
use msg_bridge::msgs;
use serde::Serialize;
use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;
use std::time::{Duration, Instant};

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Scan-triggered ticks to time in phase 1.
    pub ticks: usize,
    /// Scan rate in phase 1, Hz.
    pub scan_hz: f64,
    /// Length of phase 2, s.
    pub jitter_secs: f64,
    /// Rate of `/odom` and `/tf` in phase 2, Hz (scans stay at 10 Hz). 10 by default; robots often publish
    /// them at 30–100 Hz, and every message costs the node's DDS threads a wake-up.
    pub odom_hz: f64,
    /// Model file (the caller creates a random one when the user gave none).
    pub model: Option<PathBuf>,
    /// DDS domain.
    pub domain: u16,
}

impl BenchConfig {
    /// Reject settings that would time nothing or cannot be a timer period.
    pub fn validate(&self) -> Result<(), BenchError> {
        if self.ticks == 0 {
            return Err(BenchError::Failed("ticks must be at least 1 (the target is stated over 5,000)".into()));
        }
        if !(self.scan_hz.is_finite() && self.scan_hz > 0.0 && self.scan_hz <= 10_000.0) {
            return Err(BenchError::Failed(format!("scan_hz must be in (0, 10000] Hz, got {}", self.scan_hz)));
        }
        if !(self.odom_hz.is_finite() && self.odom_hz > 0.0 && self.odom_hz <= 1_000.0) {
            return Err(BenchError::Failed(format!("odom_hz must be in (0, 1000] Hz, got {}", self.odom_hz)));
        }
        if !(self.jitter_secs.is_finite() && self.jitter_secs >= 1.0 && self.jitter_secs <= 86_400.0) {
            return Err(BenchError::Failed(format!(
                "jitter_secs must be 1 s to a day (at 10 Hz fewer than 10 periods say nothing), got {}",
                self.jitter_secs
            )));
        }
        Ok(())
    }
}

/// Benchmark results (all times measured on this machine, see the field docs for what each covers).
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    /// Scan-triggered ticks timed.
    pub ticks: usize,
    /// Scans published in phase 1 (best effort: a few may be dropped under load).
    pub scans_published: usize,
    /// Median scan-taken → cmd_vel-written, µs.
    pub tick_latency_us_p50: f64,
    /// 99th percentile of the same, µs (target ≤ 1,000).
    pub tick_latency_us_p99: f64,
    /// Maximum, µs.
    pub tick_latency_us_max: f64,
    /// `local_plan_steps` of the phase-1 node: control periods rolled out per tick for `local_plan` (0: none).
    pub local_plan_steps: u32,
    /// Median scan-taken → views-written, µs: the whole tick, `cmd_vel`, then the rollout for `local_plan`
    /// and `~/policy_scan`.
    pub tick_with_views_us_p50: f64,
    /// 99th percentile of the same, µs (target with the rollout on ≤ 1,000).
    pub tick_with_views_us_p99: f64,
    /// Maximum of the same, µs.
    pub tick_with_views_us_max: f64,
    /// Timer ticks in phase 1.
    pub inprocess_timer_ticks: usize,
    /// Timer periods that passed without a tick in phase 1 (a late tick skips them, never bunches).
    pub inprocess_ticks_missed: u64,
    /// p99 of |period − 100 ms| of the node's own 10 Hz timer in phase 1 (under `scan_hz` load), ms.
    pub inprocess_period_jitter_ms_p99: f64,
    /// `cmd_vel` messages timed in phase 2.
    pub cmd_vel_received: usize,
    /// Mean `cmd_vel` rate in phase 2, Hz.
    pub cmd_vel_hz: f64,
    /// Median of |inter-arrival − 100 ms| of `cmd_vel` in phase 2, ms.
    pub period_jitter_ms_p50: f64,
    /// p99 of |inter-arrival − 100 ms| of `cmd_vel` in phase 2 (node process, DDS delivery included), ms
    /// (target ≤ 5).
    pub period_jitter_ms_p99: f64,
    /// Largest |inter-arrival − 100 ms| in phase 2, ms.
    pub period_jitter_ms_max: f64,
    /// p99 of |Δ source timestamp − 100 ms| of the same `cmd_vel` messages, ms: the node's own write period,
    /// from the DDS source timestamps the node's writer stamps at `write`, so neither delivery nor the
    /// harness's scheduling is included. When this is small and `period_jitter_ms_p99` is not, the lateness is
    /// on the receiving side.
    pub source_period_jitter_ms_p99: f64,
    /// The machine's own timer jitter: p99 of |period − 100 ms| of a bare `std::thread::sleep(100 ms)` loop on a
    /// thread of the benchmark process, over the same seconds as phase 2, ms. No node can be steadier than
    /// this; on a VM it is often well above the node's 5 ms target.
    pub baseline_sleep_jitter_ms_p99: f64,
    /// Rate of `/odom` and `/tf` in phase 2, Hz, as configured (scans at 10 Hz).
    pub odom_hz: f64,
    /// Resident set of the node process at the end of phase 2, MB (target ≤ 30).
    pub rss_mb: f64,
    /// Peak resident set of the node process, MB.
    pub rss_peak_mb: f64,
    /// CPU time of the node process (all threads, the scheduler's nanosecond account) over phase 2 / wall
    /// time, in % of one core. On a VM this includes time the host took the vCPU away mid-run, so it
    /// varies from run to run; `wakeups_per_s` does not.
    pub cpu_percent_one_core: f64,
    /// CPU of the node process with no traffic at all (DDS discovery, its timer), % of one core.
    pub cpu_idle_percent_one_core: f64,
    /// The part of `cpu_percent_one_core` spent on RustDDS's own threads (the participant's event loop,
    /// which receives and sends every datagram, and discovery), % of one core; `null` where the kernel keeps
    /// no per-thread `schedstat`.
    pub cpu_dds_threads_percent_one_core: f64,
    /// The rest: the node's thread (the control loop, reading the inputs, the planner step, publishing), %
    /// of one core. This is the part the node's own code decides.
    pub cpu_node_thread_percent_one_core: f64,
    /// Voluntary context switches per second of all the node's threads over phase 2: how often it
    /// sleeps and wakes, the main cost of an otherwise idle 10 Hz loop (see docs/performance.md).
    pub wakeups_per_s: f64,
    /// The same with no traffic.
    pub wakeups_idle_per_s: f64,
    /// CPU of one wake-up of a thread that does nothing else (the bare sleep loop above, same seconds as
    /// phase 2), µs: what this machine charges any program for each sleep and wake. 51–54 µs on the
    /// nested-virtualisation build VM (docs/performance.md), where it is most of an idle loop's cost.
    pub bare_wakeup_cost_us: f64,
    /// `wakeups_per_s × bare_wakeup_cost_us`, in % of one core: the part of `cpu_percent_one_core` that a
    /// program doing nothing but waking as often as the node would cost on this machine. The rest is the
    /// node's own work (decoding, the policy, RustDDS's packet handling).
    pub cpu_wakeup_floor_percent: f64,
    /// The node exited 0 after SIGINT and a final zero twist arrived.
    pub clean_shutdown: bool,
    /// Phase 1: polls that held the node's one thread longer than `SLOW_POLL` (10 ms), per task name, as
    /// `[count, longest ms]`. Empty is what a timer that is never late looks like.
    pub slow_polls: std::collections::BTreeMap<String, (u64, f64)>,
}

impl BenchResult {
    /// One-paragraph human summary.
    pub fn summary(&self) -> String {
        format!(
            "scan→cmd_vel latency over {} ticks: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; whole tick with the \
             {}-step local_plan rollout and policy_scan: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; in-process 10 Hz timer \
             jitter p99 {:.2} ms, {} ticks missed; node process at 10 Hz: cmd_vel {:.2} Hz, period jitter p50 {:.2} / p99 {:.2} / max {:.2} ms \
             (source stamps p99 {:.2} ms; a bare sleep loop p99 {:.2} ms), RSS {:.1} MB \
             (peak {:.1}), CPU {:.2}% of one core ({:.2}% the node's thread, {:.2}% RustDDS's; {:.2}% idle), {:.1} wake-ups/s ({:.1} idle; a bare wake-up costs \
             {:.1} µs here, {:.2}% of the CPU), clean shutdown: {}",
            self.ticks,
            self.tick_latency_us_p50,
            self.tick_latency_us_p99,
            self.tick_latency_us_max,
            self.local_plan_steps,
            self.tick_with_views_us_p50,
            self.tick_with_views_us_p99,
            self.tick_with_views_us_max,
            self.inprocess_period_jitter_ms_p99,
            self.inprocess_ticks_missed,
            self.cmd_vel_hz,
            self.period_jitter_ms_p50,
            self.period_jitter_ms_p99,
            self.period_jitter_ms_max,
            self.source_period_jitter_ms_p99,
            self.baseline_sleep_jitter_ms_p99,
            self.rss_mb,
            self.rss_peak_mb,
            self.cpu_percent_one_core,
            self.cpu_node_thread_percent_one_core,
            self.cpu_dds_threads_percent_one_core,
            self.cpu_idle_percent_one_core,
            self.wakeups_per_s,
            self.wakeups_idle_per_s,
            self.bare_wakeup_cost_us,
            self.cpu_wakeup_floor_percent,
            self.clean_shutdown
        )
    }
}

/// Why the benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// DDS or node failure.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// Something the benchmark needs did not happen.
    #[error("bench node: {0}")]
    Failed(String),
}

/// `q`-quantile (0..=1) of `v` (sorted copy, nearest rank).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let i = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
    s[i]
}

/// |Δt − period| of consecutive timestamps, ms.
fn jitter_ms(times_s: &[f64], period_s: f64) -> Vec<f64> {
    times_s.windows(2).map(|w| ((w[1] - w[0]) - period_s).abs() * 1e3).collect()
}

/// Run both phases. `make` builds the planner for phase 1; `node_exe` + `node_args` start the phase-2
/// node process (normally the `dfps-nav` executable with `node`).
pub fn run_with<P, F>(
    cfg: &BenchConfig,
    make: F,
    node_exe: PathBuf,
    node_args: Vec<String>,
) -> Result<BenchResult, BenchError>
where
    P: PlannerCore + Send + 'static,
    F: FnOnce(&NodeSetup) -> Result<P, String>,
{
    cfg.validate()?;
    let model = cfg.model.clone().ok_or_else(|| BenchError::Failed("no model file given".into()))?;
    let model_arg = format!("model_path:={}", model.display());
    let setup = NodeSetup::from_args_and_env(["--ros-args", "-p", model_arg.as_str()], harness::dds(cfg.domain))?;
    let planner = make(&setup).map_err(NodeError::Planner)?;
    let local_plan_steps = setup.params.local_plan_steps;

    // ---- phase 1: in-process latency ----
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let node_setup = setup.clone();
    let node = std::thread::spawn(move || {
        let opts = RunOptions { tick_on_scan: true, record_timing: true, tick_on_clock: false };
        block_on_local(run_node(&node_setup, planner, opts, async {
            let _ = stop_rx.await;
        }))
    });
    let scans_published = block_on_local(phase1_harness(cfg))??;
    let _ = stop_tx.send(());
    let stats = node.join().map_err(|_| BenchError::Failed("the node thread panicked".into()))???;
    let skip = stats.scan_to_cmd_us.len().saturating_sub(cfg.ticks);
    let lat = &stats.scan_to_cmd_us[skip..];
    if lat.len() < cfg.ticks {
        return Err(BenchError::Failed(format!(
            "only {} of {} scans reached the node; lower --scan-hz",
            lat.len(),
            cfg.ticks
        )));
    }
    let whole = &stats.scan_to_views_us[stats.scan_to_views_us.len().saturating_sub(cfg.ticks)..];
    let timer_jitter = jitter_ms(&stats.tick_times_s, 0.1);

    // ---- phase 2: node process at 10 Hz ----
    let p2 = block_on_local(phase2(cfg, node_exe, node_args, &model))??;

    Ok(BenchResult {
        ticks: lat.len(),
        scans_published,
        tick_latency_us_p50: quantile(lat, 0.5),
        tick_latency_us_p99: quantile(lat, 0.99),
        tick_latency_us_max: quantile(lat, 1.0),
        local_plan_steps,
        tick_with_views_us_p50: quantile(whole, 0.5),
        tick_with_views_us_p99: quantile(whole, 0.99),
        tick_with_views_us_max: quantile(whole, 1.0),
        inprocess_timer_ticks: stats.tick_times_s.len(),
        inprocess_ticks_missed: stats.ticks_missed,
        inprocess_period_jitter_ms_p99: quantile(&timer_jitter, 0.99),
        cmd_vel_received: p2.arrivals,
        cmd_vel_hz: p2.hz,
        period_jitter_ms_p50: p2.jitter_p50,
        period_jitter_ms_p99: p2.jitter_p99,
        period_jitter_ms_max: p2.jitter_max,
        source_period_jitter_ms_p99: p2.source_jitter_p99,
        baseline_sleep_jitter_ms_p99: p2.baseline_jitter_p99,
        odom_hz: cfg.odom_hz,
        rss_mb: p2.rss_mb,
        rss_peak_mb: p2.rss_peak_mb,
        cpu_percent_one_core: p2.cpu_percent,
        cpu_idle_percent_one_core: p2.cpu_idle_percent,
        cpu_dds_threads_percent_one_core: p2.cpu_dds_percent,
        cpu_node_thread_percent_one_core: p2.cpu_percent - p2.cpu_dds_percent,
        wakeups_per_s: p2.wakeups_per_s,
        wakeups_idle_per_s: p2.wakeups_idle_per_s,
        bare_wakeup_cost_us: p2.bare_wakeup_cost_us,
        cpu_wakeup_floor_percent: p2.wakeups_per_s * p2.bare_wakeup_cost_us * 1e-4,
        clean_shutdown: p2.clean,
        slow_polls: stats.slow_polls.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    })
}

/// Publish the robot and a plan until the node drives, then `ticks` (+10 %) scans at `scan_hz`.
async fn phase1_harness(cfg: &BenchConfig) -> Result<usize, BenchError> {
    let mut h = harness::harness_node(cfg.domain, "bench_harness")?;
    let world = Rc::new(RefCell::new(World { scans_on: false, ..Default::default() }));
    harness::spawn_robot_at(&mut h, Rc::clone(&world), 50.0)?;
    let cmd = harness::record_cmd_vel(&mut h, "/cmd_vel")?;
    let plan_pub = harness::publisher::<msgs::Path>(&mut h, "/plan", harness::qos(true, false, 1))?;
    // Scans come from the robot task at 50 Hz until the node drives; then from the timed loop below.
    world.borrow_mut().scans_on = true;
    wait_for_commands(&plan_pub, || cmd.borrow().len(), Duration::from_secs(30)).await?;
    world.borrow_mut().scans_on = false;
    let scan_pub = harness::publisher::<msgs::LaserScan>(&mut h, "/scan", harness::qos(false, false, 5))?;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let n = cfg.ticks + cfg.ticks / 10 + 10;
    let mut iv = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.scan_hz));
    iv.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let scan = harness::scan_msg(360, 3.0);
    for _ in 0..n {
        iv.tick().await;
        let mut s = scan.clone();
        s.header.stamp = harness::wall_stamp();
        scan_pub.publish(Wire(s)).map_err(|e| BenchError::Failed(format!("scan publish failed: {e:?}")))?;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok(n)
}

async fn wait_for_commands(
    plan_pub: &ros2_client::Publisher<Wire<msgs::Path>>,
    received: impl Fn() -> usize,
    timeout: Duration,
) -> Result<(), BenchError> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        let _ = plan_pub.publish(Wire(harness::straight_path([2.0, 0.0])));
        if harness::wait_until(Duration::from_millis(500), || received() >= 3).await {
            return Ok(());
        }
    }
    Err(BenchError::Failed(format!("no cmd_vel from the node within {} s", timeout.as_secs())))
}

/// Seconds of the idle CPU measurement before the robot starts publishing.
const IDLE_SECS: u64 = 10;

struct Phase2 {
    arrivals: usize,
    hz: f64,
    jitter_p50: f64,
    jitter_p99: f64,
    jitter_max: f64,
    source_jitter_p99: f64,
    baseline_jitter_p99: f64,
    rss_mb: f64,
    rss_peak_mb: f64,
    cpu_percent: f64,
    cpu_idle_percent: f64,
    cpu_dds_percent: f64,
    wakeups_per_s: f64,
    wakeups_idle_per_s: f64,
    bare_wakeup_cost_us: f64,
    clean: bool,
}

/// CPU time and wake-ups of every thread of a process at one moment.
#[derive(Debug, Clone, Copy)]
struct ProcSample {
    /// On-CPU seconds, all threads (the scheduler's nanosecond account, `schedstat`; the tick-sampled
    /// `utime + stime` where that is missing).
    cpu_s: f64,
    /// On-CPU seconds of the threads RustDDS names `RustDDS …` (NaN without `schedstat`).
    dds_cpu_s: f64,
    /// Voluntary context switches, all threads: each is one sleep and one wake-up.
    wakeups: u64,
}

impl ProcSample {
    fn read(pid: u32) -> Result<ProcSample, BenchError> {
        let fail = || BenchError::Failed(format!("cannot read /proc/{pid} (the node exited?)"));
        let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).map_err(|_| fail())?;
        let (mut cpu_s, mut dds_cpu_s, mut wakeups, mut all_schedstat) = (0.0, 0.0, 0u64, true);
        for t in tasks.flatten() {
            let dir = t.path();
            let dds = std::fs::read_to_string(dir.join("comm")).is_ok_and(|c| c.starts_with("RustDDS"));
            match std::fs::read_to_string(dir.join("schedstat")) {
                Ok(st) => {
                    let run = schedstat_run_s(&st).unwrap_or(0.0);
                    cpu_s += run;
                    dds_cpu_s += if dds { run } else { 0.0 };
                }
                Err(_) => all_schedstat = false,
            }
            if let Ok(st) = std::fs::read_to_string(dir.join("status")) {
                wakeups += st
                    .lines()
                    .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
                    .and_then(|v| v.trim().parse::<u64>().ok())
                    .unwrap_or(0);
            }
        }
        if !all_schedstat {
            cpu_s = cpu_seconds_from_stat(pid).ok_or_else(fail)?;
            dds_cpu_s = f64::NAN;
        }
        Ok(ProcSample { cpu_s, dds_cpu_s, wakeups })
    }

    /// (CPU in % of one core, wake-ups per second) from `self` to `later`, `secs` apart.
    fn rates(&self, later: &ProcSample, secs: f64) -> (f64, f64) {
        ((later.cpu_s - self.cpu_s) / secs * 100.0, later.wakeups.saturating_sub(self.wakeups) as f64 / secs)
    }

    /// CPU of RustDDS's threads from `self` to `later`, `secs` apart, in % of one core.
    fn dds_percent(&self, later: &ProcSample, secs: f64) -> f64 {
        (later.dds_cpu_s - self.dds_cpu_s) / secs * 100.0
    }
}

/// On-CPU seconds from the text of a `/proc/…/schedstat` file (its first field, in ns).
fn schedstat_run_s(schedstat: &str) -> Option<f64> {
    Some(schedstat.split_whitespace().next()?.parse::<f64>().ok()? * 1e-9)
}

/// CPU seconds (user + system) of process `pid` from `/proc/PID/stat` (clock-tick resolution).
fn cpu_seconds_from_stat(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15 (1-based).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / clock_ticks_per_second())
}

fn clock_ticks_per_second() -> f64 {
    std::process::Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok())
        .unwrap_or(100.0)
}

/// `VmRSS` and `VmHWM` of `pid`, MB.
fn rss_mb(pid: u32) -> Option<(f64, f64)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = |key: &str| -> Option<f64> {
        s.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse::<f64>().ok()
    };
    Some((kb("VmRSS:")? / 1024.0, kb("VmHWM:")? / 1024.0))
}

async fn phase2(
    cfg: &BenchConfig,
    exe: PathBuf,
    mut args: Vec<String>,
    model: &std::path::Path,
) -> Result<Phase2, BenchError> {
    let domain = cfg.domain + 1;
    let mut h = harness::harness_node(domain, "bench_harness_10hz")?;
    let world = Rc::new(RefCell::new(World::default()));
    // One reader, as a base controller has: each reliable reader adds its acknowledgements to the node's
    // traffic.
    let cmd = record_commands(&mut h, "/cmd_vel")?;
    let plan_pub = harness::publisher::<msgs::Path>(&mut h, "/plan", harness::qos(true, false, 1))?;
    args.extend(["--ros-args".to_string(), "-p".to_string(), format!("model_path:={}", model.display())]);
    let mut child = std::process::Command::new(&exe)
        .args(&args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_LOCALHOST_ONLY", "1")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        // RustDDS reports the participant's own teardown at error level; keep the benchmark output clean.
        .env("RUST_LOG", "warn,rustdds=off,ros2_client=off")
        .spawn()
        .map_err(|e| BenchError::Failed(format!("cannot start {}: {e}", exe.display())))?;
    let pid = child.id();
    let r = async {
        // Idle first: the node with no traffic (only DDS discovery and its own timer).
        tokio::time::sleep(Duration::from_secs(2)).await;
        let idle0 = ProcSample::read(pid)?;
        let ti = Instant::now();
        tokio::time::sleep(Duration::from_secs(IDLE_SECS)).await;
        let idle = idle0.rates(&ProcSample::read(pid)?, ti.elapsed().as_secs_f64());
        harness::spawn_robot_rates(&mut h, Rc::clone(&world), 10.0, cfg.odom_hz)?;
        wait_for_commands(&plan_pub, || cmd.borrow().len(), Duration::from_secs(30)).await?;
        tokio::time::sleep(Duration::from_secs(1)).await;
        let cpu0 = ProcSample::read(pid)?;
        let t0 = Instant::now();
        let n0 = cmd.borrow().len();
        let secs = cfg.jitter_secs;
        let baseline = std::thread::spawn(move || sleep_loop(secs));
        tokio::time::sleep(Duration::from_secs_f64(cfg.jitter_secs)).await;
        let base = baseline.join().unwrap_or_default();
        let wall = t0.elapsed().as_secs_f64();
        let cpu1 = ProcSample::read(pid)?;
        let busy = cpu0.rates(&cpu1, wall);
        let dds = cpu0.dds_percent(&cpu1, wall);
        let (rss, peak) =
            rss_mb(pid).ok_or_else(|| BenchError::Failed("cannot read the node's /proc status".into()))?;
        let times: Vec<f64> = cmd.borrow()[n0..].iter().map(|c| c.at.duration_since(t0).as_secs_f64()).collect();
        let src: Vec<f64> = cmd.borrow()[n0..].iter().filter_map(|c| c.source_s).collect();
        Ok::<_, BenchError>((times, src, base, wall, busy, dds, rss, peak, idle))
    }
    .await;
    // SIGINT, as Ctrl-C or `ros2 launch` would send.
    let n_before = cmd.borrow().len();
    let _ = std::process::Command::new("kill").args(["-INT", &pid.to_string()]).status();
    let status = tokio::task::spawn_blocking(move || child.wait())
        .await
        .map_err(|e| BenchError::Failed(format!("waiting for the node: {e}")))?
        .map_err(|e| BenchError::Failed(format!("waiting for the node: {e}")))?;
    harness::wait_until(Duration::from_secs(1), || cmd.borrow().len() > n_before).await;
    let final_zero = cmd.borrow().last().is_some_and(|c| c.v == [0.0, 0.0]) && cmd.borrow().len() > n_before;
    let (times, src, base, wall, busy, dds, rss, peak, idle) = r?;
    let jit = jitter_ms(&times, 0.1);
    let src_jit = jitter_ms(&src, 0.1);
    Ok(Phase2 {
        arrivals: times.len(),
        hz: times.len() as f64 / wall,
        jitter_p50: quantile(&jit, 0.5),
        jitter_p99: quantile(&jit, 0.99),
        jitter_max: quantile(&jit, 1.0),
        source_jitter_p99: quantile(&src_jit, 0.99),
        baseline_jitter_p99: quantile(&jitter_ms(&base.times_s, 0.1), 0.99),
        rss_mb: rss,
        rss_peak_mb: peak,
        cpu_percent: busy.0,
        cpu_idle_percent: idle.0,
        cpu_dds_percent: dds,
        wakeups_per_s: busy.1,
        wakeups_idle_per_s: idle.1,
        bare_wakeup_cost_us: base.cpu_s / base.times_s.len().max(1) as f64 * 1e6,
        clean: status.success() && final_zero,
    })
}

/// A bare 100 ms `std::thread::sleep` loop: the machine's timer jitter and its cost of a wake-up.
#[derive(Default)]
struct SleepLoop {
    /// Wake-up times, s from the start.
    times_s: Vec<f64>,
    /// The thread's own CPU time over the loop (scheduler's account), s.
    cpu_s: f64,
}

/// Run [`SleepLoop`] on the calling thread for `secs`.
fn sleep_loop(secs: f64) -> SleepLoop {
    let cpu = || {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| schedstat_run_s(&s))
            .unwrap_or(f64::NAN)
    };
    let (t0, c0) = (Instant::now(), cpu());
    let mut times_s = Vec::new();
    while t0.elapsed().as_secs_f64() < secs {
        std::thread::sleep(Duration::from_millis(100));
        times_s.push(t0.elapsed().as_secs_f64());
    }
    SleepLoop { times_s, cpu_s: cpu() - c0 }
}

/// One `cmd_vel` as the benchmark's base controller receives it.
struct ReceivedCmd {
    /// Arrival time.
    at: Instant,
    /// (linear.x, linear.y), m/s.
    v: [f64; 2],
    /// DDS source timestamp (the node's `write`), s.
    source_s: Option<f64>,
}

/// Record every `Twist` on `topic` with one reliable reader, in arrival order.
fn record_commands(node: &mut ros2_client::Node, topic: &str) -> Result<Rc<RefCell<Vec<ReceivedCmd>>>, NodeError> {
    harness::record_with::<msgs::Twist, _>(node, topic, |t, info| {
        Some(ReceivedCmd {
            at: Instant::now(),
            v: [t.linear.x, t.linear.y],
            source_s: info.source_timestamp().map(|t| t.to_nanos() as f64 * 1e-9),
        })
    })
}

/// `dfps-nav bench node`: both phases with the real planner; phase 2 runs this executable as `… node`.
/// Without `cfg.model`, a random actor of the paper's size is written to a temp file and used.
pub fn run(cfg: &BenchConfig) -> Result<BenchResult, BenchError> {
    let exe = std::env::current_exe().map_err(|e| BenchError::Failed(format!("cannot find this executable: {e}")))?;
    let mut cfg = cfg.clone();
    let tmp = std::env::temp_dir().join(format!("dfps_nav_bench_model_{}.safetensors", std::process::id()));
    if cfg.model.is_none() {
        crate::model::PolicyModel::random(0, 1.0).save(&tmp).map_err(|e| BenchError::Failed(e.to_string()))?;
        cfg.model = Some(tmp.clone());
    }
    let r = run_with(&cfg, super::planner_api::load_planner, exe, vec!["node".into()]);
    let _ = std::fs::remove_file(&tmp);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sleep_loop_counts_its_wake_ups_and_its_own_cpu() {
        let b = sleep_loop(0.35);
        // Four 100 ms sleeps fit, fewer if the machine is slow to wake the thread.
        assert!((1..=4).contains(&b.times_s.len()), "{:?}", b.times_s);
        assert!(b.times_s.windows(2).all(|w| w[1] - w[0] >= 0.1), "{:?}", b.times_s);
        // Its own CPU, not the process's: a thread that sleeps nearly all of 0.4 s uses far less than that.
        assert!(b.cpu_s.is_finite() && b.cpu_s > 0.0 && b.cpu_s < 0.1, "{}", b.cpu_s);
    }

    #[test]
    fn quantiles_and_jitter() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert!(quantile(&[], 0.5).is_nan());
        let j = jitter_ms(&[0.0, 0.1, 0.205, 0.3], 0.1);
        assert!((j[0]).abs() < 1e-9 && (j[1] - 5.0).abs() < 1e-6 && (j[2] - 5.0).abs() < 1e-6);
    }
}
