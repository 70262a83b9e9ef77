//! One run alone and the Slurm job array (`dfps-nav experiment SPEC --run NAME | --run-index I | --emit slurm`,
//! docs/cluster.md): a task trains and evaluates its run and nothing else, a finished run is not redone, a
//! wrong name or index says what the spec holds, and the emitted script has one array task per run.

use std::process::Command;

fn experiment(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .arg("experiment")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A two-run study with a budget of a few thousand steps, its `out` in `dir`.
fn tiny_spec(dir: &std::path::Path) -> String {
    let path = dir.join("tiny.toml");
    std::fs::write(
        &path,
        format!(
            "out = {:?}\nsteps = 2000\neval_episodes = 4\neval_seed = 777\n\
             set = [\"num_envs=20\", \"rollout_len=50\", \"minibatch_size=500\"]\n\
             [[run]]\nname = \"ppo-a\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 1\n\
             [[run]]\nname = \"ppo-b\"\nmethod = \"ppo\"\nscenario = \"static\"\nseed = 2\n",
            dir.join("study").display().to_string()
        ),
    )
    .unwrap();
    path.display().to_string()
}

#[test]
fn one_run_alone_then_skipped_and_bad_selectors_name_the_runs() {
    let dir = tempfile::tempdir().unwrap();
    let spec = tiny_spec(dir.path());
    let (ok, _, err) = experiment(&[&spec, "--run-index", "1", "--quiet"]);
    assert!(ok, "{err}");
    let study = dir.path().join("study");
    assert!(study.join("runs/ppo-b/result.json").exists(), "{err}");
    assert!(!study.join("runs/ppo-a").exists(), "only the selected run trains");
    assert!(!study.join("README.md").exists(), "a task writes no report");
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(study.join("runs/ppo-b/result.json")).unwrap()).unwrap();
    assert_eq!(result["run"]["seed"], 2);
    assert!(result["env_steps"].as_u64().unwrap() >= 2000);
    // Again: finished, not redone.
    let before = std::fs::read(study.join("runs/ppo-b/result.json")).unwrap();
    let (ok, _, err) = experiment(&[&spec, "--run", "ppo-b", "--quiet"]);
    assert!(ok && err.contains("finished already"), "{err}");
    assert_eq!(std::fs::read(study.join("runs/ppo-b/result.json")).unwrap(), before);
    // Wrong selectors are refused with what the spec holds.
    let (ok, _, err) = experiment(&[&spec, "--run", "nope"]);
    assert!(!ok && err.contains("nope") && err.contains("ppo-a, ppo-b"), "{err}");
    let (ok, _, err) = experiment(&[&spec, "--run-index", "2"]);
    assert!(!ok && err.contains("index 2") && err.contains("0..=1"), "{err}");
    let (ok, _, err) = experiment(&[&spec, "--run", "ppo-a", "--max-runs", "1"]);
    assert!(!ok && err.contains("cannot be used with"), "{err}");
    // The report gathers what the tasks left, naming the machine the run recorded, not the one reporting.
    let (ok, _, err) = experiment(&[&spec, "--report-only", "--quiet"]);
    assert!(ok && err.contains("1 of 2 runs finished"), "{err}");
    let machine = result["machine"].as_str().expect("a run records its machine").to_string();
    assert!(machine.contains("cores of"), "{machine}");
    let readme = std::fs::read_to_string(study.join("README.md")).unwrap();
    assert!(readme.contains(&format!("on {machine}.")), "{readme}");
    let mut edited = result.clone();
    edited["machine"] = "64 cores of a cluster node, no GPU".into();
    std::fs::write(study.join("runs/ppo-b/result.json"), serde_json::to_string_pretty(&edited).unwrap()).unwrap();
    let (ok, _, err) = experiment(&[&spec, "--report-only", "--quiet"]);
    assert!(ok, "{err}");
    let readme = std::fs::read_to_string(study.join("README.md")).unwrap();
    assert!(readme.contains("on 64 cores of a cluster node, no GPU."), "{readme}");
}

#[test]
fn emit_slurm_writes_one_task_per_run_and_makes_the_log_directory() {
    let dir = tempfile::tempdir().unwrap();
    let spec = tiny_spec(dir.path());
    let (ok, script, err) = experiment(&[&spec, "--emit", "slurm", "--slurm-cpus", "4", "--slurm-time", "02:00:00"]);
    assert!(ok, "{err}");
    assert!(script.lines().any(|l| l == "#SBATCH --array=0-1"), "{script}");
    assert!(script.lines().any(|l| l == "#SBATCH --cpus-per-task=4"), "{script}");
    assert!(script.lines().any(|l| l == "#SBATCH --time=02:00:00"), "{script}");
    assert!(script.contains("--run-index \"$SLURM_ARRAY_TASK_ID\""), "{script}");
    assert!(script.contains(env!("CARGO_BIN_EXE_dfps-nav")), "the task runs the binary that emitted it");
    assert!(dir.path().join("study/slurm").is_dir(), "Slurm needs the log directory to exist");
    assert!(!dir.path().join("study/runs").exists(), "emitting trains nothing");
    let (ok, _, err) = experiment(&[&spec, "--slurm-cpus", "4"]);
    assert!(!ok && err.contains("--emit"), "slurm options need --emit: {err}");
}
