//! The observation/action contract between the simulator, the trainer, the model file and the robot node.
//!
//! This module is the single source of truth for the policy's input layout. Everything that builds or
//! consumes an observation — `sim`, `rl`, the safetensors metadata and the ROS bridge — reads it from here,
//! so a change in beam count or ordering cannot silently diverge between training and deployment.
//!
//! Layout of one observation (all in the robot body frame, SI units, *not* normalised — the model carries
//! its own running mean/variance and normalises internally):
//!
//! | index            | meaning                                                        |
//! |------------------|----------------------------------------------------------------|
//! | `0..2`           | goal position relative to the robot, `[x, y]` in metres        |
//! | `2..4`           | robot velocity `[v_x, v_y]` in m/s                             |
//! | `4..4+n_beams`   | LiDAR range of beam `i` at angle `i·2π/n_beams` CCW from +x, clipped to `lidar_range` |
//! | `4+k·n_beams..`  | with `scan_history` > 1: the scan of `k` control periods ago, `k = 1..scan_history`, same layout |
//!
//! The older frames are what lets a policy see which way a moving obstacle is going: one frame shows where a
//! disc is, two show where it is heading. The paper's contract is one frame (`scan_history = 1`).

use serde::{Deserialize, Serialize};

/// Version of the layout below; bump it when the meaning of any index changes.
pub const CONTRACT_VERSION: u32 = 1;
/// Paper (Table I / VMAS): 180 LiDAR beams.
pub const N_BEAMS: usize = 180;
/// Goal-relative position components.
pub const GOAL_DIM: usize = 2;
/// Velocity components.
pub const VEL_DIM: usize = 2;
/// Offset of the goal block.
pub const GOAL_OFFSET: usize = 0;
/// Offset of the velocity block.
pub const VEL_OFFSET: usize = GOAL_OFFSET + GOAL_DIM;
/// Offset of the first LiDAR beam.
pub const LIDAR_OFFSET: usize = VEL_OFFSET + VEL_DIM;
/// Observation length for the default contract: 184.
pub const OBS_DIM: usize = LIDAR_OFFSET + N_BEAMS;
/// Action: a 2-D body-frame acceleration `[a_x, a_y]` in m/s².
pub const ACT_DIM: usize = 2;
/// Most LiDAR frames an observation may stack ([`ObservationContract::scan_history`]).
pub const MAX_SCAN_HISTORY: usize = 8;
/// Valid [`ObservationContract::drag`]: below 0 the robot would speed up on its own, at 1 it could not move.
pub const DRAG_RANGE: std::ops::Range<f32> = 0.0..1.0;
/// The paper's agent radius (Table I: a 5 cm disc), m: [`ObservationContract::agent_radius`] of every model
/// exported before the field existed.
pub const DEFAULT_AGENT_RADIUS: f32 = 0.05;

/// The physical parameters that give the observation and action their meaning.
///
/// A model file records these; the node refuses a model whose contract differs from what it can provide.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationContract {
    /// Number of LiDAR beams in the observation.
    pub n_beams: usize,
    /// LiDAR maximum range R in metres; longer or missing readings read as R (VMAS default 1.0 m).
    pub lidar_range: f32,
    /// Speed limit v_max in m/s (paper: 0.5).
    pub v_max: f32,
    /// Per-axis acceleration limit a_max in m/s² (VMAS `u_range` 1.0).
    pub a_max: f32,
    /// Control period in seconds (paper: 0.1 s, 10 Hz).
    pub dt: f32,
    /// Velocity damping per control period, VMAS's `drag`: the velocity is scaled by `1 − drag` before the
    /// step's acceleration is added, so with no action the robot coasts to a stop. VMAS, the paper's
    /// simulator, uses 0.25; 0 is a pure double integrator (every model exported before this field existed).
    pub drag: f32,
    /// LiDAR frames in one observation, newest first, one control period apart (1..=[`MAX_SCAN_HISTORY`]).
    /// The paper uses 1; every model exported before this field existed has 1.
    pub scan_history: usize,
    /// How the policy's raw output (a Gaussian sample in training, its mean on the robot) becomes the executed
    /// acceleration ([`ActionSquash`]). Every model exported before this field existed uses `clip`.
    pub action_squash: ActionSquash,
    /// Where the observation's goal comes from ([`GoalProtocol`]): the episode's goal itself (the paper's) or
    /// the carrot on a global plan, as the robot's planner feeds it. Every model exported before this field
    /// existed uses `direct`.
    pub goal: GoalProtocol,
    /// Under [`GoalProtocol::Plan`], how far along the plan the carrot is, m (the planner's
    /// `lookahead_distance`). Unused under `direct`.
    pub lookahead_distance: f32,
    /// Radius of the disc the policy was trained as, m: the simulator collides it, spawns it and plans its
    /// path at this radius, and the ranges it sees are from its centre. The node runs a robot of at most this
    /// radius as is and needs `footprint_inflation` for a larger one. Every model exported before this field
    /// existed has the paper's [`DEFAULT_AGENT_RADIUS`], 0.05.
    pub agent_radius: f32,
}

/// What the observation's goal is.
///
/// The paper trains and reports with the episode's goal (1–2.8 m away, often behind obstacles). On the robot
/// the planner core never shows the policy that goal: it shows a carrot `lookahead_distance` along Nav2's
/// global path ([`crate::path::local_goal`]). `plan` trains and evaluates on that input: the simulator plans
/// the same way at each reset (A* on its static map) and computes the carrot with the very same function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GoalProtocol {
    /// The episode's goal, relative to the robot (the paper).
    #[default]
    Direct,
    /// The carrot on the global plan ([`crate::path::local_goal`] at `lookahead_distance`).
    Plan,
}

impl GoalProtocol {
    /// The name in config and model files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Direct => "direct",
            Self::Plan => "plan",
        }
    }

    /// Parse [`as_str`](Self::as_str)'s names.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "direct" => Some(Self::Direct),
            "plan" => Some(Self::Plan),
            _ => None,
        }
    }
}

impl std::fmt::Display for GoalProtocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The planner core's default `lookahead_distance`, m, and the plan protocol's.
pub const DEFAULT_LOOKAHEAD_DISTANCE: f32 = 0.8;

/// The map from the actor's unbounded output `u` to the executed, bounded acceleration `a`.
///
/// With `clip` (the paper's, VMAS's `u_range`) the trainer explores with `clip(μ + σz)` but the robot runs
/// `clip(μ)`: where half the samples saturate, the mean's effective gain differs from the one trained, and
/// `log π` is that of an action that was never executed. With `tanh` both run the same map, `a_max·tanh(·)`,
/// which is smooth and one-to-one: the executed action's log-density is the Gaussian one of `u` less the
/// Jacobian `Σ log(a_max·(1 − tanh²u))`, which does not depend on the policy's parameters, so PPO's ratio and
/// every imitation loss keep their Gaussian form in `u` (the trainer stores `u`, so a saturated action keeps
/// a finite log-probability).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionSquash {
    /// `clip(u, ±a_max)` per axis.
    #[default]
    Clip,
    /// `a_max·tanh(u)` per axis (a tanh-squashed Gaussian policy).
    Tanh,
}

impl ActionSquash {
    /// The name in config and model files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Clip => "clip",
            Self::Tanh => "tanh",
        }
    }

    /// Parse [`as_str`](Self::as_str)'s names.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "clip" => Some(Self::Clip),
            "tanh" => Some(Self::Tanh),
            _ => None,
        }
    }
}

impl Default for ObservationContract {
    fn default() -> Self {
        Self {
            n_beams: N_BEAMS,
            lidar_range: 1.0,
            v_max: 0.5,
            a_max: 1.0,
            dt: 0.1,
            drag: 0.0,
            scan_history: 1,
            action_squash: ActionSquash::Clip,
            goal: GoalProtocol::Direct,
            lookahead_distance: DEFAULT_LOOKAHEAD_DISTANCE,
            agent_radius: DEFAULT_AGENT_RADIUS,
        }
    }
}

impl ObservationContract {
    /// Check that every field can mean what it says: the simulator's config and a model file's metadata both
    /// pass through here, so a contract that would give NaN observations or actions is refused at the door.
    pub fn validate(&self) -> Result<(), String> {
        if self.n_beams == 0 {
            return Err("contract.n_beams must be > 0".into());
        }
        for (name, v) in
            [("lidar_range", self.lidar_range), ("v_max", self.v_max), ("a_max", self.a_max), ("dt", self.dt)]
        {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("contract.{name} must be > 0 and finite, got {v}"));
            }
        }
        if !(1..=MAX_SCAN_HISTORY).contains(&self.scan_history) {
            return Err(format!(
                "contract.scan_history must be in 1..={MAX_SCAN_HISTORY} (LiDAR frames per observation; the paper: 1), \
                 got {}",
                self.scan_history
            ));
        }
        if !(self.lookahead_distance.is_finite() && self.lookahead_distance > 0.0) {
            return Err(format!(
                "contract.lookahead_distance must be > 0 m and finite (the plan protocol's carrot distance; the \
                 planner's default: {DEFAULT_LOOKAHEAD_DISTANCE}), got {}",
                self.lookahead_distance
            ));
        }
        // A disc as wide as the LiDAR's reach would see nothing beyond its own edge.
        if !(self.agent_radius.is_finite() && self.agent_radius > 0.0 && self.agent_radius < 0.5 * self.lidar_range) {
            return Err(format!(
                "contract.agent_radius must be > 0 m and below half the LiDAR range ({} m), got {} (the robot's \
                 radius; the paper: {DEFAULT_AGENT_RADIUS})",
                0.5 * self.lidar_range,
                self.agent_radius
            ));
        }
        if !DRAG_RANGE.contains(&self.drag) {
            return Err(format!(
                "contract.drag must be in [0, 1) (the fraction of velocity lost per step; VMAS: 0.25), got {}",
                self.drag
            ));
        }
        Ok(())
    }

    /// The executed acceleration for the actor's raw output `u` ([`ActionSquash`]): within `±a_max` per axis.
    pub fn squash(&self, u: [f32; 2]) -> [f32; 2] {
        let a = self.a_max;
        match self.action_squash {
            ActionSquash::Clip => [u[0].clamp(-a, a), u[1].clamp(-a, a)],
            ActionSquash::Tanh => [a * u[0].tanh(), a * u[1].tanh()],
        }
    }

    /// Length of one observation vector.
    pub fn obs_dim(&self) -> usize {
        LIDAR_OFFSET + self.scan_len()
    }

    /// Length of the LiDAR block: `n_beams · scan_history`.
    pub fn scan_len(&self) -> usize {
        self.n_beams * self.scan_history
    }

    /// Angle of beam `i` in radians, counter-clockwise from the body +x axis, in `[0, 2π)`.
    pub fn beam_angle(&self, i: usize) -> f32 {
        i as f32 * std::f32::consts::TAU / self.n_beams as f32
    }

    /// Angular spacing of the beams.
    pub fn beam_increment(&self) -> f32 {
        std::f32::consts::TAU / self.n_beams as f32
    }

    /// Assemble an observation in place. `ranges` must hold [`scan_len`](Self::scan_len) values (the newest
    /// frame first, then the older ones, each `n_beams` long); each is clipped to
    /// `[0, lidar_range]` (NaN reads as `lidar_range`, the conservative "nothing seen" is *not* used for NaN by
    /// the ROS bridge, which handles invalid readings before calling this).
    pub fn write_observation(&self, goal_rel: [f32; 2], vel: [f32; 2], ranges: &[f32], out: &mut [f32]) {
        assert_eq!(ranges.len(), self.scan_len(), "ranges must have n_beams · scan_history entries");
        assert_eq!(out.len(), self.obs_dim(), "out must have obs_dim entries");
        out[GOAL_OFFSET..GOAL_OFFSET + GOAL_DIM].copy_from_slice(&goal_rel);
        out[VEL_OFFSET..VEL_OFFSET + VEL_DIM].copy_from_slice(&vel);
        for (o, &r) in out[LIDAR_OFFSET..].iter_mut().zip(ranges) {
            *o = if r.is_nan() { self.lidar_range } else { r.clamp(0.0, self.lidar_range) };
        }
    }

    /// Integrate a body-frame acceleration into a velocity command:
    /// `v ← clamp_norm((1 − drag)·v + a·dt, v_max)`, with each acceleration axis first clipped to `±a_max`
    /// (VMAS's semi-implicit Euler step for a holonomic agent of unit mass). Shared by the simulator and the
    /// robot so both see exactly the same dynamics.
    pub fn integrate_velocity(&self, v: [f32; 2], a: [f32; 2], v_limit: f32) -> [f32; 2] {
        let ax = a[0].clamp(-self.a_max, self.a_max);
        let ay = a[1].clamp(-self.a_max, self.a_max);
        let keep = 1.0 - self.drag;
        let mut nv = [keep * v[0] + ax * self.dt, keep * v[1] + ay * self.dt];
        let lim = v_limit.min(self.v_max);
        let n = (nv[0] * nv[0] + nv[1] * nv[1]).sqrt();
        if n > lim && n > 0.0 {
            let s = lim / n;
            nv = [nv[0] * s, nv[1] * s];
        }
        nv
    }

    /// The acceleration that [`integrate_velocity`](Self::integrate_velocity) turns `v` into `target` with
    /// (before its clipping): `(target − (1 − drag)·v) / dt`. A base controller that tracks velocity commands
    /// inside the simulator uses it, so a command the policy's dynamics allow is met exactly.
    pub fn acceleration_to_reach(&self, v: [f32; 2], target: [f32; 2]) -> [f32; 2] {
        let keep = 1.0 - self.drag;
        [(target[0] - keep * v[0]) / self.dt, (target[1] - keep * v[1]) / self.dt]
    }
}

/// One of the 8 symmetries of the square map (the dihedral group D4): an optional reflection across the x axis,
/// `(x, y) → (x, −y)`, then `quarter_turns` counter-clockwise turns of 90°, `(x, y) → (−y, x)`.
///
/// The Table I world is square and its generator draws every pose uniformly, so a transformed world is as likely
/// as the original, and a good policy should commute with these transforms: rotating the world should rotate
/// its action. Each is a signed permutation of the axes, so it commutes with a per-axis odd squash (`tanh`,
/// `clip`). The trainer's augmentation and the symmetrised actor (`PolicyModel`) take their transforms from
/// here, and only from here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Symmetry {
    /// Counter-clockwise quarter turns applied after the reflection (0..4).
    pub quarter_turns: u8,
    /// Reflect across the x axis first.
    pub reflect: bool,
}

impl Symmetry {
    /// The identity.
    pub const IDENTITY: Self = Self { quarter_turns: 0, reflect: false };

    /// All 8 elements, the identity first.
    pub const ALL: [Self; 8] = [
        Self { quarter_turns: 0, reflect: false },
        Self { quarter_turns: 1, reflect: false },
        Self { quarter_turns: 2, reflect: false },
        Self { quarter_turns: 3, reflect: false },
        Self { quarter_turns: 0, reflect: true },
        Self { quarter_turns: 1, reflect: true },
        Self { quarter_turns: 2, reflect: true },
        Self { quarter_turns: 3, reflect: true },
    ];

    /// Transform a planar vector (a position, velocity or acceleration) exactly: only swaps and negations.
    pub fn apply(self, v: [f32; 2]) -> [f32; 2] {
        let mut w = if self.reflect { [v[0], -v[1]] } else { v };
        for _ in 0..self.quarter_turns % 4 {
            w = [-w[1], w[0]];
        }
        w
    }

    /// The inverse of [`apply`](Self::apply).
    pub fn invert(self, v: [f32; 2]) -> [f32; 2] {
        let mut w = v;
        for _ in 0..self.quarter_turns % 4 {
            w = [w[1], -w[0]];
        }
        if self.reflect {
            [w[0], -w[1]]
        } else {
            w
        }
    }

    /// The index of the beam whose range beam `i` reads after the transform, for `n_beams` divisible by 4:
    /// a turn shifts the scan by `n/4` beams, a reflection reverses its order about beam 0.
    pub fn source_beam(self, i: usize, n_beams: usize) -> usize {
        let shift = (self.quarter_turns as usize % 4) * (n_beams / 4);
        if self.reflect {
            (shift + n_beams - i % n_beams) % n_beams
        } else {
            (i + n_beams - shift) % n_beams
        }
    }
}

impl ObservationContract {
    /// Whether [`Symmetry`] transforms map the beam grid onto itself (a quarter turn is a whole number of beams).
    pub fn supports_symmetry(&self) -> bool {
        self.n_beams % 4 == 0
    }

    /// The observation of the world transformed by `g`: goal and velocity transformed, each LiDAR frame
    /// permuted ([`Symmetry::source_beam`]). `obs` and `out` hold [`obs_dim`](Self::obs_dim) values.
    pub fn transform_observation(&self, g: Symmetry, obs: &[f32], out: &mut [f32]) {
        assert!(self.supports_symmetry(), "symmetry transforms need n_beams divisible by 4");
        assert_eq!(obs.len(), self.obs_dim(), "obs must have obs_dim entries");
        assert_eq!(out.len(), self.obs_dim(), "out must have obs_dim entries");
        let goal = g.apply([obs[GOAL_OFFSET], obs[GOAL_OFFSET + 1]]);
        let vel = g.apply([obs[VEL_OFFSET], obs[VEL_OFFSET + 1]]);
        out[GOAL_OFFSET..GOAL_OFFSET + GOAL_DIM].copy_from_slice(&goal);
        out[VEL_OFFSET..VEL_OFFSET + VEL_DIM].copy_from_slice(&vel);
        let n = self.n_beams;
        for (src, dst) in obs[LIDAR_OFFSET..].chunks_exact(n).zip(out[LIDAR_OFFSET..].chunks_exact_mut(n)) {
            for (i, d) in dst.iter_mut().enumerate() {
                *d = src[g.source_beam(i, n)];
            }
        }
    }
}

/// The observation's LiDAR block over time: the last [`ObservationContract::scan_history`] frames, newest
/// first, one control period apart. The simulator and the robot's planner both keep one, so a stacked
/// observation means the same thing in training and on the robot.
///
/// A fresh (or [`clear`](Self::clear)ed) stack has no history: its first frame is copied into every slot, as
/// if the robot had stood still there. With `scan_history = 1` it is a plain buffer of one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameStack {
    n_beams: usize,
    frames: Vec<f32>,
    filled: bool,
}

impl FrameStack {
    /// An empty stack shaped by `contract` (`n_beams · scan_history` values).
    pub fn new(contract: &ObservationContract) -> Self {
        Self { n_beams: contract.n_beams, frames: vec![0.0; contract.scan_len()], filled: false }
    }

    /// The whole block, newest frame first, as [`ObservationContract::write_observation`] takes it.
    pub fn frames(&self) -> &[f32] {
        &self.frames
    }

    /// The newest frame (`n_beams` values).
    pub fn newest(&self) -> &[f32] {
        &self.frames[..self.n_beams]
    }

    /// Whether the stack holds more than one frame (aging it does anything).
    pub fn stacks(&self) -> bool {
        self.frames.len() > self.n_beams
    }

    /// Overwrite the newest frame with what `write` puts there (a LiDAR scan into a `n_beams` slice); on an
    /// empty stack the frame also fills the older slots.
    pub fn set_newest(&mut self, write: impl FnOnce(&mut [f32])) {
        let n = self.n_beams;
        write(&mut self.frames[..n]);
        if !self.filled {
            for k in 1..self.frames.len() / n {
                self.frames.copy_within(..n, k * n);
            }
            self.filled = true;
        }
    }

    /// One control period passes: every frame moves one slot older and the oldest is dropped. The newest slot
    /// keeps its (now also second-newest) scan until [`set_newest`](Self::set_newest) replaces it.
    pub fn age(&mut self) {
        let len = self.frames.len();
        self.frames.copy_within(..len - self.n_beams, self.n_beams);
    }

    /// One control period with a new scan: [`age`](Self::age), then `ranges` becomes the newest frame (all of
    /// them on an empty stack).
    pub fn push(&mut self, ranges: &[f32]) {
        assert_eq!(ranges.len(), self.n_beams, "a frame has n_beams ranges");
        if self.filled {
            self.age();
        }
        self.set_newest(|f| f.copy_from_slice(ranges));
    }

    /// Forget the history (a new episode, or the robot stopped): the next frame fills every slot.
    pub fn clear(&mut self) {
        self.filled = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_accepts_the_paper_and_refuses_what_cannot_be_a_limit() {
        assert!(ObservationContract::default().validate().is_ok());
        let d = ObservationContract::default();
        for (bad, field) in [
            (ObservationContract { n_beams: 0, ..d }, "n_beams"),
            (ObservationContract { lidar_range: -1.0, ..d }, "lidar_range"),
            (ObservationContract { a_max: 0.0, ..d }, "a_max"),
            (ObservationContract { v_max: f32::NAN, ..d }, "v_max"),
            (ObservationContract { dt: f32::INFINITY, ..d }, "dt"),
            (ObservationContract { scan_history: MAX_SCAN_HISTORY + 1, ..d }, "scan_history"),
            (ObservationContract { drag: 1.0, ..d }, "drag"),
            (ObservationContract { agent_radius: 0.0, ..d }, "agent_radius"),
            (ObservationContract { agent_radius: f32::NAN, ..d }, "agent_radius"),
            (ObservationContract { agent_radius: 0.5, ..d }, "agent_radius"),
        ] {
            let e = bad.validate().unwrap_err();
            assert!(e.contains(field), "{field}: {e}");
        }
    }

    #[test]
    fn symmetries_form_the_group_of_the_square() {
        let v = [0.3f32, -0.7];
        let mut images = Vec::new();
        for g in Symmetry::ALL {
            assert_eq!(g.invert(g.apply(v)), v, "{g:?}");
            // A transform preserves length and maps the beam grid onto itself, one to one.
            let mut seen = [false; 180];
            for i in 0..180 {
                seen[g.source_beam(i, 180)] = true;
            }
            assert!(seen.iter().all(|&s| s), "{g:?}");
            images.push(g.apply(v));
        }
        images.sort_by(|a, b| a.partial_cmp(b).unwrap());
        images.dedup();
        assert_eq!(images.len(), 8, "the 8 elements are distinct");
        // A quarter turn is a 45-beam shift; a reflection keeps beam 0 and reverses the rest.
        let q = Symmetry { quarter_turns: 1, reflect: false };
        assert_eq!((q.source_beam(45, 180), q.source_beam(0, 180)), (0, 135));
        let f = Symmetry { quarter_turns: 0, reflect: true };
        assert_eq!((f.source_beam(0, 180), f.source_beam(1, 180), f.source_beam(90, 180)), (0, 179, 90));
        assert_eq!(q.apply([1.0, 0.0]), [0.0, 1.0]);
        assert_eq!(f.apply([0.0, 1.0]), [0.0, -1.0]);
    }

    #[test]
    fn a_point_seen_by_a_beam_is_seen_by_the_transformed_beam() {
        let c = ObservationContract { scan_history: 2, ..Default::default() };
        let mut obs = vec![1.0f32; c.obs_dim()];
        obs[..4].copy_from_slice(&[0.4, 0.1, -0.2, 0.3]);
        obs[4 + 10] = 0.5; // an object at 20° in the newest frame
        obs[4 + 180 + 100] = 0.25; // and at 200° in the older one
        for g in Symmetry::ALL {
            let mut out = vec![0.0; c.obs_dim()];
            c.transform_observation(g, &obs, &mut out);
            assert_eq!(&out[..2], &g.apply([0.4, 0.1]));
            assert_eq!(&out[2..4], &g.apply([-0.2, 0.3]));
            // Where the object went: the beam whose angle is the image of 20°.
            let dir = |deg: f32| [deg.to_radians().cos(), deg.to_radians().sin()];
            let img = |deg: f32| {
                let d = g.apply(dir(deg));
                (d[1].atan2(d[0]).to_degrees().rem_euclid(360.0) / 2.0).round() as usize % 180
            };
            assert_eq!(out[4 + img(20.0)], 0.5, "{g:?}");
            assert_eq!(out[4 + 180 + img(200.0)], 0.25, "{g:?}");
            assert_eq!(out.iter().filter(|&&x| x == 1.0).count(), obs.iter().filter(|&&x| x == 1.0).count());
        }
    }

    #[test]
    fn the_squash_keeps_actions_within_a_max() {
        let clip = ObservationContract::default();
        let tanh = ObservationContract { action_squash: ActionSquash::Tanh, a_max: 2.0, ..Default::default() };
        assert_eq!(clip.squash([3.0, -0.5]), [1.0, -0.5]);
        let a = tanh.squash([50.0, -0.5]);
        assert!(a[0] <= 2.0 && (a[1] - 2.0 * (-0.5f32).tanh()).abs() < 1e-7, "{a:?}");
        for s in [ActionSquash::Clip, ActionSquash::Tanh] {
            assert_eq!(ActionSquash::parse(s.as_str()), Some(s));
        }
    }

    #[test]
    fn layout_is_184() {
        assert_eq!(OBS_DIM, 184);
        assert_eq!(ObservationContract::default().obs_dim(), 184);
    }

    #[test]
    fn beam_angles_ccw_two_degrees() {
        let c = ObservationContract::default();
        assert_eq!(c.beam_angle(0), 0.0);
        assert!((c.beam_angle(45) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn integrate_never_exceeds_vmax() {
        let c = ObservationContract::default();
        let mut v = [0.0f32, 0.0];
        for k in 0..100 {
            let a = [((k * 37) % 11) as f32 - 5.0, ((k * 13) % 7) as f32 - 3.0];
            v = c.integrate_velocity(v, a, 0.5);
            assert!((v[0] * v[0] + v[1] * v[1]).sqrt() <= 0.5 + 1e-6);
        }
    }

    #[test]
    fn drag_damps_the_velocity_like_vmas() {
        let c = ObservationContract { drag: 0.25, ..Default::default() };
        // No action: the velocity decays geometrically.
        let v = c.integrate_velocity([0.4, -0.2], [0.0, 0.0], 0.5);
        assert!((v[0] - 0.3).abs() < 1e-6 && (v[1] + 0.15).abs() < 1e-6, "{v:?}");
        // Full action on one axis: the speed settles at a_max·dt/drag = 0.4 m/s, below v_max.
        let mut v = [0.0f32, 0.0];
        for _ in 0..200 {
            v = c.integrate_velocity(v, [1.0, 0.0], 0.5);
        }
        assert!((v[0] - 0.4).abs() < 1e-4 && v[1] == 0.0, "{v:?}");
        // Drag 0 is the pure double integrator.
        let c0 = ObservationContract::default();
        assert_eq!(c0.integrate_velocity([0.2, 0.1], [1.0, -1.0], 0.5), [0.3, 0.0]);
        // The inverse: the acceleration that reaches a command inside the limits reaches it exactly.
        for c in [c, c0] {
            let (v, target) = ([0.3f32, -0.1], [0.32f32, -0.05]);
            let a = c.acceleration_to_reach(v, target);
            let got = c.integrate_velocity(v, a, 0.5);
            assert!((got[0] - target[0]).abs() < 1e-6 && (got[1] - target[1]).abs() < 1e-6, "{got:?}");
        }
    }

    #[test]
    fn write_observation_clips_and_orders() {
        let c = ObservationContract::default();
        let mut r = vec![2.0f32; 180];
        r[0] = 0.5;
        r[1] = f32::NAN;
        let mut o = vec![0.0; 184];
        c.write_observation([1.0, -1.0], [0.1, 0.2], &r, &mut o);
        assert_eq!(&o[..4], &[1.0, -1.0, 0.1, 0.2]);
        assert_eq!(o[4], 0.5);
        assert_eq!(o[5], 1.0);
        assert_eq!(o[6], 1.0);
    }

    #[test]
    fn scan_history_stacks_older_frames_after_the_newest() {
        let c = ObservationContract { scan_history: 3, ..Default::default() };
        assert_eq!((c.scan_len(), c.obs_dim()), (540, 544));
        let r: Vec<f32> = (0..540)
            .map(|i| {
                if i < 180 {
                    0.1
                } else if i < 360 {
                    0.2
                } else {
                    0.3
                }
            })
            .collect();
        let mut o = vec![0.0; 544];
        c.write_observation([0.0, 0.0], [0.0, 0.0], &r, &mut o);
        assert_eq!((o[4], o[183], o[184], o[364], o[543]), (0.1, 0.1, 0.2, 0.3, 0.3));
    }

    #[test]
    fn frame_stack_fills_from_its_first_frame_then_shifts_one_slot_per_period() {
        let c = ObservationContract { n_beams: 2, scan_history: 3, ..Default::default() };
        let mut s = FrameStack::new(&c);
        assert!(s.stacks());
        s.push(&[1.0, 1.0]);
        assert_eq!(s.frames(), &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        s.push(&[2.0, 2.0]);
        s.push(&[3.0, 3.0]);
        assert_eq!(s.frames(), &[3.0, 3.0, 2.0, 2.0, 1.0, 1.0]);
        // The simulator's way: age before the move, then rescan into the newest slot.
        s.age();
        s.set_newest(|f| f.fill(4.0));
        assert_eq!(s.frames(), &[4.0, 4.0, 3.0, 3.0, 2.0, 2.0]);
        // Rescanning without a period passing replaces the newest frame only.
        s.set_newest(|f| f.fill(5.0));
        assert_eq!(s.frames(), &[5.0, 5.0, 3.0, 3.0, 2.0, 2.0]);
        s.clear();
        s.push(&[6.0, 6.0]);
        assert_eq!(s.frames(), &[6.0; 6]);
        assert_eq!(s.newest(), &[6.0, 6.0]);

        let mut one = FrameStack::new(&ObservationContract { n_beams: 2, ..Default::default() });
        assert!(!one.stacks());
        one.push(&[1.0, 2.0]);
        one.push(&[3.0, 4.0]);
        assert_eq!(one.frames(), &[3.0, 4.0]);
    }
}
