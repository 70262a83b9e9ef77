//! What a fault-injection soak reports ([`super::soak`]): per occurrence, per fault kind, the node's memory,
//! and the printed summary; with the statistics they are computed with.

use super::faults::{Expect, FaultKind};
use serde::Serialize;

/// One fault occurrence as observed.
#[derive(Debug, Clone, Serialize)]
pub struct EventReport {
    /// What went wrong.
    pub kind: FaultKind,
    /// Scheduled onset, s after the start.
    pub scheduled_s: f64,
    /// Onset as applied, s after the start.
    pub onset_s: Option<f64>,
    /// Clear as applied, s after the start.
    pub clear_s: Option<f64>,
    /// The robot was being driven at the onset.
    pub driving_at_onset: bool,
    /// An episode ended between the onset and the stop (or, for a plan flood, during it).
    pub episode_ended: bool,
    /// Onset to the first zero command, s.
    pub stop_latency_s: Option<f64>,
    /// Clear to the first non-zero command, s.
    pub resume_latency_s: Option<f64>,
    /// Zero commands between onset and clear.
    pub zero_commands: u32,
    /// Longest stretch of zero commands from the onset to `resume_within_s` after the clear, s.
    pub longest_stop_s: f64,
    /// Counted in the statistics.
    pub measured: bool,
    /// Why it failed its criterion (empty: passed or not measured).
    pub failure: Option<String>,
}

/// One fault kind over the soak.
#[derive(Debug, Clone, Serialize)]
pub struct KindReport {
    /// The kind.
    pub kind: FaultKind,
    /// What the node must do.
    pub expect: Expect,
    /// Occurrences scheduled.
    pub scheduled: usize,
    /// Occurrences measured (driven at onset, episode not ended first).
    pub measured: usize,
    /// Measured occurrences that stopped the robot.
    pub stopped: usize,
    /// Largest stop latency, s.
    pub stop_latency_max_s: Option<f64>,
    /// 99th percentile of the stop latency (nearest rank), s.
    pub stop_latency_p99_s: Option<f64>,
    /// Mean stop latency, s.
    pub stop_latency_mean_s: Option<f64>,
    /// Measured occurrences after which driving resumed within the bound.
    pub resumed: usize,
    /// Largest resume latency, s.
    pub resume_latency_max_s: Option<f64>,
    /// Zero commands during measured occurrences.
    pub zero_commands: u64,
    /// Longest stop during a measured occurrence, s.
    pub longest_stop_s: f64,
    /// Measured occurrences that failed.
    pub failed: usize,
}

/// The node's resident memory over the soak.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RssReport {
    /// Samples taken.
    pub samples: usize,
    /// First sample, MB.
    pub start_mb: Option<f64>,
    /// First sample after the warm-up, MB.
    pub after_warmup_mb: Option<f64>,
    /// Last sample, MB.
    pub end_mb: Option<f64>,
    /// Largest sample, MB.
    pub max_mb: Option<f64>,
    /// Least-squares slope after the warm-up, MB per hour.
    pub slope_mb_per_h: Option<f64>,
    /// The same slope of the anonymous part alone (`RssAnon`: heap and stacks, where a leak shows), MB per
    /// hour. The rest is file-backed (`RssFile`): pages of the binary and libraries mapped as they are first
    /// touched, here also by the sim-robot, which runs the same binary; it can only grow to their size.
    pub anon_slope_mb_per_h: Option<f64>,
    /// First and last `RssAnon` sample, MB.
    pub anon_mb: Option<[f64; 2]>,
    /// First and last `RssFile` sample, MB.
    pub file_mb: Option<[f64; 2]>,
    /// Every sample: seconds after the start, `VmRSS`, `RssAnon`, `RssFile` in MB.
    pub series: Vec<[f64; 4]>,
}

/// What a soak measured, and whether it passed.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    /// Length of the fault-driving part, s.
    pub duration_s: f64,
    /// Criteria applied.
    pub criteria: super::faults::Criteria,
    /// Episodes finished.
    pub episodes: u64,
    /// Goals reached (simulator success).
    pub goals_reached: u64,
    /// Episodes that ended in a collision.
    pub collisions: u64,
    /// Episodes that timed out.
    pub timeouts: u64,
    /// Commands received.
    pub commands_received: u64,
    /// Sensor steps published.
    pub steps: u64,
    /// Per kind, in [`FaultKind::ALL`] order.
    pub kinds: Vec<KindReport>,
    /// Every occurrence.
    pub events: Vec<EventReport>,
    /// The node's memory.
    pub rss: RssReport,
    /// The node's process was alive at the end (`None`: no PID given).
    pub node_alive: Option<bool>,
    /// Every failed criterion, in words.
    pub failures: Vec<String>,
}

impl SoakReport {
    /// Whether every criterion held.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// The printed summary.
    pub fn summary(&self) -> String {
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{:.0}", s * 1e3));
        let mut s = format!(
            "soak: {:.0} s, {} episodes, {} goals reached ({} collisions, {} timeouts), {} commands, {} steps\n\
             kind               expect        sched meas stop  max ms  p99 ms mean ms resumed max ms  zeros longest s\n",
            self.duration_s,
            self.episodes,
            self.goals_reached,
            self.collisions,
            self.timeouts,
            self.commands_received,
            self.steps
        );
        for k in &self.kinds {
            let expect = match k.expect {
                Expect::Stop => "stop",
                Expect::KeepDriving => "keep driving",
                Expect::Recover => "recover",
            };
            s += &format!(
                "{:<18} {:<13} {:>5} {:>4} {:>4} {:>7} {:>7} {:>7} {:>7} {:>6} {:>6} {:>9.2}\n",
                k.kind.name(),
                expect,
                k.scheduled,
                k.measured,
                k.stopped,
                ms(k.stop_latency_max_s),
                ms(k.stop_latency_p99_s),
                ms(k.stop_latency_mean_s),
                k.resumed,
                ms(k.resume_latency_max_s),
                k.zero_commands,
                k.longest_stop_s
            );
        }
        let mb = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
        s += &format!(
            "node RSS: start {} MB, after warm-up {} MB, end {} MB, max {} MB, slope {} MB/h ({} samples); \
             anonymous {} MB/h\n",
            mb(self.rss.start_mb),
            mb(self.rss.after_warmup_mb),
            mb(self.rss.end_mb),
            mb(self.rss.max_mb),
            self.rss.slope_mb_per_h.map_or("-".to_string(), |x| format!("{x:+.3}")),
            self.rss.samples,
            self.rss.anon_slope_mb_per_h.map_or("-".to_string(), |x| format!("{x:+.3}")),
        );
        if let Some(alive) = self.node_alive {
            s += &format!("node process alive at the end: {alive}\n");
        }
        if self.failures.is_empty() {
            s += "soak PASSED\n";
        } else {
            s += &format!("soak FAILED ({}):\n", self.failures.len());
            for f in &self.failures {
                s += &format!("  {f}\n");
            }
        }
        s
    }
}

/// The node's resident set size `[VmRSS, RssAnon, RssFile]`, MB, from `/proc/PID/status` (`None`: gone or
/// unreadable).
pub fn rss_mb(pid: u32) -> Option<[f64; 3]> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<f64> {
        let kb: f64 = text.lines().find_map(|l| l.strip_prefix(name))?.split_whitespace().next()?.parse().ok()?;
        Some(kb / 1024.0)
    };
    Some([field("VmRSS:")?, field("RssAnon:")?, field("RssFile:")?])
}

/// Least-squares slope of `y` over `x` (`None` with fewer than 3 points or no spread in `x`).
pub fn slope(points: &[[f64; 2]]) -> Option<f64> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0] / n, b + p[1] / n));
    let (sxy, sxx) =
        points.iter().fold((0.0, 0.0), |(a, b), p| (a + (p[0] - mx) * (p[1] - my), b + (p[0] - mx).powi(2)));
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Nearest-rank percentile `q` (0–1) of `v`.
pub fn percentile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    Some(s[rank - 1])
}
