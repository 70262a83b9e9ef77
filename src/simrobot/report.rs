//! Results of sim-in-the-loop runs: the paper's metrics through the eval module, the per-scenario
//! comparison of DDS, in-process and `dfps-nav eval`, and the trajectory drawing.

use super::robot::EpisodeRun;
use crate::eval::metrics::{compute, Metrics};
use crate::sim::render::{render_grid_svg, SceneDrawing, Trace};
use crate::sim::{EpisodeRecord, Scenario};
use serde::Serialize;
use std::path::Path;

/// Metrics of the runs (SR, CR, SPL, SCT with Wilson intervals), computed by `eval::metrics`.
pub fn metrics(runs: &[EpisodeRun], v_max: f32) -> Metrics {
    let records: Vec<EpisodeRecord> = runs.iter().map(|r| r.record).collect();
    compute(&records, v_max)
}

/// One scenario run three ways on the same episodes.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioComparison {
    /// Scenario family.
    pub scenario: Scenario,
    /// Episodes per way.
    pub episodes: usize,
    /// Simulator and node over DDS.
    pub dds: Metrics,
    /// The same loop without DDS (node control logic called directly).
    pub in_process: Metrics,
    /// `dfps-nav eval`: the policy on the simulator's own observation (true goal, 180 exact beams).
    pub eval: Metrics,
    /// Episodes whose DDS outcome equals the in-process outcome.
    pub same_outcome_as_in_process: usize,
    /// Episodes whose DDS run took exactly as many steps, with the same outcome, as in-process.
    pub identical_to_in_process: usize,
    /// Episodes whose DDS outcome equals `dfps-nav eval`'s.
    pub same_outcome_as_eval: usize,
}

impl ScenarioComparison {
    /// Compare the three runs of one scenario, episode by episode (all in episode order).
    pub fn new(
        scenario: Scenario,
        dds: &[EpisodeRun],
        in_process: &[EpisodeRun],
        eval: &[EpisodeRecord],
        v_max: f32,
    ) -> Self {
        let same = |a: &EpisodeRecord, b: &EpisodeRecord| a.outcome == b.outcome;
        Self {
            scenario,
            episodes: dds.len(),
            dds: metrics(dds, v_max),
            in_process: metrics(in_process, v_max),
            eval: compute(eval, v_max),
            same_outcome_as_in_process: dds.iter().zip(in_process).filter(|(a, b)| same(&a.record, &b.record)).count(),
            identical_to_in_process: dds
                .iter()
                .zip(in_process)
                .filter(|(a, b)| same(&a.record, &b.record) && a.record.steps == b.record.steps)
                .count(),
            same_outcome_as_eval: dds.iter().zip(eval).filter(|(a, b)| same(&a.record, b)).count(),
        }
    }
}

/// A fixed-width table: one row per scenario and way of running.
pub fn table(rows: &[ScenarioComparison]) -> String {
    let mut s = String::from("scenario  run         episodes    SR     CR   timeout   SPL    SCT\n");
    let pct = |x: f64| 100.0 * x;
    for r in rows {
        for (name, m) in [("DDS", &r.dds), ("in-process", &r.in_process), ("eval", &r.eval)] {
            s += &format!(
                "{:<9} {:<11} {:>8}  {:5.1}% {:5.1}%  {:5.1}%   {:.3}  {:.3}\n",
                r.scenario.name(),
                name,
                m.episodes,
                pct(m.sr),
                pct(m.cr),
                pct(m.timeout),
                m.spl,
                m.sct
            );
        }
    }
    s
}

/// Draw every run's world with the robot's trajectory (green success, red collision, orange timeout) and the
/// dynamic obstacles' trails (dashed), `cols` panels per row.
pub fn draw_episodes(path: &Path, runs: &[EpisodeRun], cols: usize) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let panels: Vec<_> = runs
        .iter()
        .map(|r| {
            let mut traces: Vec<Trace> =
                r.dynamic.iter().map(|p| Trace { points: p.clone(), outcome: None, dashed: true }).collect();
            traces.push(Trace { points: r.trajectory.clone(), outcome: Some(r.record.outcome), dashed: false });
            (&r.world, SceneDrawing { rays: None, traces })
        })
        .collect();
    render_grid_svg(path, &panels, cols, 240)
}
