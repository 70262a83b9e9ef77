//! The paper's Table I navigation world (see `docs/simulator.md`).

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Goal distance fell below `r_safe`.
    Success,
    /// Distance to an obstacle or wall surface fell below `r_safe`.
    Collision,
    /// The horizon T ran out.
    Timeout,
}
