//! `--resume` must continue bit-for-bit: a run checkpointed to disk after k iterations and resumed must end
//! with exactly the parameters, optimiser state, normaliser and RNG of an uninterrupted run of the same length
//! — including episodes that were mid-way at the checkpoint (their environments are replayed).

use dfps_nav::rl::checkpoint::Checkpoint;
use dfps_nav::rl::config::TrainConfig;
use dfps_nav::rl::train::Trainer;

fn small_config() -> TrainConfig {
    // Horizon 25 with 12-step rollouts: episodes straddle rollout (and checkpoint) boundaries, and both
    // timeouts and terminal episodes occur.
    TrainConfig::from_toml_str(
        r#"
        scenario = "static-noh"
        seed = 11
        total_steps = 100000
        num_envs = 6
        rollout_len = 12
        minibatch_size = 24
        epochs = 2
        hidden = [16, 16]
        ent_coef = 0.01
        [sim]
        horizon = 25
        "#,
        &[],
        "test",
    )
    .unwrap()
}

#[test]
fn resume_from_disk_matches_uninterrupted_run() {
    let cfg = small_config();
    let mut a = Trainer::new(cfg.clone(), Vec::new()).unwrap();
    for _ in 0..5 {
        a.iterate().unwrap();
    }

    let mut b = Trainer::new(cfg, Vec::new()).unwrap();
    for _ in 0..2 {
        b.iterate().unwrap();
    }
    assert!(b.collector.trajs.iter().any(|t| !t.is_empty()), "test needs an episode in flight at the checkpoint");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ck.safetensors");
    b.checkpoint().save(&path).unwrap();
    let obs_before = b.collector.observations().to_vec();
    drop(b);
    let mut c = Trainer::from_checkpoint(Checkpoint::load(&path).unwrap(), None, Vec::new()).unwrap();
    assert_eq!(c.collector.observations(), &obs_before[..], "replayed environments are where they were");
    for _ in 0..3 {
        c.iterate().unwrap();
    }
    assert_eq!(a.iteration, c.iteration);
    assert_eq!(a.env_steps, c.env_steps);
    assert!(a.agent == c.agent, "networks, log-std and Adam state differ after resume");
    assert_eq!(a.norm, c.norm);
    assert_eq!(a.rng, c.rng);
    assert_eq!(a.collector.stats.total, c.collector.stats.total);
    assert_eq!(a.collector.observations(), c.collector.observations());
}

#[test]
fn resume_with_density_curriculum_replays_episodes_at_their_own_level() {
    // Density 0.2 → 1 over 1200 env steps in twentieths, 72 steps an iteration: the level goes up about every
    // iteration. A checkpoint after 2 iterations holds episodes generated at different levels, and the resumed
    // run must regenerate each at its own level, then keep raising it exactly as the uninterrupted run does.
    let mut cfg = small_config();
    cfg.curriculum_steps = 1200;
    cfg.curriculum_start = 0.2;
    cfg.scenario = dfps_nav::sim::Scenario::Static;
    let mut a = Trainer::new(cfg.clone(), Vec::new()).unwrap();
    for _ in 0..6 {
        a.iterate().unwrap();
    }
    let mut b = Trainer::new(cfg, Vec::new()).unwrap();
    for _ in 0..2 {
        b.iterate().unwrap();
    }
    let levels = b.collector.env_levels().to_vec();
    assert!(levels.iter().any(|&l| l != levels[0]), "test needs episodes in flight at different levels: {levels:?}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ck.safetensors");
    b.checkpoint().save(&path).unwrap();
    let obs_before = b.collector.observations().to_vec();
    drop(b);
    let mut c = Trainer::from_checkpoint(Checkpoint::load(&path).unwrap(), None, Vec::new()).unwrap();
    assert_eq!(c.collector.env_levels(), &levels[..]);
    assert_eq!(c.collector.observations(), &obs_before[..], "replayed environments are where they were");
    for _ in 0..4 {
        c.iterate().unwrap();
    }
    assert!(c.collector.level() > 0.2);
    assert!(a.agent == c.agent, "networks, log-std and Adam state differ after resume");
    assert_eq!(a.collector.observations(), c.collector.observations());
    assert_eq!(a.collector.env_levels(), c.collector.env_levels());
}

#[test]
fn checkpoint_rejects_other_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.safetensors");
    std::fs::write(&p, b"garbage").unwrap();
    let e = Checkpoint::load(&p).unwrap_err().to_string();
    assert!(e.contains("without --resume"), "{e}");
}

/// With PSIL, FAL and SIL on, `--resume` is bit-exact too when the experience file saved at the checkpoint is
/// loaded: the buffers (small here, so they wrap and evict), their priorities and counters come back, and the
/// resumed run draws the same batches as the uninterrupted one. Without the file it refills from empty and
/// drifts, which is what the file is for.
#[test]
fn resume_with_experience_buffers_matches_uninterrupted_run() {
    use dfps_nav::rl::psil::experience_modules;
    let mut cfg = small_config();
    // A 0.6 m × 0.6 m box with close goals: successes (PSIL) and wall hits (FAL) from the first iterations.
    cfg.sim.map_half_size = 0.3;
    cfg.sim.min_start_goal_distance = 0.1;
    cfg.sim.static_count = dfps_nav::sim::config::Range { lo: 0, hi: 0 };
    cfg.lambda_psil = 1.0;
    cfg.lambda_fal = 0.1;
    cfg.sil_coef = 0.5;
    cfg.psil_buffer_size = 10;
    cfg.psil_batch_size = 16;
    cfg.fal_buffer_size = 40;
    cfg.fal_batch_size = 16;
    cfg.fal_segment_len = 5;
    cfg.sil_buffer_size = 100;
    cfg.sil_batch_size = 16;
    cfg.validate().unwrap();
    let modules = |c: &TrainConfig| experience_modules(c).unwrap();
    let fill = |t: &Trainer| t.modules.iter().map(|m| (m.name(), m.len())).collect::<Vec<_>>();
    let metrics = |t: &Trainer| t.modules.iter().flat_map(|m| m.metrics()).collect::<Vec<_>>();

    let mut a = Trainer::new(cfg.clone(), modules(&cfg)).unwrap();
    for _ in 0..8 {
        a.iterate().unwrap();
    }

    let mut b = Trainer::new(cfg.clone(), modules(&cfg)).unwrap();
    for _ in 0..4 {
        b.iterate().unwrap();
    }
    let held = fill(&b);
    assert!(held.iter().all(|&(_, n)| n > 0), "every buffer holds samples at the checkpoint: {held:?}");
    let dir = tempfile::tempdir().unwrap();
    let (ck, exp) = (dir.path().join("ck.safetensors"), dir.path().join("experience.safetensors"));
    b.save_experience(&exp).unwrap();
    b.checkpoint().save(&ck).unwrap();
    let metrics_before = metrics(&b);
    drop(b);

    let mut c = Trainer::from_checkpoint(Checkpoint::load(&ck).unwrap(), None, modules(&cfg)).unwrap();
    c.load_experience(&exp).unwrap();
    assert_eq!(fill(&c), held);
    assert_eq!(metrics(&c), metrics_before, "counters come back");
    let mut d = Trainer::from_checkpoint(Checkpoint::load(&ck).unwrap(), None, modules(&cfg)).unwrap();
    for _ in 0..4 {
        c.iterate().unwrap();
        d.iterate().unwrap();
    }
    assert!(a.agent == c.agent, "networks, log-std and Adam state differ after a resume with the experience file");
    assert_eq!(a.rng, c.rng);
    assert_eq!(metrics(&a), metrics(&c));
    assert!(a.agent != d.agent, "without the file the buffers start empty and the run differs");

    // A file from another iteration is refused, naming both; so is one from a run with other modules.
    let mut late = Trainer::from_checkpoint(Checkpoint::load(&ck).unwrap(), None, modules(&cfg)).unwrap();
    late.iterate().unwrap();
    let e = late.load_experience(&exp).unwrap_err().to_string();
    assert!(e.contains("iteration 4") && e.contains("iteration 5"), "{e}");
    let mut plain = Trainer::from_checkpoint(Checkpoint::load(&ck).unwrap(), None, Vec::new()).unwrap();
    let e = plain.load_experience(&exp).unwrap_err().to_string();
    assert!(e.contains("psil,fal,sil"), "{e}");
}
