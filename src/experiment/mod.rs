//! `dfps-nav experiment SPEC`: a whole study (the paper's Section IV-B/C) from one TOML file, resumable.
//!
//! A spec lists training runs (method × scenario × seed, plus the FAL segment-length sweep) with one env-step
//! budget and one evaluation protocol. Each run trains into `OUT/runs/NAME` through the same code as
//! `dfps-nav train` (so an interrupted run resumes from its checkpoint), exports its policy, and is evaluated
//! from that file on its own scenario and on the trap-free variant (the paper's † rows); the result is
//! `OUT/runs/NAME/result.json`. A run with a result is never redone, so rerunning the command after Ctrl-C,
//! or in a later session, continues where the study stopped. After every run the report is rewritten:
//! `OUT/README.md` with Tables II–VI next to the paper's numbers, Fig. 4 (training curves per method) and
//! Fig. 5 (trajectories of the DFPS-Nav models).

pub mod report;
pub mod slurm;

use crate::eval::{evaluate_file, metrics::Metrics, EvalOptions};
use crate::rl::train::{files, TrainOptions};
use crate::sim::Scenario;
pub use report::{load_baselines, report_markdown, write_report, BaselineRow, TrainDiag};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The training recipes the paper compares (Tables II–VI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// PPO (the paper's reference \[8\]).
    Ppo,
    /// PPO + SIL (the paper's reference \[9\]).
    PpoSil,
    /// PPO + PSIL: DFPS-Nav without FAL.
    PpoPsil,
    /// PPO + FAL: DFPS-Nav without PSIL.
    PpoFal,
    /// DFPS-Nav (PSIL + FAL).
    Dfps,
}

impl Method {
    /// Row label in the paper's tables.
    pub fn label(self) -> &'static str {
        match self {
            Method::Ppo => "PPO",
            Method::PpoSil => "PPO+SIL",
            Method::PpoPsil => "Ours (w/o FAL)",
            Method::PpoFal => "Ours (w/o PSIL)",
            Method::Dfps => "Ours (DFPS-Nav)",
        }
    }

    /// The config file of this recipe.
    pub fn default_config(self) -> PathBuf {
        PathBuf::from(match self {
            Method::Ppo => "configs/ppo.toml",
            Method::PpoSil => "configs/ppo_sil.toml",
            Method::PpoPsil => "configs/ppo_psil.toml",
            Method::PpoFal => "configs/ppo_fal.toml",
            Method::Dfps => "configs/dfps.toml",
        })
    }
}

/// One training run of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Directory name under `OUT/runs/` (unique).
    pub name: String,
    /// Recipe.
    pub method: Method,
    /// Training (and evaluation) scenario: `static` or `dynamic`.
    pub scenario: Scenario,
    /// Training seed.
    pub seed: u64,
    /// FAL segment length for the Table IV sweep (`fal_segment_len`); rows of Tables II/III/V/VI leave it out.
    #[serde(default)]
    pub seg_len: Option<usize>,
    /// Config file; default: the method's (`configs/<method>.toml`).
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// `--set` overrides for this run only, after the study's.
    #[serde(default)]
    pub set: Vec<String>,
}

/// A study: shared budget, overrides and evaluation protocol, and its runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// Output directory (`runs/`, `README.md`, figures).
    pub out: PathBuf,
    /// Env steps per run (equal for every run).
    pub steps: u64,
    /// Evaluation episodes per scenario (paper: 200).
    pub eval_episodes: usize,
    /// Seed of the evaluation episode set (never a training world).
    pub eval_seed: u64,
    /// `--set` overrides applied to every run (before the run's own).
    #[serde(default)]
    pub set: Vec<String>,
    /// The runs, in the order they are trained.
    #[serde(rename = "run")]
    pub runs: Vec<RunSpec>,
    /// The file this spec was read from (for the report).
    #[serde(skip)]
    pub path: PathBuf,
}

impl Spec {
    /// Read and check a spec file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut spec: Spec = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        spec.path = path.to_path_buf();
        spec.validate().map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(spec)
    }

    fn validate(&self) -> Result<(), String> {
        if self.runs.is_empty() || self.steps == 0 || self.eval_episodes == 0 {
            return Err("a study needs at least one [[run]], steps > 0 and eval_episodes > 0".into());
        }
        let mut seen = std::collections::BTreeSet::new();
        for r in &self.runs {
            if !seen.insert(&r.name) {
                return Err(format!("run name {:?} appears twice; names are directories and must be unique", r.name));
            }
            if r.name.is_empty() || r.name.contains(['/', '\\']) || r.name.starts_with('.') {
                return Err(format!("run name {:?} must be a plain directory name", r.name));
            }
            if !matches!(r.scenario, Scenario::Static | Scenario::Dynamic) {
                return Err(format!("run {}: train on static or dynamic (the -noh variants are evaluated)", r.name));
            }
        }
        Ok(())
    }

    /// Directory of run `r`.
    pub fn run_dir(&self, r: &RunSpec) -> PathBuf {
        self.out.join("runs").join(&r.name)
    }
}

/// What a finished run produced (`OUT/runs/NAME/result.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The run as specified.
    pub run: RunSpec,
    /// Env steps trained.
    pub env_steps: u64,
    /// Training wall time (s, all sessions).
    pub wall_s: f64,
    /// Evaluation per scenario name (`static` and `static-noh`, or `dynamic` and `dynamic-noh`).
    pub eval: BTreeMap<String, Metrics>,
    /// The machine that trained it (`N cores of CPU, no GPU`), for the report: so `--report-only` on another
    /// machine, or a cluster's, writes the same report. Absent in results written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub machine: Option<String>,
}

/// How much of a study to do now.
#[derive(Debug, Clone, Default)]
pub struct StudyOptions {
    /// Only these run names (empty: all).
    pub only: Vec<String>,
    /// Stop after training this many runs in this invocation.
    pub max_runs: Option<usize>,
    /// Rewrite the report from the results on disk without training.
    pub report_only: bool,
    /// Progress bars.
    pub progress: bool,
}

/// The trap-free variant of a training scenario (the paper's † rows).
pub(crate) fn no_traps(s: Scenario) -> Scenario {
    match s {
        Scenario::Static | Scenario::StaticNoH => Scenario::StaticNoH,
        Scenario::Dynamic | Scenario::DynamicNoH => Scenario::DynamicNoH,
    }
}

pub(crate) fn read_result(path: &Path) -> Option<RunResult> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Train, export and evaluate the runs of `spec` that have no result yet, then rewrite the report. Returns
/// the results on disk (finished runs only) and whether every run of the spec has one.
pub fn run_study(spec: &Spec, opts: &StudyOptions) -> Result<(Vec<RunResult>, bool), String> {
    let mut trained = 0usize;
    for r in &spec.runs {
        if opts.report_only || (!opts.only.is_empty() && !opts.only.contains(&r.name)) {
            continue;
        }
        if read_result(&spec.run_dir(r).join("result.json")).is_some() {
            continue;
        }
        if opts.max_runs.is_some_and(|m| trained >= m) {
            break;
        }
        match run_one(spec, r, opts.progress) {
            Ok(_) => {}
            Err(RunError::Interrupted(e)) => {
                // Ctrl-C: the checkpoint is on disk; the report still shows what is finished.
                write_report(spec)?;
                return Err(e);
            }
            Err(RunError::Failed(e)) => return Err(e),
        }
        trained += 1;
        write_report(spec)?;
    }
    write_report(spec)?;
    let results = collect(spec);
    let complete = results.len() == spec.runs.len();
    Ok((results, complete))
}

/// Why a run did not finish ([`run_single`], [`run_study`]).
#[derive(Debug)]
pub enum RunError {
    /// Stopped (Ctrl-C, a job's time limit) with the checkpoint on disk: the same command resumes it.
    Interrupted(String),
    /// Training or evaluation failed.
    Failed(String),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Interrupted(e) | RunError::Failed(e) => f.write_str(e),
        }
    }
}

/// The run `selector` names: its name, or its 0-based position in the spec (a Slurm array index).
pub fn find_run<'a>(spec: &'a Spec, selector: &RunSelector) -> Result<&'a RunSpec, String> {
    match selector {
        RunSelector::Name(n) => spec.runs.iter().find(|r| &r.name == n).ok_or_else(|| {
            let names: Vec<&str> = spec.runs.iter().map(|r| r.name.as_str()).collect();
            format!("no run named {n:?} in {}; its runs: {}", spec.path.display(), names.join(", "))
        }),
        RunSelector::Index(i) => spec.runs.get(*i).ok_or_else(|| {
            format!("run index {i} is past the last run of {} (0..={})", spec.path.display(), spec.runs.len() - 1)
        }),
    }
}

/// How `dfps-nav experiment --run` / `--run-index` names one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunSelector {
    /// By name.
    Name(String),
    /// By position in the spec, from 0.
    Index(usize),
}

/// Train and evaluate one run of `spec` alone, as one task of a cluster job does (`dfps-nav experiment SPEC
/// --run NAME`): no report is written, since other tasks may be finishing runs at the same moment (gather them
/// with `--report-only`). A run with a result is left alone and returned; one with a checkpoint resumes.
pub fn run_single(spec: &Spec, selector: &RunSelector, progress: bool) -> Result<RunResult, RunError> {
    let r = find_run(spec, selector).map_err(RunError::Failed)?;
    if let Some(done) = read_result(&spec.run_dir(r).join("result.json")) {
        eprintln!("experiment: run {} is finished already ({})", r.name, spec.run_dir(r).join("result.json").display());
        return Ok(done);
    }
    run_one(spec, r, progress)
}

/// Train (or resume), export and evaluate run `r`, and write its `result.json` atomically.
fn run_one(spec: &Spec, r: &RunSpec, progress: bool) -> Result<RunResult, RunError> {
    let dir = spec.run_dir(r);
    eprintln!("experiment: run {} ({} on {}, seed {})", r.name, r.method.label(), r.scenario, r.seed);
    let mut overrides = spec.set.clone();
    overrides.extend(r.set.iter().cloned());
    overrides.push(format!("scenario=\"{}\"", r.scenario.name()));
    if let Some(k) = r.seg_len {
        overrides.push(format!("fal_segment_len={k}"));
    }
    // A run with a checkpoint resumes under the config stored in it (the same spec wrote it).
    let resume = dir.join(files::CHECKPOINT).exists();
    let topts = TrainOptions {
        config: r.config.clone().unwrap_or_else(|| r.method.default_config()),
        out: dir.clone(),
        seed: (!resume).then_some(r.seed),
        steps: Some(spec.steps),
        init_from: None,
        resume,
        overrides: if resume { Vec::new() } else { overrides },
        progress,
    };
    let modules =
        |c: &crate::rl::config::TrainConfig| crate::rl::psil::experience_modules(c).map_err(|e| e.to_string());
    let t = crate::rl::train::run(&topts, &modules).map_err(|e| RunError::Failed(format!("run {}: {e}", r.name)))?;
    if t.env_steps < spec.steps {
        return Err(RunError::Interrupted(format!(
            "interrupted in run {} at {} of {} env steps; run the same command again to resume",
            r.name, t.env_steps, spec.steps
        )));
    }
    let mut eval = BTreeMap::new();
    for sc in [r.scenario, no_traps(r.scenario)] {
        let eo = EvalOptions {
            scenario: sc,
            episodes: spec.eval_episodes,
            seed: spec.eval_seed,
            progress,
            ..Default::default()
        };
        let rep = evaluate_file(&dir.join(files::POLICY), &eo)
            .map_err(|e| RunError::Failed(format!("run {}: {e}", r.name)))?;
        eval.insert(sc.name().to_string(), rep.metrics);
    }
    let res =
        RunResult { run: r.clone(), env_steps: t.env_steps, wall_s: t.wall_s, eval, machine: Some(report::machine()) };
    let json = serde_json::to_string_pretty(&res).map_err(|e| RunError::Failed(e.to_string()))?;
    crate::model::atomic_write(&dir.join("result.json"), json.as_bytes())
        .map_err(|e| RunError::Failed(format!("{}: {e}", dir.display())))?;
    // A finished run is never resumed by the study, so its buffers (hundreds of MB) are only disk used.
    let _ = std::fs::remove_file(dir.join(crate::rl::experience_state::FILE));
    Ok(res)
}

pub(crate) fn collect(spec: &Spec) -> Vec<RunResult> {
    spec.runs.iter().filter_map(|r| read_result(&spec.run_dir(r).join("result.json"))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A spec from `runs` with a tiny budget.
    pub(crate) fn spec(runs: &str) -> Spec {
        toml::from_str(&format!("out = \"x\"\nsteps = 10\neval_episodes = 5\neval_seed = 7\n{runs}")).unwrap()
    }

    #[test]
    fn spec_rejects_duplicate_and_unsafe_names() {
        let ok = spec("[[run]]\nname = \"a\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n");
        assert!(ok.validate().is_ok());
        let dup = spec(
            "[[run]]\nname = \"a\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n\
             [[run]]\nname = \"a\"\nmethod = \"dfps\"\nscenario = \"static\"\nseed = 2\n",
        );
        assert!(dup.validate().unwrap_err().contains("twice"));
        let bad = spec("[[run]]\nname = \"../a\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n");
        assert!(bad.validate().is_err());
        let noh = spec("[[run]]\nname = \"a\"\nmethod = \"ppo\"\nscenario = \"static-noh\"\nseed = 1\n");
        assert!(noh.validate().is_err());
        assert!(toml::from_str::<Spec>("out = \"x\"\nsteps = 1\neval_episodes = 1\neval_seed = 1\ntypo = 1\n[[run]]\nname = \"a\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n").is_err());
    }
}
