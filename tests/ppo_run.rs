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

/// Options for a new, quiet run of `CFG` (written into `dir`) into `dir/out` with `overrides`.
fn new_run(dir: &std::path::Path, out: &str, overrides: &[&str]) -> TrainOptions {
    let config = dir.join("c.toml");
    std::fs::write(&config, CFG).unwrap();
    TrainOptions {
        config,
        out: dir.join(out),
        seed: None,
        steps: None,
        init_from: None,
        resume: false,
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
        progress: false,
    }
}

#[test]
fn train_writes_run_directory_and_resume_continues() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = new_run(dir.path(), "run", &["epochs=2"]);
    let out = opts.out.clone();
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
    assert!(e.contains("--set, --seed and --init-from cannot change"), "{e}");
    opts.overrides.clear();
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!((t.iteration, t.env_steps, t.cfg.epochs), (5, 320, 2), "resume keeps the run's config");
    let metrics = std::fs::read_to_string(out.join(files::METRICS)).unwrap();
    let its: Vec<&str> = metrics.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(its, ["1", "2", "3", "4", "5"]);
}

/// `--init-from` (fine-tuning): a new run starts from another run's actor, critic and normaliser, with fresh
/// log σ, optimiser and counters; a checkpoint whose network does not fit is refused with the key to change.
#[test]
fn init_from_warm_starts_a_new_run_from_a_checkpoint() {
    use dfps_nav::rl::checkpoint::Checkpoint;

    let dir = tempfile::tempdir().unwrap();
    let mut opts = new_run(dir.path(), "base", &["init_log_std=0.5"]);
    let base = opts.out.clone();
    run(&opts, &|_| Ok(Vec::new())).unwrap();
    let ck_path = base.join(files::CHECKPOINT);
    let ck = Checkpoint::load(&ck_path).unwrap();

    // Zero steps: the new run's state is exactly what the warm start built.
    opts.out = dir.path().join("tuned");
    opts.overrides = vec!["init_log_std=-1.5".into(), "total_steps=0".into(), "seed=9".into()];
    opts.init_from = Some(ck_path.clone());
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!((t.iteration, t.env_steps, t.agent.adam.t), (0, 0, 0), "counters and optimiser start fresh");
    assert_eq!(t.agent.actor, ck.agent.actor, "actor copied");
    assert_eq!(t.agent.critic, ck.agent.critic, "critic copied");
    assert_eq!((t.norm.mean.clone(), t.norm.var.clone()), (ck.meta.norm.mean.clone(), ck.meta.norm.var.clone()));
    assert_eq!(t.agent.log_std, [-1.5, -1.5], "log σ comes from this run's init_log_std");
    assert_ne!(ck.agent.log_std, t.agent.log_std);
    // The run records where it started, and its exported policy acts like the checkpoint's actor.
    let tuned = PolicyModel::load(&opts.out.join(files::POLICY)).unwrap();
    assert!(tuned.info.config.contains("init_from = "), "{}", tuned.info.config);
    let base_policy = PolicyModel::load(&base.join(files::POLICY)).unwrap();
    let obs = vec![0.3; 184];
    assert_eq!(
        tuned.act(&obs, &mut tuned.scratch()).unwrap(),
        base_policy.act(&obs, &mut base_policy.scratch()).unwrap()
    );

    // It then trains on from there.
    opts.out = dir.path().join("tuned2");
    opts.overrides = vec!["total_steps=128".into()];
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!(t.env_steps, 128);
    assert_ne!(t.agent.actor, ck.agent.actor, "fine-tuning changed the actor");

    // A network that does not fit is refused, naming the key; nothing is trained.
    opts.out = dir.path().join("wide");
    opts.overrides = vec!["hidden=[16]".into()];
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("mismatched hidden must fail").to_string();
    assert!(e.contains("init_from") && e.contains("hidden"), "{e}");
    assert!(!opts.out.join(files::CHECKPOINT).exists());
    // So is another observation contract: the inputs would mean something else.
    opts.out = dir.path().join("range");
    opts.overrides = vec!["sim.contract.lidar_range=2.0".into()];
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("another contract must fail").to_string();
    assert!(e.contains("init_from") && e.contains("contract"), "{e}");
    // But `drag` alone may change (same inputs, other dynamics): the fine-tuned policy carries the new drag.
    opts.out = dir.path().join("damped");
    opts.overrides = vec!["sim.contract.drag=0.25".into(), "total_steps=0".into()];
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!(t.agent.actor, ck.agent.actor, "actor copied across a change of drag");
    assert_eq!(PolicyModel::load(&opts.out.join(files::POLICY)).unwrap().contract.drag, 0.25);
    // And `scan_history` may grow: the older frame enters with zero weights, so the widened policy acts
    // exactly as the checkpoint's on any older frame; `keep_log_std` keeps the checkpoint's σ.
    opts.out = dir.path().join("stacked");
    opts.overrides = vec!["sim.contract.scan_history=2".into(), "keep_log_std=true".into(), "total_steps=0".into()];
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!(t.agent.log_std, ck.agent.log_std, "keep_log_std");
    assert_eq!(t.agent.actor.sizes(), vec![364, 8, 2]);
    assert_eq!(t.norm.mean.len(), 364);
    assert_eq!(t.norm.mean[184..], ck.meta.norm.mean[4..], "the older frame's statistics start as the newest's");
    let stacked = PolicyModel::load(&opts.out.join(files::POLICY)).unwrap();
    assert_eq!(stacked.contract.scan_history, 2);
    let (mut wide, mut old_frame) = (vec![0.3; 364], vec![0.0; 180]);
    old_frame.iter_mut().enumerate().for_each(|(i, r)| *r = (i as f32 * 0.1).sin().abs());
    wide[184..].copy_from_slice(&old_frame);
    assert_eq!(
        stacked.act(&wide, &mut stacked.scratch()).unwrap(),
        base_policy.act(&obs, &mut base_policy.scratch()).unwrap()
    );
    // keep_log_std with a σ schedule that would override it is refused.
    opts.overrides = vec!["keep_log_std=true".into(), "final_log_std=-2.0".into()];
    opts.out = dir.path().join("sched");
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("keep_log_std with a σ schedule must fail").to_string();
    assert!(e.contains("keep_log_std"), "{e}");
    // A file that is not a checkpoint is refused too.
    opts.overrides.clear();
    opts.init_from = Some(base.join(files::POLICY));
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("a policy file is not a checkpoint").to_string();
    assert!(e.contains("checkpoint"), "{e}");
    // Nor can a new run start from the checkpoint it would overwrite: no fresh run starts where a checkpoint is.
    opts.out = base.clone();
    opts.init_from = Some(ck_path.clone());
    let metrics_before = std::fs::read(base.join(files::METRICS)).unwrap();
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("init_from its own checkpoint must fail").to_string();
    assert!(e.contains("already holds a checkpoint") && e.contains("--resume"), "{e}");
    assert_eq!(Checkpoint::load(&ck_path).unwrap().meta.iteration, ck.meta.iteration, "left as it was");
    assert_eq!(std::fs::read(base.join(files::METRICS)).unwrap(), metrics_before, "its log too");
    // The same for a plain fresh run.
    opts.init_from = None;
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("a fresh run over a checkpoint must fail").to_string();
    assert!(e.contains("already holds a checkpoint at") && e.contains("another --out"), "{e}");
    assert_eq!(Checkpoint::load(&ck_path).unwrap().meta.iteration, ck.meta.iteration);
    opts.init_from = Some(ck_path.clone());
    // And a resumed run cannot be re-initialised.
    opts.out = base;
    opts.resume = true;
    let e = run(&opts, &|_| Ok(Vec::new())).err().expect("--resume with --init-from must fail").to_string();
    assert!(e.contains("--init-from"), "{e}");
}

/// `final_log_std`: log σ is not trained but follows its linear schedule from `init_log_std`, so the
/// updates move only the networks; without it log σ is learned (the paper's setting).
#[test]
fn scheduled_log_std_follows_its_schedule_and_is_not_trained() {
    use dfps_nav::rl::config::TrainConfig;
    use dfps_nav::rl::train::Trainer;

    let sets = ["init_log_std=-0.5", "final_log_std=-1.5", "total_steps=256"].map(String::from);
    let cfg = TrainConfig::from_toml_str(CFG, &sets, "test").unwrap();
    assert_eq!(cfg.log_std_at(0), Some(-0.5));
    assert_eq!(cfg.log_std_at(128), Some(-1.0));
    assert_eq!(cfg.log_std_at(10_000), Some(-1.5), "clamped after total_steps");
    let mut t = Trainer::new(cfg.clone(), Vec::new()).unwrap();
    let actor0 = t.agent.actor.clone();
    while t.env_steps < cfg.total_steps {
        let start = t.env_steps;
        t.iterate().unwrap();
        let want = cfg.log_std_at(start).unwrap();
        assert_eq!(t.agent.log_std, [want; 2], "after the iteration from step {start}");
    }
    assert_ne!(t.agent.actor, actor0, "the networks still train");

    // Learned (unset): the same run moves log σ away from where it started.
    let cfg = TrainConfig::from_toml_str(CFG, &sets[..1], "test").unwrap();
    assert_eq!(cfg.log_std_at(0), None);
    let mut t = Trainer::new(cfg, Vec::new()).unwrap();
    t.iterate().unwrap();
    assert_ne!(t.agent.log_std, [-0.5; 2]);
    // A non-finite schedule is refused.
    let bad = TrainConfig::from_toml_str(CFG, &["final_log_std=nan".into()], "test");
    assert!(bad.is_err_and(|e| e.to_string().contains("final_log_std")), "nan must be refused");
}

/// A PSIL/FAL run saves its buffers beside the checkpoint when it stops (`save_experience = "exit"`, the
/// default), and `--resume` takes them back: the resumed FAL module goes on counting from the trajectories it
/// had. Without the file (deleted here, or `save_experience = "never"`) it starts from empty.
#[test]
fn resume_takes_the_experience_buffers_back() {
    let dir = tempfile::tempdir().unwrap();
    let modules =
        |c: &dfps_nav::rl::config::TrainConfig| dfps_nav::rl::psil::experience_modules(c).map_err(|e| e.to_string());
    let set = [
        "sim.map_half_size=0.3",
        "sim.min_start_goal_distance=0.1",
        "sim.static_count={lo=0,hi=0}",
        "lambda_fal=0.1",
        "fal_buffer_size=1000",
        "fal_batch_size=8",
    ];
    let fal_trajectories = |t: &dfps_nav::rl::train::Trainer| {
        t.modules.iter().flat_map(|m| m.metrics()).find(|(k, _)| *k == "fal_trajectories").unwrap().1
    };
    let mut resumed = Vec::new();
    for (name, keep_file) in [("with", true), ("without", false)] {
        let mut opts = new_run(dir.path(), name, &set);
        let first = run(&opts, &modules).unwrap();
        let file = opts.out.join(dfps_nav::rl::experience_state::FILE);
        assert!(file.exists(), "the run saved its buffers when it stopped");
        assert!(fal_trajectories(&first) > 0.0, "the test needs collisions before the stop");
        if !keep_file {
            std::fs::remove_file(&file).unwrap();
        }
        (opts.resume, opts.steps) = (true, Some(320));
        opts.overrides.clear();
        let t = run(&opts, &modules).unwrap();
        resumed.push((fal_trajectories(&first), fal_trajectories(&t)));
    }
    let [(before, with), (_, without)] = resumed[..] else { unreachable!() };
    assert!(with > before, "resumed counting from {before}: {with}");
    assert!(without < with, "without the file the count restarts: {without} vs {with}");

    let mut opts = new_run(dir.path(), "never", &set);
    opts.overrides.push("save_experience=\"never\"".into());
    run(&opts, &modules).unwrap();
    assert!(!opts.out.join(dfps_nav::rl::experience_state::FILE).exists());
}

/// `eval_every`: the mean policy is evaluated every N iterations and at the end, on the validation episodes
/// at full density, into the `eval_*` columns (empty in the other rows), and curves.svg draws it. A run whose
/// metrics.csv predates those columns gets them named in its header when resumed.
#[test]
fn periodic_evaluation_of_the_mean_policy_is_logged_and_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let mut opts = new_run(dir.path(), "eval", &["eval_every=2", "eval_episodes=5"]);
    let t = run(&opts, &|_| Ok(Vec::new())).unwrap();
    assert_eq!(t.iteration, 3);
    let metrics_path = opts.out.join(files::METRICS);
    let text = std::fs::read_to_string(&metrics_path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (sr, cr, to) = (col("eval_success_rate"), col("eval_collision_rate"), col("eval_timeout_rate"));
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()), "every row has every column");
    // Iteration 1: no evaluation; 2: every 2nd; 3: the end.
    assert_eq!(rows[0][sr], "");
    for r in &rows[1..] {
        let v = |c: usize| r[c].parse::<f64>().unwrap();
        assert!((v(sr) + v(cr) + v(to) - 1.0).abs() < 1e-5, "outcome rates of 5 episodes sum to 1: {r:?}");
    }
    let svg = std::fs::read_to_string(opts.out.join(files::CURVES)).unwrap();
    assert!(svg.contains("the mean policy on the validation episodes"));
    // The best evaluation's policy is kept beside the last one, and the checkpoint remembers which it was.
    let best = t.best_eval.expect("two evaluations ran");
    assert!([2, 3].contains(&best.iteration));
    let best_row = &rows[best.iteration as usize - 1];
    assert_eq!(best_row[sr].parse::<f64>().unwrap(), best.sr);
    for r in &rows[1..] {
        assert!(r[sr].parse::<f64>().unwrap() <= best.sr, "no evaluation beats the kept one");
    }
    let kept = PolicyModel::load(&opts.out.join(files::BEST_POLICY)).unwrap();
    assert_eq!(kept.info.env_steps, best.env_steps);
    let ck = dfps_nav::rl::checkpoint::Checkpoint::load(&opts.out.join(files::CHECKPOINT)).unwrap();
    assert_eq!(ck.meta.best_eval, Some(best));

    // The same episodes give the same numbers: the evaluation does not depend on the training RNG's state.
    let again = new_run(dir.path(), "eval2", &["eval_every=2", "eval_episodes=5"]);
    run(&again, &|_| Ok(Vec::new())).unwrap();
    let tail = |p: &std::path::Path| {
        let text = std::fs::read_to_string(p).unwrap();
        text.lines().map(|l| l.rsplitn(5, ',').take(4).collect::<Vec<_>>().join(",")).collect::<Vec<_>>()
    };
    assert_eq!(tail(&metrics_path), tail(&again.out.join(files::METRICS)));

    // An older metrics.csv (no eval columns) is resumed with its header completed.
    let old_header = header[..sr].join(",");
    let old_rows: Vec<String> = rows.iter().map(|r| r[..sr].join(",")).collect();
    std::fs::write(&metrics_path, format!("{old_header}\n{}\n", old_rows.join("\n"))).unwrap();
    (opts.resume, opts.steps) = (true, Some(320));
    opts.overrides.clear();
    run(&opts, &|_| Ok(Vec::new())).unwrap();
    let text = std::fs::read_to_string(&metrics_path).unwrap();
    assert_eq!(text.lines().next().unwrap().split(',').collect::<Vec<_>>(), header);
    assert_eq!(text.lines().count(), 1 + 5);
}
