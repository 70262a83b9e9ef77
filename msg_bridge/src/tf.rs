//! A small TF buffer: the latest transform of every link from `/tf` and `/tf_static`, and lookups between
//! any two frames of the same tree with an age check.
//!
//! Like tf2, frames form a forest in which every child has exactly one parent; a lookup walks from both
//! frames up to their closest common ancestor and composes only the links on that route, so a stale link
//! elsewhere in the tree does not block it. Unlike tf2 there is no history and no interpolation: the node
//! runs at 10 Hz on the newest data, and what matters is refusing data that is too old (a dead odometry
//! driver must stop the robot, not leave it steering on a frozen pose), so every dynamic link on the route
//! must be at most `max_age` older than `now`. Static links (`/tf_static`) never go stale.
//!
//! Transforms use `nalgebra::Isometry3<f64>`; `lookup(target, source)` returns `T_target_source`, which
//! maps a point expressed in `source` into `target` (tf2's `lookupTransform(target, source)`).

use crate::msgs::{Quaternion, TFMessage, Time, Transform, TransformStamped};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::collections::HashMap;

/// Longest parent chain a lookup follows; deeper trees are unheard of in practice.
const MAX_DEPTH: usize = 64;

/// Why a transform could not be stored or looked up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    /// No transform mentions this frame.
    #[error("frame '{0}' is unknown to the TF buffer; is its publisher (robot_state_publisher, odometry, localisation) running?")]
    UnknownFrame(String),
    /// Both frames are known but belong to different trees.
    #[error("no transform chain connects '{target_frame}' and '{source_frame}': the tree rooted at '{target_root}' and the one rooted at '{source_root}' lack a link between them (is a localisation or static publisher missing?)")]
    MissingLink {
        /// Target frame.
        target_frame: String,
        /// Source frame.
        source_frame: String,
        /// Root of the target's tree.
        target_root: String,
        /// Root of the source's tree.
        source_root: String,
    },
    /// A dynamic link on the route is older than allowed.
    #[error(
        "transform {parent} -> {child} is {age_s:.3} s old at lookup time (limit {max_age_s:.3} s); its publisher \
         may have stopped (a negative age means it is stamped in the future: check clock sync / use_sim_time)"
    )]
    Stale {
        /// Parent frame of the stale link.
        parent: String,
        /// Child frame of the stale link.
        child: String,
        /// How old it was.
        age_s: f64,
        /// The allowed age.
        max_age_s: f64,
    },
    /// The incoming transform is unusable.
    #[error("rejected transform {parent} -> {child}: {reason}")]
    Invalid {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
        /// What is wrong with it.
        reason: &'static str,
    },
}

#[derive(Debug, Clone)]
struct Link {
    parent: String,
    t_parent_child: Isometry3<f64>,
    stamp: Time,
    is_static: bool,
}

/// Latest transforms, keyed by child frame.
#[derive(Debug, Clone, Default)]
pub struct TfBuffer {
    links: HashMap<String, Link>,
}

/// tf2 frame ids may carry a leading '/' from ROS 1 habits; tf2 strips it, so do we.
fn norm(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

/// Convert a message transform to an isometry. The quaternion is normalised (publishers round); a zero or
/// non-finite one is rejected rather than guessed.
pub fn isometry_from_msg(t: &Transform) -> Option<Isometry3<f64>> {
    let v = t.translation;
    let Quaternion { x, y, z, w } = t.rotation;
    let all = [v.x, v.y, v.z, x, y, z, w];
    if !all.iter().all(|c| c.is_finite()) {
        return None;
    }
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let n = q.norm();
    if n < 1e-6 {
        return None;
    }
    Some(Isometry3::from_parts(Translation3::new(v.x, v.y, v.z), UnitQuaternion::new_unchecked(q / n)))
}

/// Convert an isometry back to a message transform.
pub fn isometry_to_msg(iso: &Isometry3<f64>) -> Transform {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Transform {
        translation: crate::msgs::Vector3 { x: t.x, y: t.y, z: t.z },
        rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
    }
}

/// The planar part of a transform: `(x, y, yaw)`.
pub fn planar(iso: &Isometry3<f64>) -> (f64, f64, f64) {
    let t = iso.translation.vector;
    let (_, _, yaw) = iso.rotation.euler_angles();
    (t.x, t.y, yaw)
}

impl TfBuffer {
    /// Empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Store one transform. A dynamic transform older than the one already stored for the same link is
    /// ignored (messages can arrive out of order); a link may not re-parent its child into a cycle.
    pub fn set_transform(&mut self, t: &TransformStamped, is_static: bool) -> Result<(), TfError> {
        let parent = norm(&t.header.frame_id);
        let child = norm(&t.child_frame_id);
        let invalid = |reason| TfError::Invalid { parent: parent.to_owned(), child: child.to_owned(), reason };
        if parent.is_empty() || child.is_empty() {
            return Err(invalid("empty frame id"));
        }
        if parent == child {
            return Err(invalid("a frame cannot be its own parent"));
        }
        let iso = isometry_from_msg(&t.transform).ok_or_else(|| invalid("non-finite values or zero quaternion"))?;
        // Would `child` become an ancestor of itself? Walk up from `parent`.
        let mut f = parent;
        for _ in 0..MAX_DEPTH {
            match self.links.get(f) {
                Some(l) if l.parent == child => return Err(invalid("it would close a cycle in the frame tree")),
                Some(l) => f = &l.parent,
                None => break,
            }
        }
        if let Some(old) = self.links.get(child) {
            if !is_static && !old.is_static && old.parent == parent && old.stamp > t.header.stamp {
                return Ok(());
            }
        }
        self.links.insert(
            child.to_owned(),
            Link { parent: parent.to_owned(), t_parent_child: iso, stamp: t.header.stamp, is_static },
        );
        Ok(())
    }

    /// Forget every dynamic link stamped after `t`, keeping static ones: after ROS time jumped back to `t`,
    /// links from before the jump would otherwise outrank every new one (an older stamp is ignored) and look
    /// stamped in the future until the clock caught up. What tf2's buffer does on a backward jump.
    pub fn forget_after(&mut self, t: Time) {
        self.links.retain(|_, l| l.is_static || l.stamp <= t);
    }

    /// Store every transform of a `/tf` (`is_static = false`) or `/tf_static` (`true`) message. All valid
    /// transforms are stored; the first error (if any) is returned afterwards.
    pub fn add_message(&mut self, msg: &TFMessage, is_static: bool) -> Result<(), TfError> {
        let mut first_err = None;
        for t in &msg.transforms {
            if let Err(e) = self.set_transform(t, is_static) {
                first_err.get_or_insert(e);
            }
        }
        first_err.map_or(Ok(()), Err)
    }

    /// Whether any transform mentions `frame`.
    pub fn knows(&self, frame: &str) -> bool {
        let f = norm(frame);
        self.links.contains_key(f) || self.links.values().any(|l| l.parent == f)
    }

    /// Ancestors of `frame` including itself: `[frame, parent, grandparent, …, root]`.
    fn chain<'a>(&'a self, frame: &'a str) -> Vec<&'a str> {
        let mut out = vec![frame];
        let mut f = frame;
        while let Some(l) = self.links.get(f) {
            if out.len() > MAX_DEPTH {
                break;
            }
            f = &l.parent;
            out.push(f);
        }
        out
    }

    /// `T_ancestor_frame` by composing the links from `frame` up to `chain[upto]`, checking their age.
    fn compose_up(&self, chain: &[&str], upto: usize, now: Time, max_age_s: f64) -> Result<Isometry3<f64>, TfError> {
        let mut t = Isometry3::identity();
        for &child in &chain[..upto] {
            let l = &self.links[child];
            if !l.is_static {
                let age = now.seconds_since(l.stamp);
                // A stamp far in the future is as untrustworthy as an old one: it usually means a clock
                // mismatch (sim time vs wall time), which would otherwise make every link look fresh forever.
                if age > max_age_s || age < -max_age_s {
                    return Err(TfError::Stale {
                        parent: l.parent.clone(),
                        child: child.to_owned(),
                        age_s: age,
                        max_age_s,
                    });
                }
            }
            t = l.t_parent_child * t;
        }
        Ok(t)
    }

    /// `T_target_source` from the latest transforms, requiring every dynamic link on the route to be stamped
    /// within `max_age_s` seconds of `now` (before or after it).
    pub fn lookup(&self, target: &str, source: &str, now: Time, max_age_s: f64) -> Result<Isometry3<f64>, TfError> {
        let (target, source) = (norm(target), norm(source));
        for f in [target, source] {
            if !self.knows(f) {
                return Err(TfError::UnknownFrame(f.to_owned()));
            }
        }
        if target == source {
            return Ok(Isometry3::identity());
        }
        let ct = self.chain(target);
        let cs = self.chain(source);
        let Some((is, it)) = cs.iter().enumerate().find_map(|(i, f)| ct.iter().position(|g| g == f).map(|j| (i, j)))
        else {
            return Err(TfError::MissingLink {
                target_frame: target.to_owned(),
                source_frame: source.to_owned(),
                target_root: ct.last().copied().unwrap_or(target).to_owned(),
                source_root: cs.last().copied().unwrap_or(source).to_owned(),
            });
        };
        let t_anc_source = self.compose_up(&cs, is, now, max_age_s)?;
        let t_anc_target = self.compose_up(&ct, it, now, max_age_s)?;
        Ok(t_anc_target.inverse() * t_anc_source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Vector3};
    use std::f64::consts::{FRAC_PI_2, PI};

    fn ts(parent: &str, child: &str, x: f64, y: f64, yaw: f64, sec: i32) -> TransformStamped {
        TransformStamped {
            header: Header::new(Time { sec, nanosec: 0 }, parent),
            child_frame_id: child.into(),
            transform: Transform { translation: Vector3 { x, y, z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
        }
    }

    fn close(iso: &Isometry3<f64>, x: f64, y: f64, yaw: f64) {
        let (px, py, pyaw) = planar(iso);
        let dyaw = (pyaw - yaw + PI).rem_euclid(2.0 * PI) - PI;
        assert!(
            (px - x).abs() < 1e-9 && (py - y).abs() < 1e-9 && dyaw.abs() < 1e-9,
            "got ({px}, {py}, {pyaw}) want ({x}, {y}, {yaw})"
        );
    }

    fn now(sec: i32) -> Time {
        Time { sec, nanosec: 0 }
    }

    /// map→odom (1, 0, 90°), odom→base_link (2, 0, 0), base_link→laser (0.1, 0, 180°) static.
    fn tree() -> TfBuffer {
        let mut b = TfBuffer::new();
        b.set_transform(&ts("map", "odom", 1.0, 0.0, FRAC_PI_2, 10), false).unwrap();
        b.set_transform(&ts("odom", "base_link", 2.0, 0.0, 0.0, 10), false).unwrap();
        b.set_transform(&ts("base_link", "laser", 0.1, 0.0, PI, 0), true).unwrap();
        b
    }

    #[test]
    fn chain_composition_matches_hand_computation() {
        let b = tree();
        // base_link in map: rotate (2,0) by 90° → (0,2), plus (1,0) → (1,2), yaw 90°.
        close(&b.lookup("map", "base_link", now(10), 0.5).unwrap(), 1.0, 2.0, FRAC_PI_2);
        // laser in map: (0.1,0) in base → rotated 90° → (0,0.1) → (1, 2.1), yaw 270° = −90°.
        close(&b.lookup("map", "laser", now(10), 0.5).unwrap(), 1.0, 2.1, -FRAC_PI_2);
        // Inverse direction: map origin seen from base_link: R(−90°)·(−1,−2) = (−2, 1), yaw −90°.
        close(&b.lookup("base_link", "map", now(10), 0.5).unwrap(), -2.0, 1.0, -FRAC_PI_2);
        // Sideways through the common ancestor: laser in odom = (2.1, 0, π).
        close(&b.lookup("odom", "laser", now(10), 0.5).unwrap(), 2.1, 0.0, PI);
        close(&b.lookup("laser", "laser", now(99), 0.5).unwrap(), 0.0, 0.0, 0.0);
        // Leading '/' is tolerated like tf2.
        close(&b.lookup("/map", "base_link", now(10), 0.5).unwrap(), 1.0, 2.0, FRAC_PI_2);
    }

    #[test]
    fn unknown_disconnected_and_stale() {
        let mut b = tree();
        assert_eq!(b.lookup("map", "camera", now(10), 0.5), Err(TfError::UnknownFrame("camera".into())));
        b.set_transform(&ts("world", "gps", 0.0, 0.0, 0.0, 10), false).unwrap();
        assert!(matches!(b.lookup("map", "gps", now(10), 0.5), Err(TfError::MissingLink { .. })));
        // 2 s later without updates: the dynamic links are stale, the static laser link is not.
        match b.lookup("map", "base_link", now(12), 0.5) {
            Err(TfError::Stale { parent, child, age_s, .. }) => {
                assert_eq!((parent.as_str(), child.as_str()), ("odom", "base_link"));
                assert!((age_s - 2.0).abs() < 1e-9);
            }
            other => panic!("expected stale, got {other:?}"),
        }
        assert!(b.lookup("base_link", "laser", now(1000), 0.5).is_ok());
        // Stamped 3 s in the future (clock mismatch) is refused too.
        assert!(matches!(b.lookup("map", "odom", now(7), 0.5), Err(TfError::Stale { age_s, .. }) if age_s < -2.9));
        assert!(b.lookup("map", "odom", now(10), 0.5).is_ok());
    }

    #[test]
    fn newest_wins_and_invalid_rejected() {
        let mut b = tree();
        b.set_transform(&ts("odom", "base_link", 5.0, 0.0, 0.0, 11), false).unwrap();
        b.set_transform(&ts("odom", "base_link", 9.0, 0.0, 0.0, 9), false).unwrap(); // late arrival, ignored
        close(&b.lookup("odom", "base_link", now(11), 0.5).unwrap(), 5.0, 0.0, 0.0);
        assert!(matches!(
            b.set_transform(&ts("base_link", "map", 0.0, 0.0, 0.0, 11), false),
            Err(TfError::Invalid { .. })
        ));
        assert!(matches!(b.set_transform(&ts("a", "a", 0.0, 0.0, 0.0, 11), false), Err(TfError::Invalid { .. })));
        let mut bad = ts("odom", "x", f64::NAN, 0.0, 0.0, 11);
        assert!(b.set_transform(&bad, false).is_err());
        bad.transform = Transform { rotation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 }, ..Default::default() };
        assert!(b.set_transform(&bad, false).is_err());
        // add_message keeps the good ones.
        let msg = TFMessage { transforms: vec![ts("", "y", 0.0, 0.0, 0.0, 1), ts("odom", "z", 1.0, 0.0, 0.0, 11)] };
        assert!(b.add_message(&msg, false).is_err());
        close(&b.lookup("odom", "z", now(11), 0.5).unwrap(), 1.0, 0.0, 0.0);
    }

    #[test]
    fn msg_round_trip() {
        let t = ts("a", "b", 1.0, -2.0, 0.7, 0).transform;
        let back = isometry_to_msg(&isometry_from_msg(&t).unwrap());
        assert!((back.translation.y + 2.0).abs() < 1e-12 && (back.rotation.yaw() - 0.7).abs() < 1e-12);
    }

    #[test]
    fn forgetting_after_a_backward_jump_keeps_static_links_and_takes_new_ones() {
        let mut b = tree();
        // The clock jumped back from 10 s to 5 s: the new odom -> base_link stamped 5 s is ignored as older...
        b.set_transform(&ts("odom", "base_link", 7.0, 0.0, 0.0, 5), false).unwrap();
        assert!(b.lookup("map", "base_link", now(5), 0.5).is_err(), "links stamped 10 s look 5 s in the future");
        // ... until the links from after the jump's target are forgotten.
        b.forget_after(now(5));
        assert!(b.lookup("map", "base_link", now(5), 0.5).is_err(), "map -> odom went with them");
        b.set_transform(&ts("map", "odom", 1.0, 0.0, FRAC_PI_2, 5), false).unwrap();
        b.set_transform(&ts("odom", "base_link", 7.0, 0.0, 0.0, 5), false).unwrap();
        close(&b.lookup("map", "base_link", now(5), 0.5).unwrap(), 1.0, 7.0, FRAC_PI_2);
        close(&b.lookup("base_link", "laser", now(5), 0.5).unwrap(), 0.1, 0.0, PI);
    }
}
