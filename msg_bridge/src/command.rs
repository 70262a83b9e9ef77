//! Policy action → velocity command → `geometry_msgs/Twist`.
//!
//! The policy outputs a body-frame acceleration; the robot is commanded the velocity the simulator would
//! have reached, via the contract's [`ObservationContract::integrate_velocity`] so sim and robot share one
//! actuator model. A Nav2 speed limit (`nav2_msgs/SpeedLimit`, e.g. from a keep-out/speed filter) lowers
//! the norm bound below `v_max`; it never raises it. The robot is holonomic and the policy never turns, so
//! `angular.z` is always 0.

use crate::contract::ObservationContract;
use crate::msgs::{self, Header, Twist, TwistStamped, Vector3};

/// A speed limit as Nav2 expresses it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SpeedLimit {
    /// No limit beyond the contract's `v_max`.
    #[default]
    None,
    /// Percentage of `v_max`, in `(0, 100]` (larger values act as 100).
    Percentage(f32),
    /// Absolute limit in m/s (larger than `v_max` acts as `v_max`).
    Absolute(f32),
}

/// Why a command could not be produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The speed limit message is unusable.
    #[error("speed limit {0} is negative or not finite; Nav2 uses 0.0 for 'no limit' — ignoring the message is safer than guessing")]
    BadSpeedLimit(f64),
    /// The policy action contains NaN or infinity.
    #[error("policy action {0:?} is not finite; the model produced garbage — stop the robot and check the model file")]
    NonFiniteAction([f32; 2]),
    /// The previous velocity contains NaN or infinity.
    #[error("previous velocity {0:?} is not finite")]
    NonFiniteVelocity([f32; 2]),
}

impl SpeedLimit {
    /// From a `nav2_msgs/SpeedLimit`: `speed_limit == 0.0` lifts the limit.
    pub fn from_msg(msg: &msgs::SpeedLimit) -> Result<Self, CommandError> {
        let v = msg.speed_limit;
        if !v.is_finite() || v < 0.0 {
            return Err(CommandError::BadSpeedLimit(v));
        }
        Ok(if v == msgs::SpeedLimit::NO_SPEED_LIMIT {
            SpeedLimit::None
        } else if msg.percentage {
            SpeedLimit::Percentage(v as f32)
        } else {
            SpeedLimit::Absolute(v as f32)
        })
    }

    /// The speed bound in m/s given the robot's `v_max`: never above `v_max`, never negative.
    pub fn effective(&self, v_max: f32) -> f32 {
        match *self {
            SpeedLimit::None => v_max,
            SpeedLimit::Percentage(p) => v_max * (p / 100.0).clamp(0.0, 1.0),
            SpeedLimit::Absolute(v) => v.clamp(0.0, v_max),
        }
    }
}

/// Next planar velocity command: `clamp_norm((1 − drag)·v + clip(a)·dt, min(v_max, limit))`. Errors on a non-finite
/// action or previous velocity (the caller should then command zero).
pub fn next_velocity(
    contract: &ObservationContract,
    v_prev: [f32; 2],
    action: [f32; 2],
    limit: SpeedLimit,
) -> Result<[f32; 2], CommandError> {
    if !action.iter().all(|a| a.is_finite()) {
        return Err(CommandError::NonFiniteAction(action));
    }
    if !v_prev.iter().all(|v| v.is_finite()) {
        return Err(CommandError::NonFiniteVelocity(v_prev));
    }
    Ok(contract.integrate_velocity(v_prev, action, limit.effective(contract.v_max)))
}

/// `Twist` for a planar body-frame velocity; z and all angular components are 0.
pub fn twist(v: [f32; 2]) -> Twist {
    Twist { linear: Vector3 { x: v[0] as f64, y: v[1] as f64, z: 0.0 }, angular: Vector3::default() }
}

/// `TwistStamped` for a planar velocity (Nav2 Jazzy's `enable_stamped_cmd_vel`).
pub fn twist_stamped(v: [f32; 2], header: Header) -> TwistStamped {
    TwistStamped { header, twist: twist(v) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::Time;

    #[test]
    fn speed_limit_from_msg() {
        let m = |percentage, speed_limit| msgs::SpeedLimit { header: Header::default(), percentage, speed_limit };
        assert_eq!(SpeedLimit::from_msg(&m(true, 0.0)), Ok(SpeedLimit::None));
        assert_eq!(SpeedLimit::from_msg(&m(false, 0.0)), Ok(SpeedLimit::None));
        assert_eq!(SpeedLimit::from_msg(&m(true, 50.0)), Ok(SpeedLimit::Percentage(50.0)));
        assert_eq!(SpeedLimit::from_msg(&m(false, 0.2)), Ok(SpeedLimit::Absolute(0.2)));
        assert!(SpeedLimit::from_msg(&m(false, -1.0)).is_err());
        assert!(SpeedLimit::from_msg(&m(true, f64::NAN)).is_err());
        assert_eq!(SpeedLimit::Percentage(50.0).effective(0.5), 0.25);
        assert_eq!(SpeedLimit::Percentage(250.0).effective(0.5), 0.5);
        assert_eq!(SpeedLimit::Absolute(0.2).effective(0.5), 0.2);
        assert_eq!(SpeedLimit::Absolute(3.0).effective(0.5), 0.5);
    }

    #[test]
    fn speed_limit_caps_the_command_immediately() {
        let c = ObservationContract::default();
        // Cruising at v_max, a 40 % limit arrives: the very next command respects 0.2 m/s.
        let v = next_velocity(&c, [0.5, 0.0], [1.0, 0.0], SpeedLimit::Percentage(40.0)).unwrap();
        assert!((v[0] - 0.2).abs() < 1e-6 && v[1] == 0.0, "{v:?}");
        let v = next_velocity(&c, [0.0, 0.3], [0.0, 1.0], SpeedLimit::Absolute(0.1)).unwrap();
        assert!((v[1] - 0.1).abs() < 1e-6);
        // Without a limit, one step from rest adds a·dt.
        let v = next_velocity(&c, [0.0, 0.0], [1.0, -1.0], SpeedLimit::None).unwrap();
        assert!((v[0] - 0.1).abs() < 1e-6 && (v[1] + 0.1).abs() < 1e-6);
    }

    #[test]
    fn non_finite_inputs_are_errors() {
        let c = ObservationContract::default();
        assert!(matches!(
            next_velocity(&c, [0.0; 2], [f32::NAN, 0.0], SpeedLimit::None),
            Err(CommandError::NonFiniteAction(_))
        ));
        assert!(next_velocity(&c, [0.0; 2], [0.0, f32::INFINITY], SpeedLimit::None).is_err());
        assert!(matches!(
            next_velocity(&c, [f32::NAN, 0.0], [0.0; 2], SpeedLimit::None),
            Err(CommandError::NonFiniteVelocity(_))
        ));
    }

    #[test]
    fn twist_is_planar() {
        let t = twist([0.3, -0.2]);
        assert_eq!((t.linear.x as f32, t.linear.y as f32, t.linear.z), (0.3, -0.2, 0.0));
        assert_eq!(t.angular, Vector3::default());
        let s = twist_stamped([0.1, 0.0], Header::new(Time { sec: 3, nanosec: 0 }, "base_link"));
        assert_eq!(s.header.frame_id, "base_link");
        assert_eq!(s.twist.angular.z, 0.0);
    }
}
