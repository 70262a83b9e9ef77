//! The local plan: the policy rolled out a few control periods ahead, as Nav2 controllers publish
//! `local_plan`, and the views of a step that go with it (the bins the policy saw as a `LaserScan`).
//!
//! After a [`Planner::step`] that drove, [`Planner::rollout`] replays the same decision forward in the
//! observation contract's own dynamics: from the robot (the origin of `base_frame` at the step's time) and
//! the step's velocity, each rollout step
//!
//! 1. recomputes the carrot on the global plan from the rolled-out position (the same
//!    [`local_goal`] the step used, on the plan the step transformed into the
//!    base frame, shifted to that position),
//! 2. writes the observation with that goal, the rolled-out velocity and the step's scan **held static**
//!    (the bins as the policy saw them; with `scan_history` > 1 each rollout step pushes that same frame,
//!    as a scan that does not change would),
//! 3. runs the policy's deterministic action ([`PolicyModel::act`](crate::model::PolicyModel::act): the
//!    symmetrised actor when the model says so; a stall escape's samples are never rolled out). Past the
//!    first step the preview uses the plain actor ([`act_plain`](crate::model::PolicyModel::act_plain)):
//!    a symmetrised action costs 8 forward passes, ten of them would take most of a millisecond
//!    (`bench node`'s `tick_with_views_us`), and the deployment model, trained on all 8 symmetries of every
//!    label, acts nearly the same with either (models/MODEL_CARD.md: 94.3 % against 95.2 % on `static`),
//! 4. integrates it with [`next_velocity`] (`integrate_velocity`: `dt`, `v_max`, `a_max`, drag) under the
//!    step's speed limit, then the collision guard when it is on (against the same static bins), and
//! 5. moves the position by `v·dt`, as the simulator does.
//!
//! The robot does not turn (the contract is holonomic, body-frame), so every pose keeps the robot's
//! heading. The first rollout step is the step's own command (taken from the step, not recomputed), or
//! during a stall escape the mean the escape's sample replaced. When a
//! rolled-out pose reaches the goal (within `xy_goal_tolerance`) or the policy's output is unusable, the
//! rollout holds that pose for its remaining steps: the planner would stop there. So a rollout of `n` steps
//! always has `n + 1` poses, the robot's own first.
//!
//! The rollout reads the step's state and writes only its own buffers: it cannot change what
//! [`Planner::step`] returns, now or later. The buffers are sized at construction (the plan's shifted
//! copy grows once to the plan's length), so a rollout allocates nothing after the first.

use super::guard::CollisionGuard;
use super::Planner;
use crate::model::ActScratch;
use msg_bridge::command::{next_velocity, SpeedLimit};
use msg_bridge::contract::LIDAR_OFFSET;
use msg_bridge::msgs::{Header, LaserScan, Path, Point, Pose, PoseStamped, Quaternion, Time};
use msg_bridge::path::local_goal;

/// Most control periods a rollout may run ahead (the node's `local_plan_steps` is validated against it).
pub const MAX_ROLLOUT_STEPS: usize = 100;

/// What a step that drove leaves for the rollout: everything else it read is still in the planner (the
/// plan in the base frame, the bins, the frame stack, the observation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct DriveState {
    /// The step's time.
    pub now: Time,
    /// The measured velocity the step's observation held, base frame.
    pub vel: [f32; 2],
    /// The velocity the step integrated from (its last command, or the measured one).
    pub v_prev: [f32; 2],
    /// The speed bound the step applied (max_speed and any Nav2 limit), m/s.
    pub limit: f32,
    /// The step's command when it was the policy's mean (guarded if the guard is on): the rollout's first
    /// step, so it need not run the policy again. `None` during a stall escape.
    pub first: Option<[f32; 2]>,
}

/// The rollout's own buffers.
#[derive(Debug)]
pub(super) struct RolloutScratch {
    act: ActScratch,
    obs: Vec<f32>,
    frames: Vec<f32>,
    points: Vec<[f64; 2]>,
    poses: Vec<[f64; 2]>,
    guard: Option<CollisionGuard>,
}

impl RolloutScratch {
    pub(super) fn new(act: ActScratch, obs_dim: usize, scan_len: usize, guard: Option<CollisionGuard>) -> Self {
        Self {
            act,
            obs: vec![0.0; obs_dim],
            frames: vec![0.0; scan_len],
            points: Vec::new(),
            poses: Vec::with_capacity(MAX_ROLLOUT_STEPS + 1),
            guard,
        }
    }
}

impl Planner {
    /// The local plan of the last step, in the base frame at that step's time (the robot at the origin):
    /// `steps + 1` positions, the robot's first, one control period apart (see the module docs). Empty when
    /// the last step did not drive (a stop, or a plan cleared since) or `steps` is 0. `steps` is capped at
    /// [`MAX_ROLLOUT_STEPS`].
    pub fn rollout(&mut self, steps: usize) -> &[[f64; 2]] {
        let steps = steps.min(MAX_ROLLOUT_STEPS);
        let r = &mut self.rollout;
        r.poses.clear();
        let (Some(d), Some(_)) = (self.drive, &self.plan) else { return &r.poses };
        if steps == 0 {
            return &r.poses;
        }
        let contract = self.model.contract;
        let n = contract.n_beams;
        let dt = contract.dt as f64;
        r.frames.copy_from_slice(self.frames.frames());
        let mut p = [0.0f64, 0.0];
        let (mut v_obs, mut v) = (d.vel, d.v_prev);
        r.poses.push(p);
        let mut held = false;
        for k in 0..steps {
            if held {
                r.poses.push(p);
                continue;
            }
            if k > 0 && r.frames.len() > n {
                // The same scan again, one period later: every frame moves one slot older.
                let len = r.frames.len();
                r.frames.copy_within(..len - n, n);
                r.frames[..n].copy_from_slice(&self.ranges);
            }
            if let (0, Some(v0)) = (k, d.first) {
                // The step's own decision, already integrated, limited and guarded.
                p = [v0[0] as f64 * dt, v0[1] as f64 * dt];
                r.poses.push(p);
                v_obs = v0;
                v = v0;
                continue;
            }
            r.points.clear();
            r.points.extend(self.path_scratch.iter().map(|q| [q[0] - p[0], q[1] - p[1]]));
            let next = match local_goal(&r.points, &self.goal_cfg) {
                Ok(g) if !g.goal_reached => {
                    let goal_rel = [g.goal[0] as f32, g.goal[1] as f32];
                    contract.write_observation(goal_rel, v_obs, &r.frames, &mut r.obs);
                    // Only a stall escape's rollout evaluates its first step here; later steps use the
                    // plain actor, an eighth of a symmetrised one's cost (module docs).
                    let a = if k == 0 {
                        self.model.act(&r.obs, &mut r.act)
                    } else {
                        self.model.act_plain(&r.obs, &mut r.act)
                    };
                    a.ok().and_then(|a| next_velocity(&contract, v, a, SpeedLimit::Absolute(d.limit)).ok())
                }
                _ => None,
            };
            let Some(mut nv) = next else {
                held = true;
                r.poses.push(p);
                continue;
            };
            if let Some(g) = &mut r.guard {
                nv = g.guard_bins(nv, &self.ranges).velocity;
            }
            p = [p[0] + nv[0] as f64 * dt, p[1] + nv[1] as f64 * dt];
            r.poses.push(p);
            v_obs = nv;
            v = nv;
        }
        &r.poses
    }

    /// [`rollout`](Self::rollout) as a `nav_msgs/Path` in `odom_frame`, written into `out` (its poses are
    /// reused): the base frame's pose in `odom_frame` comes from the odometry message when it is the pose
    /// of `base_frame` in `odom_frame`, else from TF (`odom_frame ← base_frame` at the step's time). Every
    /// pose has the robot's heading. Returns `false`, leaving `out` with no poses, when there is nothing to
    /// show (see [`rollout`](Self::rollout)) or the pose in `odom_frame` is unknown.
    pub fn local_plan(&mut self, steps: usize, out: &mut Path) -> bool {
        out.poses.clear();
        out.header.frame_id.clone_from(&self.cfg.odom_frame);
        let Some(d) = self.drive else { return false };
        out.header.stamp = d.now;
        let Some((x0, y0, yaw)) = self.base_in_odom(d.now) else { return false };
        let (s, c) = yaw.sin_cos();
        let orientation = Quaternion::from_yaw(yaw);
        let frame = self.cfg.odom_frame.clone();
        let stamp = d.now;
        let poses = self.rollout(steps);
        if poses.is_empty() {
            return false;
        }
        out.poses.extend(poses.iter().map(|q| PoseStamped {
            header: Header { stamp, frame_id: frame.clone() },
            pose: Pose {
                position: Point { x: x0 + c * q[0] - s * q[1], y: y0 + s * q[0] + c * q[1], z: 0.0 },
                orientation,
            },
        }));
        true
    }

    /// `(x, y, yaw)` of `base_frame` in `odom_frame` at `now`.
    fn base_in_odom(&self, now: Time) -> Option<(f64, f64, f64)> {
        let strip = |f: &str| f.trim_start_matches('/').to_owned();
        let (odom, _) = self.odom.as_ref()?;
        let pose = odom.pose.pose;
        let from_msg = strip(&odom.header.frame_id) == strip(&self.cfg.odom_frame)
            && strip(&odom.child_frame_id) == strip(&self.cfg.base_frame)
            && [pose.position.x, pose.position.y, pose.orientation.z, pose.orientation.w].iter().all(|v| v.is_finite());
        if from_msg {
            return Some((pose.position.x, pose.position.y, pose.orientation.yaw()));
        }
        let t = self.tf.lookup(&self.cfg.odom_frame, &self.cfg.base_frame, now, self.cfg.tf_timeout).ok()?;
        Some(msg_bridge::tf::planar(&t))
    }

    /// The newest frame of the last step's observation, as the policy saw it: `n_beams` bins at the
    /// contract's beam angles, after the laser mount's transform, clipping to the LiDAR range and any
    /// footprint inflation. `None` when the last step did not drive.
    pub fn policy_bins(&self) -> Option<&[f32]> {
        self.drive?;
        Some(&self.obs[LIDAR_OFFSET..LIDAR_OFFSET + self.model.contract.n_beams])
    }

    /// [`policy_bins`](Self::policy_bins) as a `sensor_msgs/LaserScan` in `base_frame`, written into `out`
    /// (its buffer is reused): beam `i` at the contract's angle `i·2π/n_beams`, `range_min` 0, `range_max`
    /// the contract's `lidar_range` (a bin at `lidar_range` saw nothing nearer), `scan_time` its `dt`,
    /// stamped with the step's time. Returns `false`, leaving `out` untouched, when the last step did not
    /// drive.
    pub fn policy_scan(&self, out: &mut LaserScan) -> bool {
        let (Some(d), Some(bins)) = (self.drive, self.policy_bins()) else { return false };
        let c = &self.model.contract;
        out.header.stamp = d.now;
        out.header.frame_id.clone_from(&self.cfg.base_frame);
        out.angle_min = c.beam_angle(0);
        out.angle_max = c.beam_angle(c.n_beams - 1);
        out.angle_increment = c.beam_increment();
        out.time_increment = 0.0;
        out.scan_time = c.dt;
        out.range_min = 0.0;
        out.range_max = c.lidar_range;
        out.ranges.clear();
        out.ranges.extend_from_slice(bins);
        out.intensities.clear();
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ModelInfo, PolicyModel};
    use crate::nn::{Activation, Layer, Mlp};
    use crate::planner::{Decision, PlannerConfig};
    use msg_bridge::contract::ObservationContract;
    use msg_bridge::msgs::{Odometry, TFMessage, Transform, TransformStamped, Vector3};

    fn t(s: f64) -> Time {
        Time::from_nanos((s * 1e9) as i64)
    }

    /// `a = k·goal − kv·v` (a PD controller toward the carrot), plus a pull from the scan's first bin so
    /// the held scan matters.
    fn pd_model(k: f32, kv: f32) -> PolicyModel {
        let contract = ObservationContract::default();
        let d = contract.obs_dim();
        let mut l = Layer::zeros(d, 2);
        l.w[[0, 0]] = k;
        l.w[[1, 1]] = k;
        l.w[[2, 0]] = -kv;
        l.w[[3, 1]] = -kv;
        l.w[[LIDAR_OFFSET, 1]] = 0.1;
        PolicyModel {
            actor: Mlp { layers: vec![l], activation: Activation::Tanh },
            obs_mean: vec![0.0; d],
            obs_var: vec![1.0; d],
            obs_clip: 10.0,
            norm_eps: 0.0,
            log_std: [0.0; 2],
            contract,
            symmetric: false,
            info: ModelInfo::default(),
        }
    }

    fn tfs(at: Time, x: f64, y: f64, yaw: f64) -> TFMessage {
        let tf = |parent: &str, child: &str, x, y, yaw| TransformStamped {
            header: Header::new(at, parent),
            child_frame_id: child.into(),
            transform: Transform { translation: Vector3 { x, y, z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
        };
        TFMessage { transforms: vec![tf("map", "odom", 0.0, 0.0, 0.0), tf("odom", "base_link", x, y, yaw)] }
    }

    fn scan(at: Time, range: f32) -> LaserScan {
        LaserScan {
            header: Header::new(at, "base_link"),
            angle_min: 0.0,
            angle_max: std::f32::consts::TAU * 359.0 / 360.0,
            angle_increment: std::f32::consts::TAU / 360.0,
            time_increment: 0.0,
            scan_time: 0.1,
            range_min: 0.05,
            range_max: 12.0,
            ranges: (0..360).map(|i| if i < 20 { 0.4 } else { range }).collect(),
            intensities: vec![],
        }
    }

    fn path(to: [f64; 2]) -> Path {
        let n = 60;
        Path {
            header: Header::new(Time::default(), "map"),
            poses: (0..=n)
                .map(|i| {
                    let s = i as f64 / n as f64;
                    PoseStamped {
                        header: Header::new(Time::default(), "map"),
                        pose: Pose {
                            position: Point { x: to[0] * s, y: to[1] * s, z: 0.0 },
                            orientation: Quaternion::IDENTITY,
                        },
                    }
                })
                .collect(),
        }
    }

    /// A planner at (x, y, yaw) in odom, moving at `v` (base frame), with a plan to `goal` in map = odom.
    fn driving(model: PolicyModel, cfg: PlannerConfig, x: f64, y: f64, yaw: f64, v: [f64; 2]) -> Planner {
        let mut p = Planner::new(model, cfg).unwrap();
        let now = t(10.0);
        p.on_tf(&tfs(now, x, y, yaw), false);
        p.on_scan(&scan(now, 3.0), now);
        let mut o =
            Odometry { header: Header::new(now, "odom"), child_frame_id: "base_link".into(), ..Default::default() };
        o.pose.pose.position = Point { x, y, z: 0.0 };
        o.pose.pose.orientation = Quaternion::from_yaw(yaw);
        o.twist.twist.linear = Vector3 { x: v[0], y: v[1], z: 0.0 };
        p.on_odom(&o, now);
        p.set_plan(path([x + 3.0, y + 1.0])).unwrap();
        p
    }

    fn step(p: &mut Planner) -> crate::planner::Command {
        match p.step(t(10.0)) {
            Decision::Drive(c) => c,
            d => panic!("expected a drive, got {d:?}"),
        }
    }

    #[test]
    fn rollout_starts_at_the_robot_reproduces_the_command_and_is_deterministic() {
        let mut p = driving(pd_model(2.0, 1.0), PlannerConfig::default(), 0.5, -0.2, 0.3, [0.1, 0.0]);
        let cmd = step(&mut p);
        let a: Vec<[f64; 2]> = p.rollout(10).to_vec();
        assert_eq!(a.len(), 11);
        assert_eq!(a[0], [0.0, 0.0], "the first pose is the robot");
        let dt = p.contract().dt as f64;
        let first = [cmd.velocity[0] as f64 * dt, cmd.velocity[1] as f64 * dt];
        assert!((a[1][0] - first[0]).abs() < 1e-12 && (a[1][1] - first[1]).abs() < 1e-12, "{a:?} vs {cmd:?}");
        // Moving toward the goal, and the same again.
        assert!(a[10][0] > a[1][0], "{a:?}");
        assert_eq!(p.rollout(10), &a[..]);
        let mut q = driving(pd_model(2.0, 1.0), PlannerConfig::default(), 0.5, -0.2, 0.3, [0.1, 0.0]);
        step(&mut q);
        assert_eq!(q.rollout(10), &a[..], "same inputs, same rollout");
    }

    #[test]
    fn zero_steps_and_stops_give_nothing() {
        let mut p = driving(pd_model(2.0, 1.0), PlannerConfig::default(), 0.0, 0.0, 0.0, [0.0, 0.0]);
        assert!(p.rollout(5).is_empty(), "no step yet");
        step(&mut p);
        assert!(p.rollout(0).is_empty());
        let mut out = Path::default();
        assert!(!p.local_plan(0, &mut out) && out.poses.is_empty());
        assert_eq!(p.rollout(MAX_ROLLOUT_STEPS + 50).len(), MAX_ROLLOUT_STEPS + 1, "capped");
        // A stop (stale scan) leaves nothing to show, and so does a cleared plan.
        assert!(matches!(p.step(t(11.0)), Decision::Stop(_)));
        assert!(p.rollout(5).is_empty() && p.policy_bins().is_none());
        let mut q = driving(pd_model(2.0, 1.0), PlannerConfig::default(), 0.0, 0.0, 0.0, [0.0, 0.0]);
        step(&mut q);
        q.clear_plan();
        assert!(q.rollout(5).is_empty());
    }

    #[test]
    fn rollout_respects_v_max_and_max_speed() {
        // A saturating gain: every step wants the full acceleration.
        for max_speed in [0.5f32, 0.2] {
            let cfg = PlannerConfig { max_speed, ..Default::default() };
            let mut p = driving(pd_model(50.0, 0.0), cfg, 0.0, 0.0, 0.0, [0.45, 0.0]);
            step(&mut p);
            let dt = p.contract().dt as f64;
            let poses = p.rollout(30).to_vec();
            assert_eq!(poses.len(), 31);
            let mut fastest = 0.0f64;
            for w in poses.windows(2) {
                let v = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / dt;
                fastest = fastest.max(v);
                assert!(v <= max_speed as f64 + 1e-6, "{v} m/s over max_speed {max_speed}: {poses:?}");
            }
            assert!(fastest > max_speed as f64 * 0.9, "{fastest}");
        }
    }

    #[test]
    fn rollout_does_not_change_what_step_returns() {
        let cfg = PlannerConfig { collision_guard: true, ..Default::default() };
        let mut a = driving(pd_model(2.0, 1.0), cfg.clone(), 0.2, 0.1, -0.4, [0.05, 0.02]);
        let mut b = driving(pd_model(2.0, 1.0), cfg, 0.2, 0.1, -0.4, [0.05, 0.02]);
        let mut out = Path::default();
        let mut s = LaserScan::default();
        for k in 0..5 {
            let now = t(10.0 + 0.05 * k as f64);
            for p in [&mut a, &mut b] {
                p.on_scan(&scan(now, 3.0), now);
                p.on_tf(&tfs(now, 0.2, 0.1, -0.4), false);
            }
            let da = a.step(now);
            assert!(a.local_plan(10, &mut out) && out.poses.len() == 11);
            assert!(a.policy_scan(&mut s));
            let _ = a.rollout(37);
            let db = b.step(now);
            assert_eq!(da, db, "tick {k}: the rollout changed the command");
            assert_eq!(a.last_observation(), b.last_observation());
        }
    }

    #[test]
    fn local_plan_is_in_odom_at_the_robot_with_its_heading() {
        let yaw = 0.7f64;
        let mut p = driving(pd_model(2.0, 1.0), PlannerConfig::default(), 1.5, -0.5, yaw, [0.0, 0.0]);
        step(&mut p);
        let base = p.rollout(4).to_vec();
        let mut out = Path::default();
        assert!(p.local_plan(4, &mut out));
        assert_eq!(out.header.frame_id, "odom");
        assert_eq!(out.header.stamp, t(10.0));
        assert_eq!(out.poses.len(), 5);
        let p0 = out.poses[0].pose.position;
        assert!((p0.x - 1.5).abs() < 1e-12 && (p0.y + 0.5).abs() < 1e-12, "{p0:?}");
        for (q, b) in out.poses.iter().zip(&base) {
            assert_eq!(q.header.frame_id, "odom");
            assert!((q.pose.orientation.yaw() - yaw).abs() < 1e-9);
            let (dx, dy) = (q.pose.position.x - 1.5, q.pose.position.y + 0.5);
            assert!((dx.hypot(dy) - b[0].hypot(b[1])).abs() < 1e-9, "a rigid transform of the base-frame rollout");
        }
    }

    #[test]
    fn policy_scan_is_the_observation_bins_in_base_frame() {
        let mut p = driving(pd_model(2.0, 1.0), PlannerConfig::default(), 0.0, 0.0, 0.0, [0.0, 0.0]);
        let mut s = LaserScan::default();
        assert!(!p.policy_scan(&mut s), "no step yet");
        step(&mut p);
        assert!(p.policy_scan(&mut s));
        let c = *p.contract();
        assert_eq!(s.header.frame_id, "base_link");
        assert_eq!(s.ranges.len(), c.n_beams);
        assert_eq!(s.range_max, c.lidar_range);
        assert_eq!((s.angle_min, s.angle_increment), (0.0, c.beam_increment()));
        assert_eq!(&s.ranges[..], &p.last_observation()[LIDAR_OFFSET..LIDAR_OFFSET + c.n_beams]);
        // Clipped to the LiDAR range (the scan's free beams read 3 m), the near sector kept.
        assert!(s.ranges.iter().all(|r| (0.0..=c.lidar_range).contains(r)));
        assert!(s.ranges[0] < 0.5 && s.ranges[90] == c.lidar_range, "{:?}", &s.ranges[..12]);
    }

    #[test]
    fn a_reached_goal_holds_the_pose() {
        let mut p = Planner::new(pd_model(2.0, 1.0), PlannerConfig::default()).unwrap();
        let now = t(10.0);
        p.on_tf(&tfs(now, 0.0, 0.0, 0.0), false);
        p.on_scan(&scan(now, 3.0), now);
        let mut o =
            Odometry { header: Header::new(now, "odom"), child_frame_id: "base_link".into(), ..Default::default() };
        o.twist.twist.linear = Vector3 { x: 0.5, y: 0.0, z: 0.0 };
        p.on_odom(&o, now);
        p.set_plan(path([0.3, 0.0])).unwrap();
        step(&mut p);
        let r = p.rollout(40).to_vec();
        assert_eq!(r.len(), 41);
        let last = r[40];
        assert!((last[0] - 0.3).hypot(last[1]) <= 0.1 + 1e-9, "ends within the tolerance: {last:?}");
        assert_eq!(r[39], last, "held once reached");
    }
}
