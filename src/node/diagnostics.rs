//! The node's `/diagnostics` report: what the controller is doing and why it stopped, as a
//! `diagnostic_msgs/DiagnosticArray` that `rqt_robot_monitor`, `diagnostic_aggregator` and fleet tools read.
//!
//! A robot that stops for a stale scan says so in the node's log, which is on the robot; this puts the same
//! line on the wire, with a level a monitor can act on. Published every `diagnostic_period` seconds (as
//! `diagnostic_updater` does, default 1 s) and at once when the controller's state changes, so a stop is
//! seen within one control tick. Pure: the runtime hands it the controller's [`Health`] after each tick
//! and publishes what it returns.

use super::control::{Health, GAVE_UP};
use msg_bridge::msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};

/// The level a controller state reports: stops for a fault are errors (the robot cannot do its job until
/// the input comes back), a path given up at a limit is a warning, everything else is OK.
pub fn level_of(health: &Health<'_>) -> u8 {
    if health.fault {
        DiagnosticStatus::ERROR
    } else if health.state == GAVE_UP {
        DiagnosticStatus::WARN
    } else {
        DiagnosticStatus::OK
    }
}

/// Decides when to report and builds the report.
#[derive(Debug)]
pub struct Diagnostics {
    name: String,
    hardware_id: String,
    period: f64,
    /// Monotonic time of the last periodic report (the rate window starts there).
    window_start: Option<f64>,
    ticks_at_window: u64,
    missed_at_window: u64,
    /// Measured over the last full window: (control rate in Hz, ticks missed in it).
    last_window: Option<(f64, u64)>,
    /// `(level, state)` of the last report.
    reported: Option<(u8, String)>,
    /// `collision_guard` is on: the report says whether it is cutting the command.
    guard: bool,
    /// `motion_shield` is on: the report says whether it replaced the action, and how many moving
    /// obstacles the tracker sees.
    shield: bool,
}

/// The control loop's counters, read at each report.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoopCounters {
    /// Control ticks run so far.
    pub ticks: u64,
    /// Control periods skipped so far because the thread woke late.
    pub ticks_missed: u64,
    /// Times the DDS participant was rebuilt after RustDDS's threads ended (see `node::dds_watch`).
    pub dds_rebuilds: u64,
}

impl Diagnostics {
    /// A reporter for the node `node_name` (its name without namespace, for the status name) running as
    /// `fully_qualified` (the hardware id), every `period` seconds.
    pub fn new(node_name: &str, fully_qualified: &str, period: f64) -> Self {
        Self {
            name: format!("{node_name}: local planner"),
            hardware_id: fully_qualified.to_string(),
            period,
            window_start: None,
            ticks_at_window: 0,
            missed_at_window: 0,
            last_window: None,
            reported: None,
            guard: false,
            shield: false,
        }
    }

    /// Report the collision guard's state (`collision_guard`: `limiting`, `clear`; `off` unless set here).
    pub fn with_collision_guard(mut self, on: bool) -> Self {
        self.guard = on;
        self
    }

    /// Report the motion shield's state (`motion_shield`: `active`, `clear`; `off` unless set here) and
    /// `moving_obstacles`.
    pub fn with_motion_shield(mut self, on: bool) -> Self {
        self.shield = on;
        self
    }

    /// After a control tick: the report to publish, if `period` has passed since the last periodic one
    /// (`mono` is a monotonic clock in seconds) or the level or state changed. `stamp` is the ROS time.
    pub fn after_tick(
        &mut self,
        health: &Health<'_>,
        counters: LoopCounters,
        mono: f64,
        stamp: Time,
    ) -> Option<DiagnosticArray> {
        let periodic = match self.window_start {
            None => true,
            Some(t0) => mono - t0 >= self.period,
        };
        if periodic {
            if let Some(t0) = self.window_start {
                let dt = mono - t0;
                let ticks = counters.ticks - self.ticks_at_window;
                self.last_window = Some((ticks as f64 / dt, counters.ticks_missed - self.missed_at_window));
            }
            self.window_start = Some(mono);
            self.ticks_at_window = counters.ticks;
            self.missed_at_window = counters.ticks_missed;
        }
        let late = self.last_window.is_some_and(|(_, missed)| missed > 0);
        let level = level_of(health).max(if late { DiagnosticStatus::WARN } else { DiagnosticStatus::OK });
        let changed = self.reported.as_ref().is_none_or(|(l, s)| *l != level || s != health.state);
        if !periodic && !changed {
            return None;
        }
        self.reported = Some((level, health.state.to_string()));
        Some(self.report(health, counters, level, stamp))
    }

    /// The report for a node that is going away: level OK, state `shutdown`, so a monitor does not keep
    /// showing the last state until it goes stale.
    pub fn shutdown(&self, counters: LoopCounters, stamp: Time) -> DiagnosticArray {
        let health = Health {
            mode: "idle",
            state: "shutdown",
            message: "shutting down: published a final zero twist",
            fault: false,
            drive: None,
        };
        self.report(&health, counters, DiagnosticStatus::OK, stamp)
    }

    fn report(&self, h: &Health<'_>, counters: LoopCounters, level: u8, stamp: Time) -> DiagnosticArray {
        let mut message = if h.message.is_empty() { h.state.to_string() } else { h.message.to_string() };
        let kv = |key: &str, value: String| KeyValue { key: key.to_string(), value };
        let mut values = vec![kv("mode", h.mode.to_string()), kv("state", h.state.to_string())];
        if let Some(d) = h.drive {
            values.push(kv("speed", format!("{:.3}", d.speed)));
            values.push(kv("distance_to_goal", format!("{:.3}", d.distance_to_goal)));
            values.push(kv("min_clearance", format!("{:.3}", d.min_clearance)));
        }
        // Limiting is a state of the last driving tick; a stopped robot has nothing to cut.
        let guard = match (self.guard, h.drive) {
            (false, _) => "off",
            (true, Some(d)) if d.guard_limited => "limiting",
            (true, _) => "clear",
        };
        values.push(kv("collision_guard", guard.to_string()));
        let shield = match (self.shield, h.drive) {
            (false, _) => "off",
            (true, Some(d)) if d.shielded => "active",
            (true, _) => "clear",
        };
        values.push(kv("motion_shield", shield.to_string()));
        if let (true, Some(d)) = (self.shield, h.drive) {
            values.push(kv("moving_obstacles", d.moving_obstacles.to_string()));
        }
        if let Some((hz, missed)) = self.last_window {
            values.push(kv("control_rate_hz", format!("{hz:.2}")));
            values.push(kv("ticks_missed_last_period", missed.to_string()));
            if missed > 0 {
                message
                    .push_str(&format!("; control loop late: {missed} tick(s) missed in the last {} s", self.period));
            }
        }
        values.push(kv("ticks", counters.ticks.to_string()));
        values.push(kv("ticks_missed", counters.ticks_missed.to_string()));
        values.push(kv("dds_rebuilds", counters.dds_rebuilds.to_string()));
        DiagnosticArray {
            header: Header::new(stamp, ""),
            status: vec![DiagnosticStatus {
                level,
                name: self.name.clone(),
                message,
                hardware_id: self.hardware_id.clone(),
                values,
            }],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::control::DriveSummary;

    fn health<'a>(state: &'a str, message: &'a str, drive: bool) -> Health<'a> {
        Health {
            mode: "topic",
            state,
            message,
            fault: false,
            drive: drive.then_some(DriveSummary {
                speed: 0.3,
                distance_to_goal: 1.25,
                min_clearance: 0.5,
                guard_limited: false,
                shielded: false,
                moving_obstacles: 0,
            }),
        }
    }

    /// A stop for a fault, as the controller reports it.
    fn fault<'a>(state: &'a str, message: &'a str) -> Health<'a> {
        Health { fault: true, ..health(state, message, false) }
    }

    fn counters(ticks: u64, missed: u64) -> LoopCounters {
        LoopCounters { ticks, ticks_missed: missed, dds_rebuilds: 0 }
    }

    #[test]
    fn reports_at_once_on_a_change_and_otherwise_once_a_period() {
        let mut d = Diagnostics::new("planner", "/ns/planner", 1.0);
        let driving = health("driving", "driving", true);
        let first = d.after_tick(&driving, counters(1, 0), 0.0, Time::default()).expect("first tick reports");
        let s = &first.status[0];
        assert_eq!((s.level, s.name.as_str(), s.hardware_id.as_str()), (0, "planner: local planner", "/ns/planner"));
        assert_eq!(
            (s.value("mode"), s.value("state"), s.value("speed")),
            (Some("topic"), Some("driving"), Some("0.300"))
        );
        // The same state within the period: nothing; a stop: at once, as an error with the stop's line.
        assert!(d.after_tick(&driving, counters(5, 0), 0.5, Time::default()).is_none());
        let stop = fault("stale_scan", "stopped: last scan is 0.25 s old: is the LiDAR driver running?");
        let r = d.after_tick(&stop, counters(6, 0), 0.6, Time::default()).expect("a change reports");
        assert_eq!(r.status[0].level, DiagnosticStatus::ERROR);
        assert!(r.status[0].message.contains("LiDAR"), "{r:?}");
        assert_eq!(r.status[0].value("speed"), None, "no command while stopped");
        assert!(d.after_tick(&stop, counters(9, 0), 0.9, Time::default()).is_none());
        // The period ends: a report with the rate measured over it.
        let r = d.after_tick(&stop, counters(11, 0), 1.0, Time::default()).expect("periodic report");
        assert_eq!(r.status[0].value("control_rate_hz"), Some("10.00"));
        assert_eq!(r.status[0].value("ticks"), Some("11"));
    }

    #[test]
    fn missed_ticks_raise_a_warning_for_the_next_period() {
        let mut d = Diagnostics::new("planner", "/planner", 1.0);
        let driving = health("driving", "driving", true);
        d.after_tick(&driving, counters(0, 0), 0.0, Time::default());
        let r = d.after_tick(&driving, counters(7, 3), 1.0, Time::default()).unwrap();
        assert_eq!(r.status[0].level, DiagnosticStatus::WARN);
        assert!(r.status[0].message.contains("3 tick(s) missed"), "{r:?}");
        // A period on time clears it, and the level change is reported.
        let r = d.after_tick(&driving, counters(17, 3), 2.0, Time::default()).unwrap();
        assert_eq!(r.status[0].level, DiagnosticStatus::OK);
        // A fault outranks the warning.
        d.after_tick(&driving, counters(24, 6), 3.0, Time::default());
        let r = d.after_tick(&fault("tf_error", "stopped: TF: no base_link"), counters(25, 6), 3.1, Time::default());
        assert_eq!(r.unwrap().status[0].level, DiagnosticStatus::ERROR);
    }

    #[test]
    fn levels_follow_what_the_robot_can_do() {
        for s in ["idle", "driving", "escaping", "starting"] {
            assert_eq!(level_of(&health(s, "", false)), DiagnosticStatus::OK, "{s}");
        }
        use crate::node::planner_api::StopReason as R;
        // A stop's level as the controller reports it: its label as the state, whether it is a fault.
        let level = |r: &R| level_of(&Health { fault: r.is_fault(), ..health(r.label(), "", false) });
        let faults = [
            R::StaleScan(1.0),
            R::StaleOdom(1.0),
            R::Tf("no base_link".into()),
            R::InvalidPlan("empty".into()),
            R::InvalidInput("NaN".into()),
        ];
        for r in faults {
            assert_eq!(level(&r), DiagnosticStatus::ERROR, "{r:?}");
        }
        for r in [R::NoPlan, R::GoalReached] {
            assert_eq!(level(&r), DiagnosticStatus::OK, "{r:?}");
        }
        assert_eq!(level_of(&health(GAVE_UP, "", false)), DiagnosticStatus::WARN);
        let r = Diagnostics::new("p", "/p", 1.0).shutdown(counters(3, 0), Time::default());
        assert_eq!((r.status[0].level, r.status[0].value("state")), (DiagnosticStatus::OK, Some("shutdown")));
    }

    #[test]
    fn the_collision_guard_state_is_reported() {
        let driving = health("driving", "driving", true);
        let value = |d: &mut Diagnostics, h: &Health<'_>, mono: f64| {
            let r = d.after_tick(h, counters(1, 0), mono, Time::default()).expect("periodic report");
            r.status[0].value("collision_guard").map(str::to_owned)
        };
        assert_eq!(value(&mut Diagnostics::new("p", "/p", 1.0), &driving, 0.0).as_deref(), Some("off"));
        let mut d = Diagnostics::new("p", "/p", 1.0).with_collision_guard(true);
        assert_eq!(value(&mut d, &driving, 0.0).as_deref(), Some("clear"));
        let cut = DriveSummary { guard_limited: true, ..driving.drive.unwrap() };
        assert_eq!(value(&mut d, &Health { drive: Some(cut), ..driving }, 1.0).as_deref(), Some("limiting"));
        assert_eq!(value(&mut d, &health("idle", "", false), 2.0).as_deref(), Some("clear"));
    }

    #[test]
    fn the_motion_shield_state_and_the_moving_obstacles_are_reported() {
        let driving = health("driving", "driving", true);
        let report = |d: &mut Diagnostics, h: &Health<'_>, mono: f64| {
            d.after_tick(h, counters(1, 0), mono, Time::default()).expect("periodic report").status[0].clone()
        };
        let off = report(&mut Diagnostics::new("p", "/p", 1.0), &driving, 0.0);
        assert_eq!((off.value("motion_shield"), off.value("moving_obstacles")), (Some("off"), None));
        let mut d = Diagnostics::new("p", "/p", 1.0).with_motion_shield(true);
        let r = report(&mut d, &driving, 0.0);
        assert_eq!((r.value("motion_shield"), r.value("moving_obstacles")), (Some("clear"), Some("0")));
        let dodging = DriveSummary { shielded: true, moving_obstacles: 2, ..driving.drive.unwrap() };
        let r = report(&mut d, &Health { drive: Some(dodging), ..driving }, 1.0);
        assert_eq!((r.value("motion_shield"), r.value("moving_obstacles")), (Some("active"), Some("2")));
    }
}
