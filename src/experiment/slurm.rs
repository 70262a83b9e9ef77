//! `dfps-nav experiment SPEC --emit slurm`: the study as a Slurm job array, one array task per run.
//!
//! A lab runs a study on its cluster, not on one machine. Slurm already schedules, retries and accounts;
//! what the study adds is that every task is one `dfps-nav experiment SPEC --run-index $SLURM_ARRAY_TASK_ID`
//! ([`super::run_single`]): a run with a `result.json` exits at once, one with a checkpoint resumes, so
//! submitting the same script again after a time limit or a preemption continues the study where it stopped.
//! Tasks write only their own run's directory; the report is gathered afterwards with `--report-only`
//! (the script's last lines say how, as a dependent job).

use super::Spec;
use std::fmt::Write as _;
use std::path::Path;

/// What the job array asks of Slurm, per task.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmOptions {
    /// `--cpus-per-task` (the trainer's rayon threads follow it).
    pub cpus_per_task: usize,
    /// `--time` of one task, Slurm's `[D-]HH:MM:SS`.
    pub time: String,
    /// `--partition`, if the cluster wants one named.
    pub partition: Option<String>,
    /// `--mem` of one task, e.g. `8G`.
    pub mem: Option<String>,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        Self { cpus_per_task: 2, time: "24:00:00".into(), partition: None, mem: None }
    }
}

/// Quote `s` for a POSIX shell.
fn sh(s: &str) -> String {
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@%".contains(&b)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The job-array script for `spec`: `exe` is the `dfps-nav` binary the tasks run, `workdir` the directory
/// they run in (the spec's `out` and config paths are relative to it), `spec_path` the spec as given to
/// `dfps-nav experiment`. Task logs go to `OUT/slurm/`, which must exist before `sbatch` (Slurm does not
/// create it; `dfps-nav experiment --emit slurm` does).
pub fn job_array_script(spec: &Spec, spec_path: &Path, exe: &Path, workdir: &Path, opts: &SlurmOptions) -> String {
    let n = spec.runs.len();
    let exe = sh(&exe.display().to_string());
    let spec_arg = sh(&spec_path.display().to_string());
    let logs = spec.out.join("slurm");
    let stem = spec_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "study".into());
    let mut s = String::new();
    let _ = writeln!(s, "#!/bin/bash");
    let _ = writeln!(s, "# The study {} as a Slurm job array: one task per run, {n} runs.", spec_path.display());
    let _ = writeln!(s, "# Written by `dfps-nav experiment {} --emit slurm`.", spec_path.display());
    let _ = writeln!(s, "#");
    let _ = writeln!(
        s,
        "#   sbatch THIS_FILE                 # every run; again after a time limit: finished runs exit at once,"
    );
    let _ = writeln!(s, "#                                    # interrupted ones resume from their checkpoint");
    let _ = writeln!(s, "#   sbatch --array=I,J THIS_FILE     # only these runs (the task indices below)");
    let _ = writeln!(s, "#");
    for (i, r) in spec.runs.iter().enumerate() {
        let _ = writeln!(s, "#   task {i:>3}: {} ({} on {}, seed {})", r.name, r.method.label(), r.scenario, r.seed);
    }
    let _ = writeln!(s, "#");
    let _ = writeln!(
        s,
        "# When the array has finished, gather the report ({} and the figures):",
        spec.out.join("README.md").display()
    );
    let _ = writeln!(s, "#   {exe} experiment {spec_arg} --report-only");
    let _ = writeln!(s, "# or queue it behind the array:");
    let _ = writeln!(
        s,
        "#   sbatch --dependency=afterany:$JOBID --chdir={} --wrap \"{exe} experiment {spec_arg} --report-only\"",
        sh(&workdir.display().to_string())
    );
    let _ = writeln!(s, "#SBATCH --job-name=dfps-{}", sh(&stem));
    let _ = writeln!(s, "#SBATCH --array=0-{}", n.saturating_sub(1));
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", opts.cpus_per_task);
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    let _ = writeln!(s, "#SBATCH --time={}", opts.time);
    if let Some(m) = &opts.mem {
        let _ = writeln!(s, "#SBATCH --mem={m}");
    }
    if let Some(p) = &opts.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    let _ = writeln!(s, "#SBATCH --chdir={}", sh(&workdir.display().to_string()));
    let _ = writeln!(s, "#SBATCH --output={}", sh(&logs.join("%x_%A_%a.out").display().to_string()));
    // 60 s before the time limit Slurm sends SIGINT to the batch shell, which `exec` made dfps-nav: the
    // trainer checkpoints as on Ctrl-C, and the next submission resumes from there.
    let _ = writeln!(s, "#SBATCH --signal=B:INT@60");
    let _ = writeln!(s, "set -euo pipefail");
    let _ = writeln!(s, "export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{}}}\"", opts.cpus_per_task);
    let _ = writeln!(s, "exec {exe} experiment {spec_arg} --run-index \"$SLURM_ARRAY_TASK_ID\" --quiet");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::tests::spec;

    #[test]
    fn one_array_task_per_run_with_the_report_gathered_after() {
        let s = spec(
            "[[run]]\nname = \"ppo-s1\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n\
             [[run]]\nname = \"dfps-s1\"\nmethod = \"dfps\"\nscenario = \"dynamic\"\nseed = 1\n",
        );
        let opts = SlurmOptions { partition: Some("gpu".into()), mem: Some("8G".into()), ..Default::default() };
        let text = job_array_script(
            &s,
            Path::new("configs/experiments/my study.toml"),
            Path::new("/opt/dfps/bin/dfps-nav"),
            Path::new("/home/lab/dfps-nav"),
            &opts,
        );
        assert!(text.starts_with("#!/bin/bash\n"));
        for line in [
            "#SBATCH --array=0-1",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --time=24:00:00",
            "#SBATCH --mem=8G",
            "#SBATCH --partition=gpu",
            "#SBATCH --chdir=/home/lab/dfps-nav",
            "#SBATCH --output=x/slurm/%x_%A_%a.out",
            "#   task   0: ppo-s1 (PPO on static, seed 1)",
            "#   task   1: dfps-s1 (Ours (DFPS-Nav) on dynamic, seed 1)",
            "exec /opt/dfps/bin/dfps-nav experiment 'configs/experiments/my study.toml' --run-index \"$SLURM_ARRAY_TASK_ID\" --quiet",
        ] {
            assert!(text.lines().any(|l| l == line), "missing {line:?} in\n{text}");
        }
        assert!(text.contains("--report-only"), "{text}");
        // Every #SBATCH line comes before the first command, or sbatch ignores it.
        let first_cmd = text.lines().position(|l| !l.starts_with('#')).unwrap();
        assert!(text.lines().skip(first_cmd).all(|l| !l.starts_with("#SBATCH")), "{text}");
        assert_eq!(sh("it's"), r"'it'\''s'");
    }
}
