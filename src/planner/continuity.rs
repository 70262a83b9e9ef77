//! Continuity of the inputs over time, which no single message can show to be wrong: an odometry pose that
//! moves faster than any robot the policy drives (an estimator reset, a wheel-odometry glitch, a teleport),
//! and ROS time running backwards (`use_sim_time` with a simulator reset or a looping bag). Found by the
//! fault-injection soak (`dfps-nav sim-robot --faults`, docs/soak.md): without it an odometry jump moved the
//! robot's believed pose and it drove on, and after a backward clock jump every new transform looked older than
//! the ones kept from before the jump, so TF stayed "from the future" and the robot stood still for as long as
//! the jump.

use msg_bridge::msgs::{Odometry, Time};

/// Jumps smaller than this are never flagged, m: odometry noise and a sample that waited a control period.
pub const ODOM_JUMP_SLACK_M: f64 = 0.1;
/// A pose change faster than this many times the policy's `v_max` between two odometry messages is a jump.
pub const ODOM_JUMP_SPEED_FACTOR: f64 = 2.0;

/// The last odometry pose and the jump it showed, if any.
#[derive(Debug, Clone, Default)]
pub struct Continuity {
    /// Position, header stamp and arrival of the last odometry message.
    last: Option<([f64; 2], Time, Time)>,
    /// How far the last odometry message jumped from the one before, m (`None`: consistent).
    jump_m: Option<f64>,
    /// The latest control-step time seen.
    latest_step: Option<Time>,
}

impl Continuity {
    /// Odometry `odom` arrived at `now`. It jumped if its position is further from the previous message's than
    /// `ODOM_JUMP_SLACK_M + ODOM_JUMP_SPEED_FACTOR · v_max · Δt` (Δt the larger of the stamp and the arrival
    /// differences, so unstamped or bursty odometry is judged by when it came). A non-finite position is a
    /// jump too. The next consistent message clears it.
    pub fn on_odom(&mut self, odom: &Odometry, now: Time, v_max: f64) {
        let p = odom.pose.pose.position;
        let stamp = odom.header.stamp;
        if !(p.x.is_finite() && p.y.is_finite()) {
            self.jump_m = Some(f64::INFINITY);
            self.last = None;
            return;
        }
        self.jump_m = self.last.and_then(|(q, s, a)| {
            let dt = stamp.seconds_since(s).abs().max(now.seconds_since(a).abs());
            let d = (p.x - q[0]).hypot(p.y - q[1]);
            (d > ODOM_JUMP_SLACK_M + ODOM_JUMP_SPEED_FACTOR * v_max * dt).then_some(d)
        });
        self.last = Some(([p.x, p.y], stamp, now));
    }

    /// The jump the last odometry message showed, m.
    pub fn odom_jump(&self) -> Option<f64> {
        self.jump_m
    }

    /// Forget the odometry history: a new plan may come with a robot placed elsewhere (a new episode in
    /// simulation, a relocalised robot), and its first odometry must not count as a jump.
    pub fn reset_odom(&mut self) {
        self.last = None;
        self.jump_m = None;
    }

    /// A control step at `now`: whether ROS time went backwards since the latest step.
    pub fn time_went_back(&mut self, now: Time) -> bool {
        let back = self.latest_step.is_some_and(|t| now < t);
        self.latest_step = Some(now);
        back
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odom(x: f64, y: f64, stamp_s: f64) -> Odometry {
        let mut o = Odometry::default();
        o.header.stamp = Time::from_nanos((stamp_s * 1e9) as i64);
        o.pose.pose.position.x = x;
        o.pose.pose.position.y = y;
        o
    }

    fn t(s: f64) -> Time {
        Time::from_nanos((s * 1e9) as i64)
    }

    #[test]
    fn fast_motion_is_fine_a_teleport_is_a_jump_until_a_consistent_sample() {
        let mut c = Continuity::default();
        c.on_odom(&odom(0.0, 0.0, 1.0), t(1.0), 0.5);
        assert_eq!(c.odom_jump(), None, "the first sample has nothing to jump from");
        // 0.05 m in 0.1 s at v_max 0.5: normal driving; 0.19 m in 0.1 s is within the slack.
        c.on_odom(&odom(0.05, 0.0, 1.1), t(1.1), 0.5);
        c.on_odom(&odom(0.24, 0.0, 1.2), t(1.2), 0.5);
        assert_eq!(c.odom_jump(), None);
        c.on_odom(&odom(0.74, 0.0, 1.3), t(1.3), 0.5);
        assert!((c.odom_jump().unwrap() - 0.5).abs() < 1e-9, "0.5 m in 0.1 s is a jump");
        c.on_odom(&odom(0.76, 0.0, 1.4), t(1.4), 0.5);
        assert_eq!(c.odom_jump(), None, "consistent with the jumped pose: cleared");
        // A long gap allows a long way.
        c.on_odom(&odom(1.5, 0.0, 3.4), t(3.4), 0.5);
        assert_eq!(c.odom_jump(), None);
        // Unstamped odometry (stamps all zero) is judged by arrival.
        let mut u = Continuity::default();
        u.on_odom(&odom(0.0, 0.0, 0.0), t(5.0), 0.5);
        u.on_odom(&odom(0.9, 0.0, 0.0), t(6.0), 0.5);
        assert_eq!(u.odom_jump(), None);
        u.on_odom(&odom(2.0, 0.0, 0.0), t(6.1), 0.5);
        assert!(u.odom_jump().is_some());
        u.on_odom(&odom(f64::NAN, 0.0, 0.0), t(6.2), 0.5);
        assert_eq!(u.odom_jump(), Some(f64::INFINITY));
        u.reset_odom();
        u.on_odom(&odom(9.0, 9.0, 0.0), t(6.3), 0.5);
        assert_eq!(u.odom_jump(), None, "after a reset the next sample starts afresh");
    }

    #[test]
    fn time_going_back_is_seen_once() {
        let mut c = Continuity::default();
        assert!(!c.time_went_back(t(10.0)));
        assert!(!c.time_went_back(t(10.0)), "the same time twice (a republished step) is not backwards");
        assert!(!c.time_went_back(t(10.1)));
        assert!(c.time_went_back(t(5.1)));
        assert!(!c.time_went_back(t(5.2)));
    }
}
