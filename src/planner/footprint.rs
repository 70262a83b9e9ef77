//! The robot's size against the model's. A policy trained as a disc of `agent_radius` (its contract's) knows
//! nothing of a wider body: it would graze obstacles by the difference. So the planner refuses a larger
//! `robot_radius` unless `footprint_inflation` shortens every range by the difference, which makes the ranges
//! the gaps to a disc of the model's size. A robot no larger than the model needs nothing (it is conservative).

use super::PlannerConfig;
use msg_bridge::contract::ObservationContract;
use msg_bridge::scan::ScanConfig;

/// Radii this close are the same robot, m: a parameter file's `0.05` against the model's `0.05f32`.
pub const RADIUS_TOLERANCE: f32 = 1e-4;

/// Why a planner with `cfg` must not drive the model of `contract`, with what to do; `None` when it may.
pub fn refusal(cfg: &PlannerConfig, contract: &ObservationContract) -> Option<String> {
    let (robot, model) = (cfg.robot_radius, contract.agent_radius);
    if cfg.footprint_inflation || robot <= model + RADIUS_TOLERANCE {
        return None;
    }
    Some(format!(
        "{robot} m is wider than the disc the model was trained as (agent_radius {model} m), so the policy would \
         steer a body {excess} m wider than it knows. Either set footprint_inflation:=true (every range is then \
         shortened by {excess} m and the policy keeps the clearance it learned), or use a model trained for this \
         robot: `dfps-nav distill --config configs/distill/plan.toml --set sim.contract.agent_radius={robot} --out \
         runs/distill_r{robot}` and model_path:=runs/distill_r{robot}/policy.safetensors (launch_docs/README.md, \
         \"A policy for your robot's size\")",
        // To 0.1 mm, so 0.25 − 0.05 reads 0.2, not 0.19999999.
        excess = ((robot - model) * 1e4).round() / 1e4,
    ))
}

/// The metres footprint inflation takes off every range for `cfg` and the model of `contract`: 0 when off.
pub fn inflation(cfg: &PlannerConfig, contract: &ObservationContract) -> f32 {
    if cfg.footprint_inflation {
        ScanConfig::from_contract(contract)
            .with_robot_radius(cfg.robot_radius, contract.agent_radius)
            .footprint_inflation
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_wider_than_the_model_needs_inflation_and_a_smaller_one_does_not() {
        let c = ObservationContract { agent_radius: 0.1, ..Default::default() };
        let cfg = |robot_radius: f32, footprint_inflation: bool| PlannerConfig {
            robot_radius,
            footprint_inflation,
            ..Default::default()
        };
        let e = refusal(&cfg(0.3, false), &c).expect("a 0.3 m robot on a 0.1 m model is refused");
        assert!(e.contains("footprint_inflation:=true") && e.contains("sim.contract.agent_radius=0.3"), "{e}");
        assert!(e.contains("a body 0.2 m wider"), "{e}");
        assert_eq!(refusal(&cfg(0.3, true), &c), None);
        assert!((inflation(&cfg(0.3, true), &c) - 0.2).abs() < 1e-6);
        assert_eq!(inflation(&cfg(0.3, false), &c), 0.0);
        // The same robot (within rounding) and a smaller one drive the model as is.
        assert_eq!(refusal(&cfg(0.10005, false), &c), None);
        assert_eq!(refusal(&cfg(0.05, false), &c), None);
        assert_eq!(inflation(&cfg(0.05, true), &c), 0.0);
    }
}
