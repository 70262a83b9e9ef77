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
