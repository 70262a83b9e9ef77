//! `dfps-nav train` end to end (library entry point): a run directory gets metrics, curves, a checkpoint and a
//! loadable policy; `--resume` with a larger step budget continues the same metrics file where it stopped.

use dfps_nav::model::PolicyModel;
use dfps_nav::rl::train::{files, run, TrainOptions};

const CFG: &str = r#"
scenario = "static-noh"
seed = 5
total_steps = 192
num_envs = 4
rollout_len = 16
minibatch_size = 32
epochs = 1
hidden = [8]
checkpoint_every = 1
[sim]
horizon = 20
"#;

#[test]
fn train_writes_run_directory_and_resume_continues() {
    let dir = tempfile::tempdir().unwrap();
    let cfg_path = dir.path().join("c.toml");
    std::fs::write(&cfg_path, CFG).unwrap();
    let out = dir.path().join("run");
    let mut opts = TrainOptions {
        config: cfg_path,
        out: out.clone(),
        seed: None,
        steps: None,
        resume: false,
        overrides: vec!["epochs=2".into()],
        progress: false,
    };
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!((t.iteration, t.env_steps, t.cfg.epochs), (3, 192, 2));
    let metrics = std::fs::read_to_string(out.join(files::METRICS)).unwrap();
    let lines: Vec<&str> = metrics.lines().collect();
    assert!(lines[0].starts_with("iteration,env_steps,wall_s,mean_return,entropy,success_rate,collision_rate"));
    assert_eq!(lines.len(), 4, "{metrics}");
    assert!(lines[3].starts_with("3,192,"));
    assert!(std::fs::read_to_string(out.join(files::CURVES)).unwrap().contains("<svg"));
    let policy = PolicyModel::load(&out.join(files::POLICY)).unwrap();
    assert_eq!(policy.info.env_steps, 192);
    assert_eq!(policy.actor.sizes(), vec![184, 8, 2]);
    assert!(policy.info.config.contains("epochs = 2"));
    let a = policy.act(&vec![0.5; 184], &mut policy.scratch()).unwrap();
    assert!(a.iter().all(|v| v.is_finite() && v.abs() <= 1.0));

    opts.resume = true;
    opts.steps = Some(320);
    // A resumed run keeps its own config: a --set (or --seed) that it would silently drop is an error.
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("--resume with --set must fail").to_string();
    assert!(e.contains("--set and --seed cannot change"), "{e}");
    opts.overrides.clear();
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!((t.iteration, t.env_steps, t.cfg.epochs), (5, 320, 2), "resume keeps the run's config");
    let metrics = std::fs::read_to_string(out.join(files::METRICS)).unwrap();
    let its: Vec<&str> = metrics.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(its, ["1", "2", "3", "4", "5"]);
}
