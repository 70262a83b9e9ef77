//! The study's report: `OUT/README.md` with Tables II–VI beside the paper's numbers, the pooled comparison,
//! per-run training diagnostics, the baseline rows, Fig. 4 (training curves) and Fig. 5 (trajectories).

use super::{collect, no_traps, Method, RunResult, RunSpec, Spec};
use crate::eval::{evaluate_file, metrics::Metrics, EvalOptions};
use crate::rl::train::files;
use crate::sim::Scenario;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's numbers (Tables II–VI): `(table, row label, SR %, CR %, SPL, SCT)`.
const PAPER: &[(&str, &str, f64, f64, f64, f64)] = &[
    ("II", "PPO", 57.0, 15.5, 0.035, 0.081),
    ("II", "PPO+SIL", 62.5, 22.0, 0.038, 0.087),
    ("II", "Ours (DFPS-Nav)", 92.0, 7.5, 0.023, 0.080),
    ("III", "PPO", 53.0, 12.0, 0.038, 0.081),
    ("III", "PPO+SIL", 53.0, 12.0, 0.038, 0.079),
    ("III", "Ours (DFPS-Nav)", 80.0, 14.5, 0.028, 0.081),
    ("IV", "5", 88.0, 7.5, 0.023, 0.077),
    ("IV", "10", 80.0, 11.5, 0.026, 0.082),
    ("IV", "15", 81.0, 11.5, 0.022, 0.076),
    ("IV", "20", 80.5, 13.0, 0.023, 0.075),
    ("V", "PPO", 57.0, 15.5, 0.035, 0.081),
    ("V", "Ours (w/o PSIL)", 84.0, 10.5, 0.025, 0.079),
    ("V", "Ours (w/o FAL)", 80.0, 11.5, 0.026, 0.082),
    ("V", "Ours (DFPS-Nav)", 92.0, 7.5, 0.023, 0.080),
    ("VI", "PPO", 53.0, 12.0, 0.038, 0.081),
    ("VI", "Ours (w/o PSIL)", 56.5, 12.0, 0.037, 0.079),
    ("VI", "Ours (w/o FAL)", 66.0, 13.0, 0.034, 0.081),
    ("VI", "Ours (DFPS-Nav)", 80.0, 14.5, 0.028, 0.081),
];

/// A table row: its label and which runs it averages.
type Row = (String, Box<dyn Fn(&RunSpec) -> bool>);

/// One table: title, training scenario, which runs make its rows (row label, filter), and the first column.
struct TableDef {
    id: &'static str,
    title: &'static str,
    scenario: Scenario,
    rows: Vec<Row>,
    first_col: &'static str,
}

fn tables() -> Vec<TableDef> {
    use Method::*;
    let main = |m: Method| -> Row {
        (m.label().to_string(), Box::new(move |r: &RunSpec| r.method == m && r.seg_len.is_none()))
    };
    let by_method: [(&'static str, &'static str, Scenario, &[Method], &'static str); 4] = [
        ("II", "Performance comparison in static environments", Scenario::Static, &[Ppo, PpoSil, Dfps], "Benchmarks"),
        (
            "III",
            "Performance comparison in dynamic environments",
            Scenario::Dynamic,
            &[Ppo, PpoSil, Dfps],
            "Benchmarks",
        ),
        ("V", "Ablation of DFPS-Nav components, static", Scenario::Static, &[Ppo, PpoFal, PpoPsil, Dfps], "Modules"),
        ("VI", "Ablation of DFPS-Nav components, dynamic", Scenario::Dynamic, &[Ppo, PpoFal, PpoPsil, Dfps], "Modules"),
    ];
    let mut v: Vec<TableDef> = by_method
        .into_iter()
        .map(|(id, title, scenario, methods, first_col)| TableDef {
            id,
            title,
            scenario,
            rows: methods.iter().map(|&m| main(m)).collect(),
            first_col,
        })
        .collect();
    // Table IV between III and V, as in the paper: the main DFPS-Nav run is the segment-length-10 row.
    v.insert(
        2,
        TableDef {
            id: "IV",
            title: "FAL segment length (DFPS-Nav, static)",
            scenario: Scenario::Static,
            rows: [5usize, 10, 15, 20]
                .into_iter()
                .map(|k| -> Row {
                    (k.to_string(), Box::new(move |r: &RunSpec| r.method == Dfps && r.seg_len.unwrap_or(10) == k))
                })
                .collect(),
            first_col: "Seg Len.",
        },
    );
    v
}

/// Mean of a metric over runs.
fn mean(rs: &[&RunResult], sc: &str, f: impl Fn(&Metrics) -> f64) -> Option<f64> {
    let v: Vec<f64> = rs.iter().filter_map(|r| r.eval.get(sc)).map(f).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn cell_pct(x: Option<f64>) -> String {
    x.map_or("—".into(), |x| format!("{:.1}%", 100.0 * x))
}

fn cell_3(x: Option<f64>) -> String {
    x.map_or("—".into(), |x| format!("{x:.3}"))
}

/// The first and last logged row of a run's `metrics.csv`, by column: the per-module diagnostics (entropy,
/// buffer fills, FAL's imitate/avoid weight fractions) the report sets beside the evaluation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainDiag {
    /// First iteration's values.
    pub first: BTreeMap<String, f64>,
    /// Last iteration's values.
    pub last: BTreeMap<String, f64>,
}

impl TrainDiag {
    /// Parse a `metrics.csv` (header + rows); `None` without at least one row.
    pub fn parse(csv: &str) -> Option<TrainDiag> {
        let t = crate::rl::metrics_csv::MetricsCsv::parse(csv).ok()?;
        Some(TrainDiag { first: t.row(0)?, last: t.row(t.len().checked_sub(1)?)? })
    }
}

/// Pooled SR over runs: successes and episodes (SR × episodes, rounded, summed) and their 95 % Wilson interval.
fn pooled_sr(rs: &[&RunResult], sc: &str) -> Option<(usize, usize, [f64; 2])> {
    let ms: Vec<&Metrics> = rs.iter().filter_map(|r| r.eval.get(sc)).collect();
    (!ms.is_empty()).then(|| {
        let (k, n) =
            ms.iter().fold((0, 0), |(k, n), m| (k + (m.sr * m.episodes as f64).round() as usize, n + m.episodes));
        (k, n, crate::eval::metrics::wilson_interval(k, n))
    })
}

/// The question in one line per scenario: does DFPS-Nav beat PPO by more than the intervals overlap?
fn comparison_markdown(results: &[RunResult]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "## DFPS-Nav vs PPO\n");
    let _ = writeln!(
        md,
        "Episodes pooled over the seeds (200 per seed), SR with its 95 % Wilson interval. A difference counts only \
         when the intervals do not overlap.\n"
    );
    let _ = writeln!(md, "| scenario | PPO SR [95 % CI] | DFPS-Nav SR [95 % CI] | verdict |");
    let _ = writeln!(md, "|---|---|---|---|");
    for sc in [Scenario::Static, Scenario::Dynamic] {
        let pick = |m: Method| -> Vec<&RunResult> {
            results.iter().filter(|r| r.run.scenario == sc && r.run.method == m && r.run.seg_len.is_none()).collect()
        };
        let name = sc.name();
        let cell = |p: Option<(usize, usize, [f64; 2])>| {
            p.map_or("not run yet".to_string(), |(k, n, ci)| {
                format!("{:.1}% [{:.1}, {:.1}] ({k}/{n})", 100.0 * k as f64 / n as f64, 100.0 * ci[0], 100.0 * ci[1])
            })
        };
        let (ppo, dfps) = (pooled_sr(&pick(Method::Ppo), name), pooled_sr(&pick(Method::Dfps), name));
        let verdict = match (ppo, dfps) {
            (Some((.., cp)), Some((.., cd))) => {
                if cd[0] > cp[1] {
                    "DFPS-Nav beats PPO beyond the interval overlap"
                } else if cp[0] > cd[1] {
                    "PPO beats DFPS-Nav beyond the interval overlap"
                } else {
                    "the intervals overlap: no difference shown at this budget"
                }
            }
            _ => "—",
        };
        let _ = writeln!(md, "| {name} | {} | {} | {verdict} |", cell(ppo), cell(dfps));
    }
    md
}

/// Per-run training diagnostics: the stochastic policy's success during training next to the deterministic
/// evaluation, entropy at start and end, and what PSIL, FAL and SIL held and weighted at the end.
fn diagnostics_markdown(results: &[RunResult], diags: &BTreeMap<String, TrainDiag>) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "## Per-module diagnostics (last training iteration)\n");
    let _ = writeln!(
        md,
        "Train SR/CR: the rolling window of training episodes (stochastic policy, last iteration). Eval SR: the \
         deterministic policy on the evaluation set. Entropy: of the Gaussian policy, first → last iteration. \
         Fills are samples held. FAL imitate / avoid: the share of FAL's last draw (from failed trajectories) \
         that carries an imitation weight (a rising-trend segment, Eq. 4–5) or an avoidance weight (a falling one).\n"
    );
    let _ = writeln!(
        md,
        "| run | train SR | train CR | eval SR | entropy | PSIL fill | FAL fill | FAL imitate / avoid | SIL fill |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    let pct = |x: Option<&f64>| x.map_or("—".to_string(), |x| format!("{:.1}%", 100.0 * x));
    let num = |x: Option<&f64>| x.map_or("—".to_string(), |x| format!("{x:.0}"));
    for r in results {
        let Some(d) = diags.get(&r.run.name) else { continue };
        let l = &d.last;
        let fal = match (l.get("fal_imitate_frac"), l.get("fal_avoid_frac")) {
            (Some(i), Some(a)) => format!("{:.1}% / {:.1}%", 100.0 * i, 100.0 * a),
            _ => "—".to_string(),
        };
        let ent = match (d.first.get("entropy"), l.get("entropy")) {
            (Some(a), Some(b)) => format!("{a:.2} → {b:.2}"),
            _ => "—".to_string(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {ent} | {} | {} | {fal} | {} |",
            r.run.name,
            pct(l.get("success_rate")),
            pct(l.get("collision_rate")),
            pct(r.eval.get(r.run.scenario.name()).map(|m| &m.sr)),
            num(l.get("psil_fill")),
            num(l.get("fal_fill")),
            num(l.get("sil_fill")),
        );
    }
    md
}

/// A controller evaluated beside the study's methods (`results/baselines/`, issue #33): its metrics per
/// scenario name, as `dfps-nav eval --json` wrote them.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineRow {
    /// The row's label in Tables II/III.
    pub label: String,
    /// Metrics by scenario name (`static`, `static-noh`, …).
    pub metrics: BTreeMap<String, Metrics>,
}

/// The episode sets a baseline is evaluated on: the four scenario families and the empty map
/// (`configs/sim/empty.toml`).
const BASELINE_SETS: [&str; 5] = ["static", "dynamic", "static-noh", "dynamic-noh", "empty"];

/// The baseline rows of `OUT/baselines/json/` (written by `results/baselines/run.sh`); rows without files are
/// left out.
pub fn load_baselines(out: &Path) -> Vec<BaselineRow> {
    let rows = [
        ("oracle", "oracle (privileged baseline: exact geometry, discs' future)"),
        ("mppi-direct", "MPPI (baseline on the policy's inputs)"),
        ("mppi-plan", "MPPI, plan goals (baseline following the A* plan)"),
    ];
    rows.iter()
        .filter_map(|(file, label)| {
            let metrics: BTreeMap<String, Metrics> = BASELINE_SETS
                .iter()
                .filter_map(|sc| {
                    let text = std::fs::read_to_string(out.join(format!("baselines/json/{file}.{sc}.json"))).ok()?;
                    Some((sc.to_string(), serde_json::from_str(&text).ok()?))
                })
                .collect();
            (!metrics.is_empty()).then(|| BaselineRow { label: label.to_string(), metrics })
        })
        .collect()
}

/// The report's Markdown, from the results and training diagnostics on disk (pure; used by tests).
pub fn report_markdown(
    spec: &Spec,
    results: &[RunResult],
    diags: &BTreeMap<String, TrainDiag>,
    baselines: &[BaselineRow],
    machine: &str,
) -> String {
    let mut md = String::new();
    let total_wall = results.iter().fold(0.0, |acc, r| acc + r.wall_s);
    let _ = writeln!(md, "# Results: the paper's Tables II–VI and Figs. 4–5 on our simulator\n");
    let _ = writeln!(
        md,
        "Produced by `dfps-nav experiment {}` (rerun it to resume; `--report-only` redraws this page). \
         {} of {} runs finished.\n",
        spec.path.display(),
        results.len(),
        spec.runs.len()
    );
    let _ = writeln!(
        md,
        "- Budget: **{} env steps per run** (the paper: 1.2×10⁸), every run the same; overrides for all runs: `{}`.\n\
         - Evaluation: {} episodes per scenario, seed {} (worlds never used in training), deterministic policy \
         (the Gaussian mean) loaded from each run's exported `policy.safetensors`.\n\
         - Training wall time of the finished runs: {:.1} h in all, on {machine}.\n\
         - 200 episodes give a 95 % interval of ± 4–7 points on SR and CR: differences smaller than that are \
         not findings. Our SPL/SCT are computed exactly as the paper defines them (`src/eval/metrics.rs`). The \
         paper prints SPL ≈ 0.02–0.07 next to SR 53–92 %; by its own definition that would need successful paths \
         some 10–40× longer than the straight line, so its numbers are not comparable with ours, and we do not \
         adjust ours to match.\n",
        spec.steps,
        spec.set.join(" "),
        spec.eval_episodes,
        spec.eval_seed,
        total_wall / 3600.0
    );
    for t in tables() {
        let sc = t.scenario.name();
        let noh = no_traps(t.scenario).name();
        let _ = writeln!(md, "## Table {}: {}\n", t.id, t.title);
        let _ = writeln!(
            md,
            "| {} | seeds | SR | CR | SPL | SCT | SR † (no traps) | CR † | paper SR | paper CR | paper SPL | paper SCT |",
            t.first_col
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
        for (label, pick) in &t.rows {
            let rs: Vec<&RunResult> = results.iter().filter(|r| r.run.scenario == t.scenario && pick(&r.run)).collect();
            let seeds = if rs.is_empty() {
                "not run yet".to_string()
            } else {
                rs.iter()
                    .map(|r| {
                        let sr = r.eval.get(sc).map_or(f64::NAN, |m| m.sr);
                        format!("{} ({:.1}%)", r.run.seed, 100.0 * sr)
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            let paper = PAPER.iter().find(|p| p.0 == t.id && p.1 == label.as_str());
            let (psr, pcr, pspl, psct) = paper.map_or(("—".into(), "—".into(), "—".into(), "—".into()), |p| {
                (format!("{}%", p.2), format!("{}%", p.3), format!("{:.3}", p.4), format!("{:.3}", p.5))
            });
            let _ = writeln!(
                md,
                "| {label} | {seeds} | {} | {} | {} | {} | {} | {} | {psr} | {pcr} | {pspl} | {psct} |",
                cell_pct(mean(&rs, sc, |m| m.sr)),
                cell_pct(mean(&rs, sc, |m| m.cr)),
                cell_3(mean(&rs, sc, |m| m.spl)),
                cell_3(mean(&rs, sc, |m| m.sct)),
                cell_pct(mean(&rs, noh, |m| m.sr)),
                cell_pct(mean(&rs, noh, |m| m.cr)),
            );
        }
        // Baselines go beside the methods of Tables II and III only (the ablation tables compare variants).
        let tables_2_3 = matches!(t.id, "II" | "III");
        for b in baselines.iter().filter(|_| tables_2_3) {
            let (m, m_noh) = (b.metrics.get(sc), b.metrics.get(noh));
            let episodes = m.map_or(0, |m| m.episodes);
            let _ = writeln!(
                md,
                "| {} | {episodes} episodes, seed 777 | {} | {} | {} | {} | {} | {} | — | — | — | — |",
                b.label,
                cell_pct(m.map(|m| m.sr)),
                cell_pct(m.map(|m| m.cr)),
                cell_3(m.map(|m| m.spl)),
                cell_3(m.map(|m| m.sct)),
                cell_pct(m_noh.map(|m| m.sr)),
                cell_pct(m_noh.map(|m| m.cr)),
            );
        }
        let _ = writeln!(md, "\nSR/CR/SPL/SCT: mean over the seeds listed (each seed's SR in brackets).\n");
        if tables_2_3 && !baselines.is_empty() {
            let _ = writeln!(
                md,
                "The baseline rows are not trained: `dfps-nav eval --controller oracle|mppi` on the episodes named \
                 (`results/baselines/README.md`, `docs/baselines.md`).\n"
            );
        }
    }
    if !baselines.is_empty() {
        let _ = writeln!(md, "## Baselines: SR and CR with 95 % Wilson intervals\n");
        let _ = writeln!(md, "| baseline | {} |", BASELINE_SETS.join(" | "));
        let _ = writeln!(md, "|---{}|", "|---".repeat(BASELINE_SETS.len()));
        for b in baselines {
            let cells: Vec<String> = BASELINE_SETS
                .iter()
                .map(|sc| {
                    b.metrics.get(*sc).map_or("—".into(), |m| {
                        format!(
                            "{:.1}% [{:.1}, {:.1}] / {:.1}% [{:.1}, {:.1}]",
                            100.0 * m.sr,
                            100.0 * m.sr_ci[0],
                            100.0 * m.sr_ci[1],
                            100.0 * m.cr,
                            100.0 * m.cr_ci[0],
                            100.0 * m.cr_ci[1]
                        )
                    })
                })
                .collect();
            let _ = writeln!(md, "| {} | {} |", b.label, cells.join(" | "));
        }
        let _ = writeln!(
            md,
            "\nSR / CR over the episodes of Tables II/III's baseline rows; `empty` is `configs/sim/empty.toml`. The \
             figure of SR against a decision's cost: `baselines/sr_vs_decision.svg`.\n"
        );
    }
    md.push_str(&comparison_markdown(results));
    md.push('\n');
    md.push_str(&diagnostics_markdown(results, diags));
    md.push('\n');
    let _ = writeln!(md, "## Fig. 4: training curves\n");
    for sc in ["static", "dynamic"] {
        let _ = writeln!(md, "![Fig. 4, {sc}](fig4_{sc}.svg)\n");
    }
    let _ = writeln!(
        md,
        "Mean return, policy entropy, success and collision rate (rolling window of training episodes) per \
         method, first seed of each.\n"
    );
    let _ = writeln!(md, "## Fig. 5: trajectories\n");
    let _ = writeln!(
        md,
        "Episodes of the evaluation set driven by the DFPS-Nav models (first seed): `fig5_static/` and \
         `fig5_dynamic/`, successes and failures, dynamic obstacles' paths dashed.\n"
    );
    for sc in ["static", "dynamic"] {
        let _ = writeln!(md, "- [{sc}](fig5_{sc}/)");
    }
    md
}

/// This machine, as a run records it (`RunResult::machine`).
pub(crate) fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let n = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{n} cores of {cpu}, no GPU")
}

/// The machines the runs were trained on, as they recorded them (distinct, in run order), never the machine
/// writing the report.
fn machines(results: &[RunResult]) -> String {
    let mut seen: Vec<&str> = Vec::new();
    for m in results.iter().map(|r| r.machine.as_deref().unwrap_or("a machine the result does not name")) {
        if !seen.contains(&m) {
            seen.push(m);
        }
    }
    if seen.is_empty() {
        "no machine yet".into()
    } else {
        seen.join("; ")
    }
}

/// Rewrite `OUT/README.md`, Fig. 4 and Fig. 5 from the results on disk.
pub fn write_report(spec: &Spec) -> Result<(), String> {
    let results = collect(spec);
    std::fs::create_dir_all(&spec.out).map_err(|e| format!("{}: {e}", spec.out.display()))?;
    let diags: BTreeMap<String, TrainDiag> = results
        .iter()
        .filter_map(|r| {
            let csv = std::fs::read_to_string(spec.run_dir(&r.run).join(files::METRICS)).ok()?;
            Some((r.run.name.clone(), TrainDiag::parse(&csv)?))
        })
        .collect();
    let mut md = report_markdown(spec, &results, &diags, &load_baselines(&spec.out), &machines(&results));
    if spec.out.join("FINDINGS.md").exists() {
        md.push_str("\nWhat these numbers show, and why (written by hand): [FINDINGS.md](FINDINGS.md).\n");
    }
    crate::model::atomic_write(&spec.out.join("README.md"), md.as_bytes())
        .map_err(|e| format!("{}: {e}", spec.out.display()))?;
    for sc in [Scenario::Static, Scenario::Dynamic] {
        // Fig. 4: the first seed of every main method on this scenario.
        let mut firsts: BTreeMap<Method, PathBuf> = BTreeMap::new();
        for r in results.iter().filter(|r| r.run.scenario == sc && r.run.seg_len.is_none()) {
            firsts.entry(r.run.method).or_insert_with(|| spec.run_dir(&r.run));
        }
        if !firsts.is_empty() {
            let dirs: Vec<PathBuf> = firsts.into_values().collect();
            crate::rl::plot::plot_runs(&dirs, &spec.out.join(format!("fig4_{}.svg", sc.name())))
                .map_err(|e| e.to_string())?;
        }
        // Fig. 5: the first DFPS-Nav model's evaluation episodes.
        if let Some(r) =
            results.iter().find(|r| r.run.scenario == sc && r.run.method == Method::Dfps && r.run.seg_len.is_none())
        {
            let eo = EvalOptions {
                scenario: sc,
                episodes: 20,
                seed: spec.eval_seed,
                render_dir: Some(spec.out.join(format!("fig5_{}", sc.name()))),
                ..Default::default()
            };
            evaluate_file(&spec.run_dir(&r.run).join(files::POLICY), &eo).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::tests::spec;

    fn metrics(sr: f64) -> Metrics {
        Metrics {
            sr,
            cr: 1.0 - sr,
            timeout: 0.0,
            spl: 0.5 * sr,
            sct: 0.4 * sr,
            sr_ci: [0.0, 1.0],
            cr_ci: [0.0, 1.0],
            episodes: 200,
            mean_path_length: 1.0,
            mean_time_s: 10.0,
        }
    }

    #[test]
    fn report_averages_seeds_and_places_rows() {
        let s = spec(
            "[[run]]\nname = \"p1\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n\
             [[run]]\nname = \"p2\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 2\n\
             [[run]]\nname = \"d5\"\nmethod = \"dfps\"\nscenario = \"static\"\nseed = 1\nseg_len = 5\n",
        );
        let res = |i: usize, sr: f64| RunResult {
            run: s.runs[i].clone(),
            env_steps: 10,
            wall_s: 1800.0,
            eval: [("static".to_string(), metrics(sr)), ("static-noh".to_string(), metrics(sr / 2.0))].into(),
            machine: None,
        };
        let diag = TrainDiag::parse(
            "iteration,entropy,success_rate,fal_imitate_frac,fal_avoid_frac\n1,0.8,0.1,0.2,0.8\n2,0.7,0.3,0.25,0.75\n",
        )
        .unwrap();
        assert_eq!(diag.first["entropy"], 0.8);
        assert_eq!(diag.last["success_rate"], 0.3);
        let diags = [("d5".to_string(), diag)].into();
        let md = report_markdown(&s, &[res(0, 0.5), res(1, 0.7), res(2, 0.9)], &diags, &[], "test machine");
        // PPO in Table II: mean of 50 % and 70 %, seeds listed, † column from static-noh, paper beside it.
        assert!(
            md.contains("| PPO | 1 (50.0%), 2 (70.0%) | 60.0% | 40.0% | 0.300 | 0.240 | 30.0% | 70.0% | 57% | 15.5% |"),
            "{md}"
        );
        // The seg-5 DFPS run is in Table IV only, not a DFPS-Nav row of Table II.
        assert!(md.contains("| 5 | 1 (90.0%) | 90.0% |"), "{md}");
        assert!(md.contains("| Ours (DFPS-Nav) | not run yet | — |"), "{md}");
        assert!(md.contains("3 of 3 runs finished") && md.contains("1.5 h") && md.contains("test machine"));
        // Diagnostics: the last row, the entropy's first → last, FAL's weight split.
        assert!(md.contains("| d5 | 30.0% | — | 90.0% | 0.80 → 0.70 | — | — | 25.0% / 75.0% | — |"), "{md}");
        // No main DFPS-Nav run on static: no verdict yet; PPO pooled over its two seeds (100 + 140 of 400).
        assert!(md.contains("| static | 60.0% [55.1, 64.7] (240/400) | not run yet | — |"), "{md}");

        // A baseline row sits in the table of its scenario, its † column from the no-trap family, no paper figure.
        let oracle = BaselineRow {
            label: "oracle".into(),
            metrics: [("static".to_string(), metrics(0.99)), ("static-noh".to_string(), metrics(0.995))].into(),
        };
        let md = report_markdown(&s, &[res(0, 0.5)], &diags, &[oracle], "test machine");
        assert!(md.contains("| oracle | 200 episodes, seed 777 | 99.0% | 1.0% |"), "{md}");
        assert!(md.contains("| 99.5% | 0.5% | — | — | — | — |"), "{md}");
        assert!(md.contains("The baseline rows are not trained"), "{md}");
        assert!(md.contains("| oracle | 99.0% [0.0, 100.0] / 1.0% [0.0, 100.0] | — |"), "{md}");
    }

    #[test]
    fn comparison_needs_intervals_apart() {
        let s = spec(
            "[[run]]\nname = \"p\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n\
             [[run]]\nname = \"d\"\nmethod = \"dfps\"\nscenario = \"static\"\nseed = 1\n",
        );
        let res = |i: usize, sr: f64| RunResult {
            run: s.runs[i].clone(),
            env_steps: 10,
            wall_s: 1.0,
            eval: [("static".to_string(), Metrics { episodes: 200, ..metrics(sr) })].into(),
            machine: None,
        };
        // 20 % vs 30 % of 200: intervals [15.1, 26.0] and [24.1, 36.7] overlap.
        assert!(comparison_markdown(&[res(0, 0.2), res(1, 0.3)]).contains("the intervals overlap"));
        // 20 % vs 40 %: apart.
        assert!(comparison_markdown(&[res(0, 0.2), res(1, 0.4)]).contains("DFPS-Nav beats PPO beyond"));
        assert!(comparison_markdown(&[res(0, 0.4), res(1, 0.2)]).contains("PPO beats DFPS-Nav beyond"));
    }
}
