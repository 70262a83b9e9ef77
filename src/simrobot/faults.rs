//! Fault schedules for the soak (`dfps-nav sim-robot --faults SPEC`): what goes wrong, when, and how the node
//! must answer. Pure scheduling logic, no DDS; [`super::soak`] applies it to the wire and measures.
//!
//! A spec is a small TOML file (`configs/faults/soak.toml`, or the built-in names [`BUILTIN`]):
//!
//! ```toml
//! duration_s = 1800        # length of the soak, s of wall time
//! [[fault]]
//! kind = "scan_dropout"    # see FaultKind
//! start_s = 20.0           # first onset, s after the soak starts
//! duration_s = 1.0         # how long each occurrence lasts
//! period_s = 120.0         # repeat every period_s (omit: once)
//! ```
//!
//! Occurrences must not overlap, and each must leave `criteria.resume_within_s` before the next one (and the
//! end), so every stop and every resume is attributed to exactly one fault.

use serde::{Deserialize, Serialize};
use std::fmt;

/// What the sim-robot does wrong while a fault is active.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// No `/scan` at all (a laser driver that hangs).
    ScanDropout,
    /// Every range NaN (REP-117: invalid measurement), a laser that returns only errors.
    ScanNan,
    /// Ranges alternate NaN and `+inf`: not one finite reading, errors among "nothing in range".
    ScanNanInf,
    /// `/tf` carries `map → odom` only: the odometry's `odom → base_link` stops.
    TfGap,
    /// `/tf` stamped `stale_s` in the past (a lagging TF publisher).
    TfStale,
    /// `/odom` and `odom → base_link` jump `jump_m` in a new direction at every message (a teleporting
    /// odometry, e.g. an estimator resetting).
    OdomJump,
    /// The current plan republished on `/plan` at `rate_hz`: not a fault of the inputs, the node must keep
    /// driving (no stall, no growth).
    PlanFlood,
    /// The scan, odometry and TF publishers are deleted and created again after `duration_s` (a driver
    /// process restarting).
    PublisherRestart,
    /// `/clock` and every stamp jump `jump_s` forward at the onset and back at the clear (`use_sim_time`).
    ClockJump,
}

impl FaultKind {
    /// Every kind, in report order.
    pub const ALL: [FaultKind; 9] = [
        FaultKind::ScanDropout,
        FaultKind::ScanNan,
        FaultKind::ScanNanInf,
        FaultKind::TfGap,
        FaultKind::TfStale,
        FaultKind::OdomJump,
        FaultKind::PlanFlood,
        FaultKind::PublisherRestart,
        FaultKind::ClockJump,
    ];

    /// The spelling in specs and reports.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::ScanDropout => "scan_dropout",
            FaultKind::ScanNan => "scan_nan",
            FaultKind::ScanNanInf => "scan_nan_inf",
            FaultKind::TfGap => "tf_gap",
            FaultKind::TfStale => "tf_stale",
            FaultKind::OdomJump => "odom_jump",
            FaultKind::PlanFlood => "plan_flood",
            FaultKind::PublisherRestart => "publisher_restart",
            FaultKind::ClockJump => "clock_jump",
        }
    }

    /// What the node must do: stop for a fault of its inputs, keep driving through a plan flood. A clock
    /// jump leaves the inputs valid once fresh ones arrive, so a stop is allowed but not required; driving
    /// must resume within `resume_within_s` of each jump either way.
    pub fn expect(self) -> Expect {
        match self {
            FaultKind::PlanFlood => Expect::KeepDriving,
            FaultKind::ClockJump => Expect::Recover,
            _ => Expect::Stop,
        }
    }

    /// The kind-specific parameter this kind takes, with its default.
    fn magnitude(self) -> Option<(&'static str, f64)> {
        match self {
            FaultKind::TfStale => Some(("stale_s", 1.0)),
            FaultKind::OdomJump => Some(("jump_m", 0.5)),
            FaultKind::PlanFlood => Some(("rate_hz", 50.0)),
            FaultKind::ClockJump => Some(("jump_s", 5.0)),
            _ => None,
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The node's required answer to a fault kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// A zero command within `stop_within_s` of the onset, driving again within `resume_within_s` of the clear.
    Stop,
    /// No zero command while it lasts (the episode going on).
    KeepDriving,
    /// Driving within `resume_within_s` of the onset and of the clear; a stop in between is allowed.
    Recover,
}

/// Pass/fail thresholds of a soak.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Criteria {
    /// A fault of the inputs must bring a zero command within this long of its onset, s.
    pub stop_within_s: f64,
    /// Driving must resume within this long of a fault's clear, s.
    pub resume_within_s: f64,
    /// Largest allowed growth of the node's resident memory, MB per hour (least-squares slope after
    /// `warmup_s`).
    pub max_rss_growth_mb_per_h: f64,
    /// Seconds at the start left out of the RSS fit (allocator and discovery warm-up).
    pub warmup_s: f64,
    /// Seconds between RSS samples.
    pub rss_period_s: f64,
    /// Fewest goals that must be reached (a soak where the robot never arrives is not a closed loop).
    pub min_goals: u64,
}

impl Default for Criteria {
    fn default() -> Self {
        Self {
            stop_within_s: 0.3,
            resume_within_s: 2.0,
            max_rss_growth_mb_per_h: 1.0,
            warmup_s: 60.0,
            rss_period_s: 5.0,
            min_goals: 1,
        }
    }
}

/// One `[[fault]]` entry as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEntry {
    /// What goes wrong.
    pub kind: FaultKind,
    /// First onset, s after the start.
    pub start_s: f64,
    /// Length of each occurrence, s.
    pub duration_s: f64,
    /// Repeat period, s (none: once).
    #[serde(default)]
    pub period_s: Option<f64>,
    /// `tf_stale`: how old the stamps are, s (default 1).
    #[serde(default)]
    pub stale_s: Option<f64>,
    /// `odom_jump`: size of each jump, m (default 0.5).
    #[serde(default)]
    pub jump_m: Option<f64>,
    /// `plan_flood`: republication rate, Hz (default 50).
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// `clock_jump`: size of the jump, s (default 5).
    #[serde(default)]
    pub jump_s: Option<f64>,
}

/// A whole spec file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Length of the soak, s.
    pub duration_s: f64,
    /// Thresholds.
    #[serde(default)]
    pub criteria: Criteria,
    /// The faults.
    #[serde(default, rename = "fault")]
    pub faults: Vec<FaultEntry>,
}

/// Why a spec was refused.
#[derive(Debug, thiserror::Error)]
pub enum FaultSpecError {
    /// Not readable.
    #[error("cannot read fault spec {path}: {source}")]
    Read {
        /// File.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid TOML for a spec.
    #[error("fault spec {path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// The TOML error (names the line and the field).
        message: String,
    },
    /// Valid TOML, impossible schedule.
    #[error("fault spec {path}: {message}")]
    Invalid {
        /// File.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// Built-in specs, `--faults NAME`: `default` (30 min, every kind several times) and `ci` (2 min).
pub const BUILTIN: [(&str, &str); 2] =
    [("default", include_str!("../../configs/faults/soak.toml")), ("ci", include_str!("../../configs/faults/ci.toml"))];

/// One occurrence of a fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultEvent {
    /// What goes wrong.
    pub kind: FaultKind,
    /// Onset, s after the start.
    pub start_s: f64,
    /// Clear, s after the start.
    pub end_s: f64,
    /// The kind's parameter (`stale_s`, `jump_m`, `rate_hz`, `jump_s`; 0 for kinds without one).
    pub magnitude: f64,
}

impl FaultEvent {
    /// Whether it is active at `t` (s after the start).
    pub fn active_at(&self, t: f64) -> bool {
        t >= self.start_s && t < self.end_s
    }
}

/// A checked spec, expanded into its occurrences in time order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Schedule {
    /// Length of the soak, s.
    pub duration_s: f64,
    /// Thresholds.
    pub criteria: Criteria,
    /// Every occurrence, sorted by onset, none overlapping.
    pub events: Vec<FaultEvent>,
}

impl Schedule {
    /// `spec` is a built-in name ([`BUILTIN`]) or a path to a TOML file.
    pub fn load(spec: &str) -> Result<Schedule, FaultSpecError> {
        match BUILTIN.iter().find(|(n, _)| *n == spec) {
            Some((name, text)) => Self::parse(text, &format!("(built-in '{name}')")),
            None => {
                let text = std::fs::read_to_string(spec)
                    .map_err(|source| FaultSpecError::Read { path: spec.to_string(), source })?;
                Self::parse(&text, spec)
            }
        }
    }

    /// Parse and check a spec's text; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Schedule, FaultSpecError> {
        let spec: FaultSpec =
            toml::from_str(text).map_err(|e| FaultSpecError::Parse { path: path.into(), message: e.to_string() })?;
        Self::from_spec(spec).map_err(|message| FaultSpecError::Invalid { path: path.into(), message })
    }

    /// Check `spec` and expand it.
    pub fn from_spec(spec: FaultSpec) -> Result<Schedule, String> {
        let c = &spec.criteria;
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} must be a positive number of seconds, got {v}"))
            }
        };
        positive("duration_s", spec.duration_s)?;
        positive("criteria.stop_within_s", c.stop_within_s)?;
        positive("criteria.resume_within_s", c.resume_within_s)?;
        positive("criteria.rss_period_s", c.rss_period_s)?;
        if !(c.max_rss_growth_mb_per_h.is_finite() && c.max_rss_growth_mb_per_h >= 0.0) {
            return Err(format!("criteria.max_rss_growth_mb_per_h must be ≥ 0, got {}", c.max_rss_growth_mb_per_h));
        }
        if !(c.warmup_s.is_finite() && c.warmup_s >= 0.0 && c.warmup_s < spec.duration_s) {
            return Err(format!("criteria.warmup_s must be in [0, duration_s), got {}", c.warmup_s));
        }
        let mut events = Vec::new();
        for (i, f) in spec.faults.iter().enumerate() {
            let at = |m: String| format!("fault #{} ({}): {m}", i + 1, f.kind);
            if !(f.start_s.is_finite() && f.start_s >= 0.0) {
                return Err(at(format!("start_s must be ≥ 0, got {}", f.start_s)));
            }
            positive("duration_s", f.duration_s).map_err(at)?;
            let given = [("stale_s", f.stale_s), ("jump_m", f.jump_m), ("rate_hz", f.rate_hz), ("jump_s", f.jump_s)];
            let own = f.kind.magnitude();
            for (name, v) in given {
                if v.is_some() && own.is_none_or(|(n, _)| n != name) {
                    let takes = own.map_or("no parameter".to_string(), |(n, _)| format!("only {n}"));
                    return Err(at(format!("{name} does not apply to {} (it takes {takes})", f.kind)));
                }
            }
            let magnitude = match own {
                Some((name, default)) => {
                    let v = given.iter().find(|(n, _)| *n == name).and_then(|(_, v)| *v).unwrap_or(default);
                    positive(name, v).map_err(at)?;
                    v
                }
                None => 0.0,
            };
            let period = match f.period_s {
                Some(p) => {
                    positive("period_s", p).map_err(at)?;
                    if p <= f.duration_s {
                        return Err(at(format!("period_s ({p}) must exceed duration_s ({})", f.duration_s)));
                    }
                    Some(p)
                }
                None => None,
            };
            let mut t = f.start_s;
            while t + f.duration_s + c.resume_within_s <= spec.duration_s {
                events.push(FaultEvent { kind: f.kind, start_s: t, end_s: t + f.duration_s, magnitude });
                match period {
                    Some(p) => t += p,
                    None => break,
                }
            }
        }
        events.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        for w in events.windows(2) {
            if w[1].start_s < w[0].end_s + c.resume_within_s {
                return Err(format!(
                    "{} at {:.1}–{:.1} s and {} at {:.1} s leave less than criteria.resume_within_s = {} s between \
                     them; shift start_s or period_s so that each fault is measured on its own",
                    w[0].kind, w[0].start_s, w[0].end_s, w[1].kind, w[1].start_s, c.resume_within_s
                ));
            }
        }
        Ok(Schedule { duration_s: spec.duration_s, criteria: spec.criteria, events })
    }

    /// The occurrence active at `t`, if any (occurrences never overlap).
    pub fn active_at(&self, t: f64) -> Option<(usize, &FaultEvent)> {
        // Few events (tens to hundreds) and one query per 10 ms: a binary search by onset.
        let i = self.events.partition_point(|e| e.start_s <= t);
        let i = i.checked_sub(1)?;
        let e = &self.events[i];
        e.active_at(t).then_some((i, e))
    }

    /// How many occurrences of `kind` there are.
    pub fn count(&self, kind: FaultKind) -> usize {
        self.events.iter().filter(|e| e.kind == kind).count()
    }
}

/// The `k`-th odometry jump of size `m`: a new direction each message (golden-angle steps), so consecutive
/// samples are `m`-ish apart and never consistent with each other.
pub fn odom_jump_offset(k: u64, m: f64) -> [f64; 2] {
    let a = k as f64 * 2.399_963_229_728_653;
    [m * a.cos(), m * a.sin()]
}

/// The ranges of a `scan_nan_inf` burst: NaN, `+inf`, NaN, … (not one finite reading).
pub fn nan_inf_ranges(n: usize) -> Vec<f32> {
    (0..n).map(|i| if i % 2 == 0 { f32::NAN } else { f32::INFINITY }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Schedule, FaultSpecError> {
        Schedule::parse(text, "test.toml")
    }

    #[test]
    fn periods_expand_within_the_duration_and_sort() {
        let s = parse(
            "duration_s = 100\n[criteria]\nresume_within_s = 2\nwarmup_s = 0\n\
             [[fault]]\nkind = \"scan_dropout\"\nstart_s = 10\nduration_s = 1\nperiod_s = 40\n\
             [[fault]]\nkind = \"tf_stale\"\nstart_s = 20\nduration_s = 2\nstale_s = 0.8\n",
        )
        .unwrap();
        let got: Vec<_> = s.events.iter().map(|e| (e.kind, e.start_s, e.end_s, e.magnitude)).collect();
        assert_eq!(
            got,
            vec![
                (FaultKind::ScanDropout, 10.0, 11.0, 0.0),
                (FaultKind::TfStale, 20.0, 22.0, 0.8),
                (FaultKind::ScanDropout, 50.0, 51.0, 0.0),
                // 90 + 1 + 2 ≤ 100: still measured to its resume.
                (FaultKind::ScanDropout, 90.0, 91.0, 0.0),
            ]
        );
        assert_eq!(s.active_at(10.5).map(|(i, _)| i), Some(0));
        assert_eq!(s.active_at(11.0), None, "the clear is exclusive");
        assert_eq!(s.active_at(21.9).map(|(_, e)| e.kind), Some(FaultKind::TfStale));
        assert_eq!(s.active_at(5.0), None);
        assert_eq!(s.count(FaultKind::ScanDropout), 3);
    }

    #[test]
    fn defaults_fill_the_kind_parameter() {
        let s = parse("duration_s = 60\n[criteria]\nwarmup_s = 0\n[[fault]]\nkind = \"clock_jump\"\nstart_s = 5\nduration_s = 3\n").unwrap();
        assert_eq!(s.events[0].magnitude, 5.0);
        assert_eq!(s.criteria.stop_within_s, 0.3);
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        let err = |t: &str| parse(t).unwrap_err().to_string();
        let e = err("duration_s = 60\n[[fault]]\nkind = \"scan_melt\"\nstart_s = 1\nduration_s = 1\n");
        assert!(e.contains("scan_melt") && e.contains("scan_dropout"), "{e}");
        let e = err("duration_s = 60\n[[fault]]\nkind = \"tf_gap\"\nstart_s = 1\nduration_s = 1\nspeed = 3\n");
        assert!(e.contains("speed"), "{e}");
        let e = err("duration_s = 60\n[criteria]\nwarmup_s = 0\n[[fault]]\nkind = \"tf_gap\"\nstart_s = 1\nduration_s = 1\njump_m = 3\n");
        assert!(e.contains("jump_m does not apply to tf_gap"), "{e}");
        let e = err(
            "duration_s = 60\n[criteria]\nwarmup_s = 0\n[[fault]]\nkind = \"tf_gap\"\nstart_s = 1\nduration_s = -1\n",
        );
        assert!(e.contains("fault #1 (tf_gap): duration_s"), "{e}");
        let e = err("duration_s = 60\n[criteria]\nwarmup_s = 0\n[[fault]]\nkind = \"tf_gap\"\nstart_s = 1\nduration_s = 2\nperiod_s = 2\n");
        assert!(e.contains("period_s"), "{e}");
        let e = err(
            "duration_s = 60\n[criteria]\nwarmup_s = 0\n[[fault]]\nkind = \"tf_gap\"\nstart_s = 10\nduration_s = 2\n\
             [[fault]]\nkind = \"scan_nan\"\nstart_s = 13\nduration_s = 1\n",
        );
        assert!(e.contains("tf_gap at 10.0") && e.contains("scan_nan at 13.0"), "{e}");
        assert!(matches!(Schedule::load("/no/such/file.toml"), Err(FaultSpecError::Read { .. })));
    }

    #[test]
    fn builtin_specs_cover_every_kind() {
        for (name, _) in BUILTIN {
            let s = Schedule::load(name).unwrap();
            for k in FaultKind::ALL {
                assert!(s.count(k) >= 1, "{name}: no {k}");
            }
        }
        assert!(Schedule::load("ci").unwrap().duration_s <= 130.0, "the CI soak is about 2 minutes");
        assert!(Schedule::load("default").unwrap().duration_s >= 1800.0, "the long soak is at least 30 minutes");
    }

    #[test]
    fn jumps_are_inconsistent_sample_to_sample_and_bursts_have_no_finite_reading() {
        for k in 0..50 {
            let (a, b) = (odom_jump_offset(k, 0.5), odom_jump_offset(k + 1, 0.5));
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) > 0.3, "jump {k} too small");
            assert!((a[0].hypot(a[1]) - 0.5).abs() < 1e-12);
        }
        let r = nan_inf_ranges(360);
        assert!(r.iter().all(|v| !v.is_finite()) && r.iter().any(|v| v.is_nan()) && r.contains(&f32::INFINITY));
    }
}
