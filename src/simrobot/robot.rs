//! One simulator episode presented as a ROS 2 robot: the messages a real robot's drivers would publish
//! (`/scan` from a 360-beam laser, `/odom`, `/tf`, `/tf_static`, the global `/plan`) and a base controller
//! that turns `cmd_vel` into motion under the acceleration limit. Free of DDS, so the DDS loop
//! ([`super::dds`]) and the in-process reference ([`super::inprocess`]) drive exactly the same robot.
//!
//! Episode `k` of a set seeded `s` is the evaluation world `dfps-nav eval --seed s` runs as its episode `k`
//! (environment index [`EVAL_ENV_INDEX`]), so the three ways of running a policy see identical worlds.

use crate::eval::EVAL_ENV_INDEX;
use crate::sim::geometry::boundary_ray_cast;
use crate::sim::global_plan;
use crate::sim::{Env, EpisodeRecord, Scenario, SimConfig, SimError, World};
use msg_bridge::msgs::{
    Header, LaserScan, Odometry, Path, Point, Pose, PoseStamped, Quaternion, TFMessage, Time, Transform,
    TransformStamped, Vector3,
};
use serde::{Deserialize, Serialize};

/// How the simulated robot looks on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimRobotConfig {
    /// Readings per revolution of the laser (a typical 2-D LiDAR: 360). The node bins them into the
    /// policy's 180 beams, so its downsampling is exercised, not bypassed.
    pub laser_beams: usize,
    /// Yaw of the laser in `base_link` (`/tf_static`), rad. A laser mounted backwards (π) is common; the
    /// node must undo it.
    pub laser_mount_yaw: f64,
    /// `range_min` of the scans, m: readings below it would be invalid (REP-117).
    pub laser_range_min: f32,
    /// `range_max` of the scans, m: nothing within range reads `+inf`, as real drivers report it.
    pub laser_range_max: f32,
    /// The `map → odom` transform `[x, y, yaw]` (m, m, rad): a localisation offset, so the node has to
    /// chain `map → odom → base_link` to place the plan (identity would hide a frame mix-up).
    pub map_to_odom: [f64; 3],
}

impl Default for SimRobotConfig {
    fn default() -> Self {
        Self {
            laser_beams: 360,
            laser_mount_yaw: std::f64::consts::PI,
            laser_range_min: 0.02,
            laser_range_max: 1.5,
            map_to_odom: [0.3, -0.2, 0.4],
        }
    }
}

impl SimRobotConfig {
    /// Check the values; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.laser_beams < 8 {
            return Err(format!("laser_beams must be at least 8, got {}", self.laser_beams));
        }
        let ok = self.laser_range_min >= 0.0
            && self.laser_range_min < self.laser_range_max
            && self.laser_range_max.is_finite();
        if !ok {
            return Err(format!(
                "laser range limits need 0 <= laser_range_min < laser_range_max, got {} / {}",
                self.laser_range_min, self.laser_range_max
            ));
        }
        if !(self.laser_mount_yaw.is_finite() && self.map_to_odom.iter().all(|v| v.is_finite())) {
            return Err("laser_mount_yaw and map_to_odom must be finite".into());
        }
        Ok(())
    }
}

/// A finished episode: the evaluation record plus what is needed to draw it.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRun {
    /// Scenario family.
    pub scenario: Scenario,
    /// Outcome, steps, path length, straight start–goal distance, time — the eval module's record.
    pub record: EpisodeRecord,
    /// The world at the start of the episode.
    #[serde(skip)]
    pub world: World,
    /// The robot's positions in `map`, one per step (the first is the start).
    pub trajectory: Vec<[f32; 2]>,
    /// The global plan that was sent.
    pub plan: Vec<[f32; 2]>,
    /// Positions of the dynamic obstacles, one trail per obstacle.
    #[serde(skip)]
    pub dynamic: Vec<Vec<[f32; 2]>>,
    /// Fastest `cmd_vel` received during the episode, m/s.
    pub max_cmd_speed: f64,
    /// `cmd_vel` messages applied.
    pub commands: u32,
    /// The first command of the episode (the robot starts at rest, so within `a_max·dt` per axis).
    pub first_command: Option<[f64; 2]>,
}

/// The robot of one episode.
#[derive(Debug)]
pub struct SimRobot {
    env: Env,
    cfg: SimRobotConfig,
    scenario: Scenario,
    world0: World,
    plan: Vec<[f32; 2]>,
    /// Unit directions of the laser readings in `map` (= `base_link`: the robot never turns).
    beams: Vec<(f32, f32)>,
    trajectory: Vec<[f32; 2]>,
    dynamic: Vec<Vec<[f32; 2]>>,
    max_cmd_speed: f64,
    commands: u32,
    first_command: Option<[f64; 2]>,
    record: Option<EpisodeRecord>,
}

/// Why an episode cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The simulator could not generate the world.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The configuration is invalid.
    #[error("invalid sim-robot config: {0}")]
    Config(String),
    /// No path on the static map (cannot happen with `require_reachable`, the default).
    #[error(
        "the global planner found no path from {start:?} to {goal:?} in episode {episode}; keep \
         `require_reachable = true` in the simulator config"
    )]
    NoPath {
        /// Episode index.
        episode: u64,
        /// Start.
        start: [f32; 2],
        /// Goal.
        goal: [f32; 2],
    },
}

impl SimRobot {
    /// Episode `episode` of the evaluation set seeded `seed`, the robot at rest at the start.
    pub fn new(
        sim: &SimConfig,
        cfg: &SimRobotConfig,
        scenario: Scenario,
        seed: u64,
        episode: u64,
    ) -> Result<Self, RobotError> {
        cfg.validate().map_err(RobotError::Config)?;
        let mut env = Env::new(sim, scenario, seed, EVAL_ENV_INDEX)?;
        env.reset_to(episode)?;
        let world0 = env.world().clone();
        let plan = global_plan::plan_for(&world0, sim).ok_or(RobotError::NoPath {
            episode,
            start: world0.start,
            goal: world0.goal,
        })?;
        let inc = std::f64::consts::TAU / cfg.laser_beams as f64;
        let beams = (0..cfg.laser_beams)
            .map(|j| {
                let a = cfg.laser_mount_yaw - std::f64::consts::PI + j as f64 * inc;
                (a.cos() as f32, a.sin() as f32)
            })
            .collect();
        Ok(Self {
            trajectory: vec![env.position()],
            dynamic: world0.dynamic.iter().map(|d| vec![[d.disc.x, d.disc.y]]).collect(),
            env,
            cfg: cfg.clone(),
            scenario,
            world0,
            plan,
            beams,
            max_cmd_speed: 0.0,
            commands: 0,
            first_command: None,
            record: None,
        })
    }

    /// The world now (dynamic obstacles at their current positions).
    pub fn world(&self) -> &World {
        self.env.world()
    }

    /// Robot position in `map`.
    pub fn position(&self) -> [f32; 2] {
        self.env.position()
    }

    /// Robot velocity (m/s; `map` and `base_link` axes coincide).
    pub fn velocity(&self) -> [f32; 2] {
        self.env.velocity()
    }

    /// The global plan's points in `map`.
    pub fn plan_points(&self) -> &[[f32; 2]] {
        &self.plan
    }

    /// The global plan as `nav_msgs/Path` in `map`, each pose facing the next.
    pub fn plan(&self, stamp: Time) -> Path {
        let poses = self
            .plan
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let q = self.plan.get(i + 1).or(self.plan.get(i.wrapping_sub(1))).copied().unwrap_or(*p);
                let d = if i + 1 < self.plan.len() { [q[0] - p[0], q[1] - p[1]] } else { [p[0] - q[0], p[1] - q[1]] };
                PoseStamped {
                    header: Header::new(stamp, "map"),
                    pose: Pose {
                        position: Point { x: p[0] as f64, y: p[1] as f64, z: 0.0 },
                        orientation: Quaternion::from_yaw((d[1] as f64).atan2(d[0] as f64)),
                    },
                }
            })
            .collect();
        Path { header: Header::new(stamp, "map"), poses }
    }

    /// The episode's goal as `geometry_msgs/PoseStamped` in `map`, as RViz's "2D Goal Pose" sends it (facing
    /// along the straight line from the start; the holonomic robot ignores the heading).
    pub fn goal_pose(&self, stamp: Time) -> PoseStamped {
        let (s, g) = (self.world0.start, self.world0.goal);
        PoseStamped {
            header: Header::new(stamp, "map"),
            pose: Pose {
                position: Point { x: g[0] as f64, y: g[1] as f64, z: 0.0 },
                orientation: Quaternion::from_yaw(((g[1] - s[1]) as f64).atan2((g[0] - s[0]) as f64)),
            },
        }
    }

    /// Pose of `base_link` in `odom`: `T_odom_base = T_map_odom⁻¹ · T_map_base`, the robot axis-aligned with
    /// `map`.
    fn base_in_odom(&self) -> ([f64; 2], f64) {
        let [tx, ty, yaw] = self.cfg.map_to_odom;
        let p = self.position();
        let (dx, dy) = (p[0] as f64 - tx, p[1] as f64 - ty);
        let (s, c) = yaw.sin_cos();
        ([c * dx + s * dy, -s * dx + c * dy], -yaw)
    }

    /// `/tf`: `map → odom` and `odom → base_link`, stamped `stamp`.
    pub fn tf(&self, stamp: Time) -> TFMessage {
        let [tx, ty, yaw] = self.cfg.map_to_odom;
        let (p, base_yaw) = self.base_in_odom();
        TFMessage {
            transforms: vec![
                transform(stamp, "map", "odom", [tx, ty], yaw),
                transform(stamp, "odom", "base_link", p, base_yaw),
            ],
        }
    }

    /// `/tf_static`: `base_link → laser` at the robot centre with the configured mount yaw.
    pub fn tf_static(&self) -> TFMessage {
        TFMessage {
            transforms: vec![transform(Time::default(), "base_link", "laser", [0.0, 0.0], self.cfg.laser_mount_yaw)],
        }
    }

    /// `/odom`: pose in `odom`, twist in `base_link`.
    pub fn odom(&self, stamp: Time) -> Odometry {
        let (p, yaw) = self.base_in_odom();
        let v = self.velocity();
        let mut o =
            Odometry { header: Header::new(stamp, "odom"), child_frame_id: "base_link".into(), ..Default::default() };
        o.pose.pose.position = Point { x: p[0], y: p[1], z: 0.0 };
        o.pose.pose.orientation = Quaternion::from_yaw(yaw);
        o.twist.twist.linear = Vector3 { x: v[0] as f64, y: v[1] as f64, z: 0.0 };
        o
    }

    /// `/scan` in frame `laser`: `laser_beams` readings from `angle_min = −π`, counter-clockwise, exact ray
    /// casts against everything (dynamic obstacles included) from the robot centre, `+inf` beyond
    /// `laser_range_max`.
    pub fn scan(&self, stamp: Time) -> LaserScan {
        let n = self.cfg.laser_beams;
        let inc = std::f32::consts::TAU / n as f32;
        let w = self.env.world();
        let [ox, oy] = self.position();
        let ranges = self
            .beams
            .iter()
            .map(|&(ux, uy)| {
                let mut r = boundary_ray_cast(w.half_size, ox, oy, ux, uy);
                for d in w.discs.iter().chain(w.dynamic.iter().map(|d| &d.disc)) {
                    if let Some(t) = d.ray_cast(ox, oy, ux, uy) {
                        r = r.min(t);
                    }
                }
                for rect in &w.rects {
                    if let Some(t) = rect.ray_cast(ox, oy, ux, uy) {
                        r = r.min(t);
                    }
                }
                if r > self.cfg.laser_range_max {
                    f32::INFINITY
                } else {
                    r
                }
            })
            .collect();
        LaserScan {
            header: Header::new(stamp, "laser"),
            angle_min: -std::f32::consts::PI,
            angle_max: -std::f32::consts::PI + inc * (n - 1) as f32,
            angle_increment: inc,
            time_increment: 0.0,
            scan_time: self.env.config().contract.dt,
            range_min: self.cfg.laser_range_min,
            range_max: self.cfg.laser_range_max,
            ranges,
            intensities: vec![],
        }
    }

    /// Apply one `cmd_vel` (base-frame velocity, m/s) for one control period: the base controller tracks it
    /// under the simulator's per-axis acceleration limit and speed limit (the acceleration that reaches the
    /// command, `contract::acceleration_to_reach`, fed to the integrator the policy was trained on, drag
    /// included), then the world moves. A
    /// non-finite command is treated as a stop. Returns the record when the episode ended.
    pub fn apply(&mut self, cmd: [f64; 2]) -> Option<EpisodeRecord> {
        if let Some(r) = self.record {
            return Some(r);
        }
        let cmd = if cmd.iter().all(|c| c.is_finite()) { cmd } else { [0.0, 0.0] };
        self.max_cmd_speed = self.max_cmd_speed.max(cmd[0].hypot(cmd[1]));
        self.first_command.get_or_insert(cmd);
        self.commands += 1;
        let accel = self.env.config().contract.acceleration_to_reach(self.velocity(), [cmd[0] as f32, cmd[1] as f32]);
        let step = self.env.step(accel);
        self.trajectory.push(self.position());
        for (trail, d) in self.dynamic.iter_mut().zip(&self.env.world().dynamic) {
            trail.push([d.disc.x, d.disc.y]);
        }
        self.record = step.record;
        self.record
    }

    /// Steps simulated so far.
    pub fn steps(&self) -> u32 {
        self.env.steps()
    }

    /// Whether the episode has ended.
    pub fn done(&self) -> bool {
        self.record.is_some()
    }

    /// The finished episode (`None` while it runs).
    pub fn finish(self) -> Option<EpisodeRun> {
        let record = self.record?;
        Some(EpisodeRun {
            scenario: self.scenario,
            record,
            world: self.world0,
            trajectory: self.trajectory,
            plan: self.plan,
            dynamic: self.dynamic,
            max_cmd_speed: self.max_cmd_speed,
            commands: self.commands,
            first_command: self.first_command,
        })
    }
}

fn transform(stamp: Time, parent: &str, child: &str, p: [f64; 2], yaw: f64) -> TransformStamped {
    TransformStamped {
        header: Header::new(stamp, parent),
        child_frame_id: child.into(),
        transform: Transform { translation: Vector3 { x: p[0], y: p[1], z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msg_bridge::scan::{downsample_scan, LaserMount, ScanConfig};
    use msg_bridge::tf::TfBuffer;

    /// What the node computes from the robot's messages is what the simulator's own observation holds:
    /// the 360-beam scan through the mount transform bins into the sim's 180 beams (each bin the minimum of
    /// the readings within ±1°, so never longer than the sim beam and close to it), and `map → base_link`
    /// through the offset `odom` frame is the robot's position.
    #[test]
    fn messages_reproduce_the_simulator_state() {
        let sim = SimConfig::default();
        for (mount_yaw, seed, whole_degrees) in [(std::f64::consts::PI, 3, true), (0.0, 4, true), (1.234, 5, false)] {
            let cfg = SimRobotConfig { laser_mount_yaw: mount_yaw, ..Default::default() };
            let mut robot = SimRobot::new(&sim, &cfg, Scenario::Dynamic, seed, 2).unwrap();
            for k in 0..20 {
                robot.apply([0.2, -0.1 * (k as f64 * 0.3).sin()]);
            }
            let stamp = Time::from_nanos(2_000_000_000);
            let mut tf = TfBuffer::new();
            for t in robot.tf(stamp).transforms.iter().chain(&robot.tf_static().transforms) {
                tf.set_transform(t, t.child_frame_id == "laser").unwrap();
            }
            let t_base_map = tf.lookup("map", "base_link", stamp, 0.3).unwrap();
            let p = robot.position();
            assert!((t_base_map.translation.x - p[0] as f64).abs() < 1e-6);
            assert!((t_base_map.translation.y - p[1] as f64).abs() < 1e-6);
            assert!(t_base_map.rotation.angle() < 1e-9, "base_link stays axis-aligned with map");

            let scan = robot.scan(stamp);
            assert_eq!((scan.ranges.len(), scan.angle_min), (360, -std::f32::consts::PI));
            let mount = LaserMount::lookup(&tf, "base_link", &scan, stamp, 0.3).unwrap();
            let mut binned = vec![0.0; 180];
            downsample_scan(&scan, &mount, &ScanConfig::from_contract(&sim.contract), &mut binned).unwrap();
            let lidar = crate::sim::lidar::Lidar::new(180, sim.contract.lidar_range);
            let mut exact = vec![0.0; 180];
            lidar.scan(robot.world(), p[0], p[1], &mut exact);
            let (mut worst, mut sum) = (0.0f32, 0.0f32);
            for (i, (b, e)) in binned.iter().zip(&exact).enumerate() {
                // The bin is the minimum of the readings within ±1° of the sim beam, the sim beam's own
                // direction among them when the mount is a whole number of degrees.
                assert!(*b <= e + 1e-4 || !whole_degrees, "beam {i}: binned {b} > sim {e}");
                worst = worst.max((e - b).abs());
                sum += (e - b).abs();
            }
            eprintln!("mount {mount_yaw}: mean |binned − sim| {:.4} m, worst {worst:.4} m", sum / 180.0);
            assert!(sum / 180.0 < 0.005, "mean difference {} m", sum / 180.0);
            assert!(worst < 0.06, "worst difference {worst} m");
        }
    }

    #[test]
    fn base_controller_tracks_commands_under_the_acceleration_limit() {
        let sim = SimConfig::default();
        let mut robot = SimRobot::new(&sim, &SimRobotConfig::default(), Scenario::Static, 1, 0).unwrap();
        robot.apply([0.5, 0.0]);
        let v = robot.velocity();
        assert!((v[0] - 0.1).abs() < 1e-6 && v[1] == 0.0, "a_max·dt = 0.1 m/s per step: {v:?}");
        robot.apply([0.15, 0.05]);
        let v = robot.velocity();
        assert!((v[0] - 0.15).abs() < 1e-6 && (v[1] - 0.05).abs() < 1e-6, "reachable commands are met: {v:?}");
        robot.apply([f64::NAN, 1.0]);
        assert!(robot.velocity()[0] < 0.15, "a NaN command is a stop");
        assert!(robot.plan_points().len() > 2);
    }
}
