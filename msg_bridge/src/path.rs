//! Local goal from the global plan.
//!
//! The policy was trained to reach a goal a short distance away, given relative to the robot. On the robot
//! the goal is a moving carrot on Nav2's global path: transform the path into `base_link`, find the point of
//! the path closest to the robot (projected onto the segments, not just the nearest vertex, so a sparse
//! path does not make the carrot jump), and walk `lookahead_distance` along the path from there. When the
//! remaining path is shorter than the lookahead the carrot is the path's final pose, and the goal is
//! reached once the robot is within `xy_goal_tolerance` of that pose.
//!
//! An empty or zero-length path is an error, never a `(0, 0)` goal: a zero goal would tell the policy it
//! has already arrived, which silently stops the robot in the wrong place.

use crate::msgs::{Path, PoseStamped, Time};
use crate::tf::{TfBuffer, TfError};
use nalgebra::{Isometry3, Point3};

/// Lookahead and goal tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalGoalConfig {
    /// Distance walked along the path from the closest point, m (default 0.8).
    pub lookahead_distance: f64,
    /// Distance to the final pose under which the goal counts as reached, m (default 0.1).
    pub xy_goal_tolerance: f64,
}

impl Default for LocalGoalConfig {
    fn default() -> Self {
        Self { lookahead_distance: 0.8, xy_goal_tolerance: 0.1 }
    }
}

/// The carrot and progress along the path, all in `base_link`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalGoal {
    /// Goal relative to the robot `[x, y]`, m — the observation's `goal_rel`.
    pub goal: [f64; 2],
    /// The path's final position relative to the robot.
    pub final_position: [f64; 2],
    /// Path length from the closest point to the end, m (for `FollowPath` feedback).
    pub remaining_length: f64,
    /// Distance from the robot to the closest point of the path, m (cross-track error).
    pub cross_track: f64,
    /// Whether the robot is within `xy_goal_tolerance` of the final position.
    pub goal_reached: bool,
}

/// Why no local goal could be produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// The path has no poses.
    #[error("the global path is empty; the planner produced no plan, so there is nothing to follow")]
    Empty,
    /// The path's poses do not span any distance.
    #[error("the global path has zero length (all {0} poses coincide); send a path with at least two distinct poses")]
    Degenerate(usize),
    /// A pose contains NaN or infinity.
    #[error("pose {0} of the global path is not finite")]
    NonFinite(usize),
    /// The path's header has no frame.
    #[error("the global path has an empty header.frame_id; the planner must say which frame the poses are in")]
    NoFrame,
    /// Bad configuration.
    #[error("invalid local-goal configuration: {0}")]
    Config(&'static str),
    /// The path frame could not be related to `base_link`.
    #[error("cannot transform the global path into the robot frame: {0}")]
    Tf(#[from] TfError),
}

/// Transform `path` into the robot frame with `t_base_path` (`T_base_pathframe`), writing the planar points
/// into `out` (cleared first; reuse it between calls to avoid allocating).
pub fn path_in_base(path: &Path, t_base_path: &Isometry3<f64>, out: &mut Vec<[f64; 2]>) -> Result<(), PathError> {
    out.clear();
    for (i, p) in path.poses.iter().enumerate() {
        let q = p.pose.position;
        if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite()) {
            return Err(PathError::NonFinite(i));
        }
        let b = t_base_path * Point3::new(q.x, q.y, q.z);
        out.push([b.x, b.y]);
    }
    Ok(())
}

/// A goal pose (`goal_pose`, RViz's "2D Goal Pose") as the path the planner follows: the one-pose path that
/// [`local_goal`] reads as the straight line from the robot.
pub fn goal_as_path(goal: PoseStamped) -> Path {
    Path { header: goal.header.clone(), poses: vec![goal] }
}

/// The carrot on the straight line from the robot (at the origin) to `point`: `lookahead_distance` along it,
/// or `point` itself when that is nearer.
pub fn carrot_toward(point: [f64; 2], lookahead_distance: f64) -> [f64; 2] {
    let d = point[0].hypot(point[1]);
    let f = if d > lookahead_distance { lookahead_distance / d } else { 1.0 };
    [point[0] * f, point[1] * f]
}

/// Local goal for a path already in the robot frame (robot at the origin).
pub fn local_goal(points: &[[f64; 2]], cfg: &LocalGoalConfig) -> Result<LocalGoal, PathError> {
    if !(cfg.lookahead_distance.is_finite() && cfg.lookahead_distance >= 0.0) {
        return Err(PathError::Config("lookahead_distance must be finite and non-negative"));
    }
    if !(cfg.xy_goal_tolerance.is_finite() && cfg.xy_goal_tolerance >= 0.0) {
        return Err(PathError::Config("xy_goal_tolerance must be finite and non-negative"));
    }
    if points.is_empty() {
        return Err(PathError::Empty);
    }
    if let Some(i) = points.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return Err(PathError::NonFinite(i));
    }
    let last = points[points.len() - 1];
    if points.len() == 1 {
        // One pose means "go there" (a `goal_pose`, or a planner's path when start and goal coincide): the
        // straight line from the robot, with the carrot `lookahead_distance` along it as on any path.
        let d = last[0].hypot(last[1]);
        return Ok(LocalGoal {
            goal: carrot_toward(last, cfg.lookahead_distance),
            final_position: last,
            remaining_length: d,
            cross_track: 0.0,
            goal_reached: d <= cfg.xy_goal_tolerance,
        });
    }

    // Closest point over all segments; ties go to the earliest segment (the start of the path).
    let mut best: Option<(usize, [f64; 2], f64)> = None; // (segment, point, distance)
    for k in 0..points.len() - 1 {
        let (a, b) = (points[k], points[k + 1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        if len2 == 0.0 {
            continue;
        }
        let t = (-(a[0] * d[0] + a[1] * d[1]) / len2).clamp(0.0, 1.0);
        let q = [a[0] + t * d[0], a[1] + t * d[1]];
        let dist = q[0].hypot(q[1]);
        if best.is_none_or(|(_, _, bd)| dist < bd) {
            best = Some((k, q, dist));
        }
    }
    let Some((k0, q0, cross)) = best else {
        return Err(PathError::Degenerate(points.len()));
    };

    // Walk the lookahead forward from the closest point, summing the remaining length on the way.
    let mut goal = None;
    let mut to_walk = cfg.lookahead_distance;
    let mut remaining = 0.0;
    let mut from = q0;
    for b in &points[k0 + 1..] {
        let d = [b[0] - from[0], b[1] - from[1]];
        let avail = d[0].hypot(d[1]);
        remaining += avail;
        if goal.is_none() {
            if avail > 0.0 && to_walk <= avail {
                let f = to_walk / avail;
                goal = Some([from[0] + f * d[0], from[1] + f * d[1]]);
            } else {
                to_walk -= avail;
            }
        }
        from = *b;
    }
    let goal = goal.unwrap_or(last);
    let dist_final = last[0].hypot(last[1]);
    Ok(LocalGoal {
        goal,
        final_position: last,
        remaining_length: remaining,
        cross_track: cross,
        goal_reached: dist_final <= cfg.xy_goal_tolerance,
    })
}

/// Local goal for a `nav_msgs/Path` in any frame: looks up `base_frame ← path.header.frame_id` at `now`
/// (latest transforms, each dynamic link at most `max_age_s` old), transforms the path and calls
/// [`local_goal`]. `scratch` holds the transformed points between calls.
pub fn local_goal_from_path(
    path: &Path,
    tf: &TfBuffer,
    base_frame: &str,
    now: Time,
    max_age_s: f64,
    cfg: &LocalGoalConfig,
    scratch: &mut Vec<[f64; 2]>,
) -> Result<LocalGoal, PathError> {
    if path.poses.is_empty() {
        return Err(PathError::Empty);
    }
    if path.header.frame_id.is_empty() {
        return Err(PathError::NoFrame);
    }
    let t = tf.lookup(base_frame, &path.header.frame_id, now, max_age_s)?;
    path_in_base(path, &t, scratch)?;
    local_goal(scratch, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) {
        assert!((a[0] - b[0]).abs() < tol && (a[1] - b[1]).abs() < tol, "{a:?} vs {b:?}");
    }

    fn line(from: [f64; 2], to: [f64; 2], n: usize) -> Vec<[f64; 2]> {
        (0..=n)
            .map(|i| {
                let f = i as f64 / n as f64;
                [from[0] + f * (to[0] - from[0]), from[1] + f * (to[1] - from[1])]
            })
            .collect()
    }

    #[test]
    fn straight_path_with_lateral_offset() {
        let cfg = LocalGoalConfig::default();
        let g = local_goal(&line([-1.0, -0.3], [5.0, -0.3], 120), &cfg).unwrap();
        close(g.goal, [0.8, -0.3], 1e-9);
        assert!((g.cross_track - 0.3).abs() < 1e-9);
        assert!((g.remaining_length - 5.0).abs() < 1e-9);
        assert!(!g.goal_reached);
        // Two-pose (sparse) path: the projection, not the nearest vertex, anchors the carrot.
        let g = local_goal(&[[-1.0, 0.0], [5.0, 0.0]], &cfg).unwrap();
        close(g.goal, [0.8, 0.0], 1e-9);
    }

    #[test]
    fn curved_path_follows_the_arc() {
        // Quarter circle of radius 1 from the robot turning left: arc length 0.8 → angle 0.8 rad.
        let pts: Vec<[f64; 2]> = (0..=1000)
            .map(|i| {
                let s = i as f64 * (std::f64::consts::FRAC_PI_2 / 1000.0);
                [s.sin(), 1.0 - s.cos()]
            })
            .collect();
        let g = local_goal(&pts, &LocalGoalConfig::default()).unwrap();
        close(g.goal, [0.8f64.sin(), 1.0 - 0.8f64.cos()], 1e-5);
        assert!((g.remaining_length - std::f64::consts::FRAC_PI_2).abs() < 1e-5);
    }

    #[test]
    fn backwards_path_puts_goal_behind() {
        let cfg = LocalGoalConfig::default();
        let g = local_goal(&line([0.0, 0.0], [-3.0, 0.0], 60), &cfg).unwrap();
        close(g.goal, [-0.8, 0.0], 1e-9);
        // Short path ending behind the robot: the final pose, not reached yet.
        let g = local_goal(&line([0.1, 0.0], [-0.3, 0.0], 8), &cfg).unwrap();
        close(g.goal, [-0.3, 0.0], 1e-12);
        assert!(!g.goal_reached);
    }

    #[test]
    fn end_closer_than_lookahead_and_goal_reached() {
        let cfg = LocalGoalConfig::default();
        let g = local_goal(&line([-1.0, 0.0], [0.5, 0.0], 30), &cfg).unwrap();
        close(g.goal, [0.5, 0.0], 1e-12);
        assert!(!g.goal_reached);
        let g = local_goal(&line([-1.0, 0.0], [0.06, 0.05], 30), &cfg).unwrap();
        assert!(g.goal_reached);
        // Robot already past the end: goal is the end, behind it.
        let g = local_goal(&line([-2.0, 0.0], [-0.5, 0.0], 30), &cfg).unwrap();
        close(g.goal, [-0.5, 0.0], 1e-12);
        assert_eq!(g.remaining_length, 0.0);
    }

    #[test]
    fn a_single_pose_is_the_straight_line_from_the_robot() {
        let cfg = LocalGoalConfig::default();
        let g = local_goal(&[[3.0, 4.0]], &cfg).unwrap();
        close(g.goal, [0.48, 0.64], 1e-12);
        assert_eq!(g.final_position, [3.0, 4.0]);
        assert_eq!((g.remaining_length, g.cross_track, g.goal_reached), (5.0, 0.0, false));
        // Closer than the look-ahead: the carrot is the pose; within the tolerance: reached.
        let g = local_goal(&[[0.3, 0.0]], &cfg).unwrap();
        assert_eq!(g.goal, [0.3, 0.0]);
        assert!(!g.goal_reached);
        assert!(local_goal(&[[0.05, 0.05]], &cfg).unwrap().goal_reached);
        assert_eq!(local_goal(&[[f64::NAN, 0.0]], &cfg), Err(PathError::NonFinite(0)));
    }

    #[test]
    fn empty_degenerate_and_nan_are_errors() {
        let cfg = LocalGoalConfig::default();
        assert_eq!(local_goal(&[], &cfg), Err(PathError::Empty));
        // One pose is not degenerate: it is the straight line from the robot (below).
        assert_eq!(local_goal(&[[1.0, 1.0]; 4], &cfg), Err(PathError::Degenerate(4)));
        assert_eq!(local_goal(&[[0.0, 0.0], [f64::NAN, 1.0]], &cfg), Err(PathError::NonFinite(1)));
        let bad = LocalGoalConfig { lookahead_distance: -1.0, ..cfg };
        assert!(matches!(local_goal(&[[0.0, 0.0], [1.0, 0.0]], &bad), Err(PathError::Config(_))));
        // Duplicate poses inside a path are skipped, not fatal.
        let g = local_goal(&[[0.0, 0.0], [0.0, 0.0], [2.0, 0.0]], &cfg).unwrap();
        close(g.goal, [0.8, 0.0], 1e-12);
    }
}
