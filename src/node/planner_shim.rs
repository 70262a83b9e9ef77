//! Temporary mirror of the planner core's decision types until `src/planner` lands on main.

/// A velocity command.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// base_link velocity, m/s.
    pub velocity: [f32; 2],
    /// Local goal in base_link, m.
    pub local_goal: [f64; 2],
    /// Remaining distance, m.
    pub distance_to_goal: f64,
    /// Speed, m/s.
    pub speed: f32,
}

/// Why the planner stops.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// No plan.
    NoPlan,
    /// Goal reached.
    GoalReached,
    /// Scan too old.
    StaleScan,
    /// Odometry too old.
    StaleOdom,
    /// Transform problem.
    Tf(String),
    /// Bad input.
    InvalidInput(String),
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self:?}")
    }
}

/// One step's result.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Drive.
    Drive(Command),
    /// Stop.
    Stop(StopReason),
}
