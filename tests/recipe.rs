//! The recipe's additions (issue #31) as a user relies on them: the square's symmetries map a world's
//! observation exactly onto the transformed world's, near-goal starts are what they say and never reach an
//! evaluation, and a tanh-squashed run exports a model that records its squash and symmetry and resumes.

mod common;

use dfps_nav::model::PolicyModel;
use dfps_nav::rl::train::{files, run, TrainOptions};
use dfps_nav::sim::geometry::{Disc, Rect};
use dfps_nav::sim::world::DynamicDisc;
use dfps_nav::sim::{episode_seed, Env, Scenario, SimConfig, World};
use msg_bridge::{ActionSquash, Symmetry};
use rand::SeedableRng;

/// The world moved by `g`: every disc, bar, moving disc (and its velocity), start and goal.
fn transform_world(w: &World, g: Symmetry) -> World {
    let disc = |d: &Disc| {
        let c = g.apply([d.x, d.y]);
        Disc { x: c[0], y: c[1], r: d.r }
    };
    World {
        half_size: w.half_size,
        discs: w.discs.iter().map(disc).collect(),
        rects: w
            .rects
            .iter()
            .map(|r| {
                let c = g.apply([r.cx, r.cy]);
                let axis = g.apply([r.cos, r.sin]);
                // A rectangle is its own mirror image about its axes, so the image of its x axis fixes it.
                Rect { cx: c[0], cy: c[1], cos: axis[0], sin: axis[1], ..*r }
            })
            .collect(),
        dynamic: w
            .dynamic
            .iter()
            .map(|d| {
                let v = g.apply([d.vx, d.vy]);
                DynamicDisc { disc: disc(&d.disc), vx: v[0], vy: v[1] }
            })
            .collect(),
        start: g.apply(w.start),
        goal: g.apply(w.goal),
    }
}

#[test]
fn a_transformed_world_yields_the_transformed_observation_on_generated_worlds() {
    let cfg = SimConfig::default();
    let c = cfg.contract;
    let d = c.obs_dim();
    let (mut o, mut og, mut t) = (vec![0.0f32; d], vec![0.0f32; d], vec![0.0f32; d]);
    let mut worst = 0.0f32;
    for scenario in [Scenario::Static, Scenario::Dynamic] {
        for seed in 0..12u64 {
            let mut env = Env::new(&cfg, scenario, seed, 0).unwrap();
            // Off the start, moving, a few steps in: moving discs have moved, the scan sees obstacles.
            for _ in 0..5 {
                env.step([0.4, -0.3]);
            }
            let (pos, vel) = (env.position(), env.velocity());
            env.observe(&mut o);
            for g in Symmetry::ALL {
                let mut eg = Env::new(&cfg, scenario, seed, 0).unwrap();
                eg.set_world(transform_world(env.world(), g));
                eg.set_agent_state(g.apply(pos), g.apply(vel));
                eg.observe(&mut og);
                c.transform_observation(g, &o, &mut t);
                // Goal and velocity: swaps and negations only, so exact.
                assert_eq!(&t[..4], &og[..4], "{scenario} seed {seed} {g:?}");
                // Ranges: the same rays up to the rounding of each beam's direction.
                for i in 4..d {
                    let e = (t[i] - og[i]).abs();
                    worst = worst.max(e);
                    assert!(e < 1e-4, "{scenario} seed {seed} {g:?} beam {}: {} vs {}", i - 4, t[i], og[i]);
                }
            }
        }
    }
    assert!(worst < 1e-4, "{worst}");
}

#[test]
fn near_goal_starts_put_the_goal_close_and_free_and_leave_the_paper_worlds_alone() {
    let base = SimConfig::default();
    let near = SimConfig { near_goal_start_fraction: 1.0, ..SimConfig::default() };
    let half = SimConfig { near_goal_start_fraction: 0.3, ..SimConfig::default() };
    let mut n_near = 0;
    for seed in 0..300u64 {
        let rng = |s| rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(episode_seed(7, 0, s));
        let w = World::generate(&near, Scenario::Static, &mut rng(seed)).unwrap();
        let l = ((w.goal[0] - w.start[0]).powi(2) + (w.goal[1] - w.start[1]).powi(2)).sqrt();
        assert!((0.1..=0.4).contains(&l), "seed {seed}: start–goal {l}");
        assert!(w.static_surface_distance(w.goal[0], w.goal[1]) >= near.spawn_clearance);
        assert!(w.goal[0].abs() <= 1.0 && w.goal[1].abs() <= 1.0);
        // With the fraction at 0 (every evaluation) the worlds are the paper's, draw for draw.
        let a = World::generate(&base, Scenario::Dynamic, &mut rng(seed)).unwrap();
        let b = World::generate(
            &SimConfig { near_goal_start_fraction: 0.0, ..base.clone() },
            Scenario::Dynamic,
            &mut rng(seed),
        )
        .unwrap();
        assert_eq!(a, b);
        let h = World::generate(&half, Scenario::Static, &mut rng(seed)).unwrap();
        let lh = ((h.goal[0] - h.start[0]).powi(2) + (h.goal[1] - h.start[1]).powi(2)).sqrt();
        n_near += usize::from(lh < 0.5);
    }
    assert!((60..=120).contains(&n_near), "30 % of 300 worlds near the goal, got {n_near}");
    // The agent starts at rest.
    let env = Env::new(&near, Scenario::Static, 1, 0).unwrap();
    assert_eq!(env.velocity(), [0.0, 0.0]);
    assert!(SimConfig { near_goal_start_fraction: 1.5, ..SimConfig::default() }.validate().is_err());
}

const CFG: &str = r#"
scenario = "static-noh"
seed = 5
total_steps = 128
num_envs = 4
rollout_len = 16
minibatch_size = 32
epochs = 1
hidden = [8]
checkpoint_every = 1
lambda_psil = 1.0
lambda_fal = 0.1
psil_batch_size = 16
fal_batch_size = 16
psil_detach_std = true
symmetry_augment = true
symmetric_actor = true
[sim]
horizon = 12
near_goal_start_fraction = 0.5
[sim.contract]
action_squash = "tanh"
"#;

fn modules(
    c: &dfps_nav::rl::config::TrainConfig,
) -> Result<Vec<Box<dyn dfps_nav::rl::experience::ExperienceModule>>, String> {
    dfps_nav::rl::psil::experience_modules(c).map_err(|e| e.to_string())
}

#[test]
fn a_tanh_run_exports_its_squash_and_symmetry_logs_gradient_norms_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("c.toml");
    std::fs::write(&config, CFG).unwrap();
    let mut opts = TrainOptions {
        config,
        out: dir.path().join("run"),
        seed: None,
        steps: None,
        init_from: None,
        resume: false,
        overrides: Vec::new(),
        progress: false,
    };
    let t = run(&opts, &modules).unwrap();
    assert_eq!(t.env_steps, 128);
    let m = PolicyModel::load(&opts.out.join(files::POLICY)).unwrap();
    assert_eq!((m.contract.action_squash, m.symmetric), (ActionSquash::Tanh, true));
    let a = m.act(&vec![0.5; 184], &mut m.scratch()).unwrap();
    assert!(a.iter().all(|v| v.is_finite() && v.abs() < 1.0), "{a:?}");
    let metrics = std::fs::read_to_string(opts.out.join(files::METRICS)).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let last: Vec<&str> = metrics.lines().last().unwrap().split(',').collect();
    for col in ["grad_norm_ppo", "grad_norm_psil", "grad_norm_fal"] {
        let k = header.iter().position(|h| *h == col).unwrap_or_else(|| panic!("no {col} in {header:?}"));
        let v: f64 = last[k].parse().unwrap();
        assert!(v.is_finite() && v >= 0.0, "{col} = {v}");
    }
    let k = header.iter().position(|h| *h == "grad_norm_ppo").unwrap();
    assert!(last[k].parse::<f64>().unwrap() > 0.0);
    opts.resume = true;
    opts.steps = Some(192);
    let t = run(&opts, &modules).unwrap();
    assert_eq!(t.env_steps, 192);
}
