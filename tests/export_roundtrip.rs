//! The exported model file must act exactly like the trainer's in-memory network: evaluation and the node
//! load the file (through `PolicyModel::act`, the node's inference path), never the trainer's network, so any
//! drift in export (weights, normaliser statistics, clip, contract) would silently change the deployed policy.

use dfps_nav::model::PolicyModel;
use dfps_nav::nn::MlpWork;
use dfps_nav::rl::config::TrainConfig;
use dfps_nav::rl::train::Trainer;
use ndarray::Array2;

#[test]
fn exported_file_reproduces_trainer_actions_to_1e6() {
    let cfg = TrainConfig::from_toml_str(
        "scenario = \"dynamic\"\nseed = 5\nnum_envs = 16\nrollout_len = 32\nminibatch_size = 128\nepochs = 2\n",
        &[],
        "test",
    )
    .unwrap();
    let mut t = Trainer::new(cfg, Vec::new()).unwrap();
    // Two updates: weights moved away from their initialisation, normaliser statistics non-trivial.
    t.iterate().unwrap();
    t.iterate().unwrap();

    // Observations the policy really sees: every env's current one, plus scaled copies that push some
    // normalised inputs into the clip.
    let d = t.collector.obs_dim();
    let mut raw: Vec<f32> = t.collector.observations().to_vec();
    let base = raw.clone();
    for s in [0.0f32, 3.0, -2.0] {
        raw.extend(base.iter().map(|&x| x * s));
    }
    let n = raw.len() / d;

    // The trainer's path: f64 running normaliser, batched forward, clip to ±a_max.
    let mut normed = vec![0.0f32; raw.len()];
    for (src, dst) in raw.chunks_exact(d).zip(normed.chunks_exact_mut(d)) {
        t.norm.normalize(src, dst);
    }
    let x = Array2::from_shape_vec((n, d), normed).unwrap();
    let mut work = MlpWork::default();
    let means = t.agent.actor.forward(x.view(), &mut work).to_owned();
    let a_max = t.cfg.sim.contract.a_max;

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.safetensors");
    t.policy_model().save(&path).unwrap();
    let model = PolicyModel::load(&path).unwrap();
    let mut scratch = model.scratch();
    let mut worst = 0.0f32;
    for (i, obs) in raw.chunks_exact(d).enumerate() {
        let a = model.act(obs, &mut scratch).unwrap();
        for j in 0..2 {
            let want = means[[i, j]].clamp(-a_max, a_max);
            worst = worst.max((a[j] - want).abs());
        }
    }
    assert!(worst <= 1e-6, "exported model differs from the trainer by {worst}");
    assert_eq!(model.contract, t.cfg.sim.contract);
    assert_eq!(model.info.env_steps, t.env_steps);
}
