//! Robot velocity in `base_link` from `nav_msgs/Odometry`.
//!
//! The observation's velocity block is the robot's planar velocity in its own frame. `Odometry.twist` is
//! expressed in `child_frame_id`, which is usually `base_link` — but not always (`base_footprint`, or an
//! IMU/odometry frame mounted off-centre). Silently using a twist from another frame would feed the policy
//! a rotated or offset velocity, so a mismatch is either transformed (rigid-body velocity transport) or an
//! error.

use crate::msgs::{Odometry, Time};
use crate::tf::{TfBuffer, TfError};
use nalgebra::{Isometry3, Vector3};

/// Why no velocity could be produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OdomError {
    /// The twist frame differs from the base frame and no transform was given.
    #[error(
        "odometry twist is in '{child}', not in '{base}'; give the transform {base} <- {child} (or set the \
         node's base_frame to '{child}')"
    )]
    FrameMismatch {
        /// `child_frame_id` of the odometry.
        child: String,
        /// The robot's base frame.
        base: String,
    },
    /// The twist contains NaN or infinity.
    #[error("odometry twist is not finite; the odometry source is faulty")]
    NonFinite,
    /// The transform lookup failed.
    #[error("cannot relate the odometry twist frame to the base frame: {0}")]
    Tf(#[from] TfError),
}

/// Planar velocity `[v_x, v_y]` of the `base_frame` origin, in `base_frame` axes.
///
/// `t_base_child` is the pose of `odom.child_frame_id` in `base_frame`; it is only needed (and only used)
/// when the frames differ. With `ω` the angular velocity and `t` the child origin in base, the base origin
/// moves at `R·v_child + (R·ω) × (−t)`.
pub fn velocity_in_base(
    odom: &Odometry,
    base_frame: &str,
    t_base_child: Option<&Isometry3<f64>>,
) -> Result<[f64; 2], OdomError> {
    let tw = &odom.twist.twist;
    let v = Vector3::new(tw.linear.x, tw.linear.y, tw.linear.z);
    let w = Vector3::new(tw.angular.x, tw.angular.y, tw.angular.z);
    if !(v.iter().chain(w.iter()).all(|c| c.is_finite())) {
        return Err(OdomError::NonFinite);
    }
    let child = odom.child_frame_id.trim_start_matches('/');
    let base = base_frame.trim_start_matches('/');
    if child == base {
        return Ok([v.x, v.y]);
    }
    let Some(t) = t_base_child else {
        return Err(OdomError::FrameMismatch { child: child.to_owned(), base: base.to_owned() });
    };
    let w_b = t.rotation * w;
    let v_b = t.rotation * v + w_b.cross(&(-t.translation.vector));
    Ok([v_b.x, v_b.y])
}

/// [`velocity_in_base`] with the transform looked up in `tf` when the frames differ (static links such as
/// `base_link <- base_footprint` never go stale).
pub fn velocity_in_base_tf(
    odom: &Odometry,
    base_frame: &str,
    tf: &TfBuffer,
    now: Time,
    max_age_s: f64,
) -> Result<[f64; 2], OdomError> {
    if odom.child_frame_id.trim_start_matches('/') == base_frame.trim_start_matches('/') {
        return velocity_in_base(odom, base_frame, None);
    }
    let t = tf.lookup(base_frame, &odom.child_frame_id, now, max_age_s)?;
    velocity_in_base(odom, base_frame, Some(&t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Quaternion, Transform, TransformStamped, Vector3 as V3};
    use nalgebra::{Translation3, UnitQuaternion};

    fn odom(child: &str, vx: f64, vy: f64, wz: f64) -> Odometry {
        let mut o = Odometry { child_frame_id: child.into(), ..Default::default() };
        o.twist.twist.linear = V3 { x: vx, y: vy, z: 0.0 };
        o.twist.twist.angular = V3 { x: 0.0, y: 0.0, z: wz };
        o
    }

    #[test]
    fn same_frame_passes_through() {
        assert_eq!(velocity_in_base(&odom("base_link", 0.3, -0.1, 0.5), "base_link", None), Ok([0.3, -0.1]));
    }

    #[test]
    fn mismatch_without_transform_is_an_error() {
        let e = velocity_in_base(&odom("base_footprint", 0.3, 0.0, 0.0), "base_link", None).unwrap_err();
        assert!(matches!(e, OdomError::FrameMismatch { .. }));
        assert!(e.to_string().contains("base_footprint"));
        let e = velocity_in_base(&odom("base_link", f64::NAN, 0.0, 0.0), "base_link", None).unwrap_err();
        assert_eq!(e, OdomError::NonFinite);
    }

    #[test]
    fn rotated_and_offset_child_frame() {
        // Child rotated +90° in base: child +x is base +y.
        let rot = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let v = velocity_in_base(&odom("imu", 1.0, 0.0, 0.0), "base_link", Some(&rot)).unwrap();
        assert!((v[0]).abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12);
        // Child 0.5 m ahead of base, robot spinning at 1 rad/s in place: the child point moves at +0.5 in y;
        // the base origin itself is still.
        let ahead = Isometry3::translation(0.5, 0.0, 0.0);
        let v = velocity_in_base(&odom("front", 0.0, 0.5, 1.0), "base_link", Some(&ahead)).unwrap();
        assert!(v[0].abs() < 1e-12 && v[1].abs() < 1e-12, "{v:?}");
    }

    #[test]
    fn looks_up_the_transform_in_tf() {
        let mut tf = TfBuffer::new();
        let t = TransformStamped {
            header: Header::new(Time::default(), "base_link"),
            child_frame_id: "base_footprint".into(),
            transform: Transform { translation: V3::default(), rotation: Quaternion::from_yaw(std::f64::consts::PI) },
        };
        tf.set_transform(&t, true).unwrap();
        let v = velocity_in_base_tf(&odom("base_footprint", 0.2, 0.1, 0.0), "base_link", &tf, Time::default(), 0.1)
            .unwrap();
        assert!((v[0] + 0.2).abs() < 1e-12 && (v[1] + 0.1).abs() < 1e-12);
        let e = velocity_in_base_tf(&odom("wheel", 0.2, 0.1, 0.0), "base_link", &tf, Time::default(), 0.1);
        assert!(matches!(e, Err(OdomError::Tf(TfError::UnknownFrame(_)))));
    }
}
