//! Simulator behaviour a user relies on: safe spawning, exact reproducibility, and a reward that ranks
//! behaviours the right way round.

use dfps_nav::sim::geometry::Disc;
use dfps_nav::sim::{episode_seed, Env, Outcome, Scenario, SimConfig, VecEnv, World};
use rand::SeedableRng;

#[test]
fn no_spawn_in_collision_over_10000_resets_per_scenario() {
    let cfg = SimConfig::default();
    for scenario in Scenario::ALL {
        for seed in 0..10_000u64 {
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(episode_seed(42, 0, seed));
            let w = World::generate(&cfg, scenario, &mut rng).unwrap_or_else(|e| panic!("{scenario} seed {seed}: {e}"));
            let ds = w.static_surface_distance(w.start[0], w.start[1]);
            let dg = w.static_surface_distance(w.goal[0], w.goal[1]);
            assert!(ds >= cfg.spawn_clearance, "{scenario} seed {seed}: start clearance {ds}");
            assert!(dg >= cfg.spawn_clearance, "{scenario} seed {seed}: goal clearance {dg}");
            let d_all = w.surface_distance(w.start[0], w.start[1]);
            assert!(
                d_all > cfg.reward.r_safe + cfg.agent_radius(),
                "{scenario} seed {seed}: dynamic disc at start ({d_all})"
            );
            let l = ((w.goal[0] - w.start[0]).powi(2) + (w.goal[1] - w.start[1]).powi(2)).sqrt();
            assert!(l >= cfg.min_start_goal_distance);
            assert_eq!(w.rects.is_empty(), !scenario.has_traps());
            assert_eq!(w.dynamic.is_empty(), !scenario.has_dynamic());
            assert!((5..=15).contains(&w.discs.len()));
            if scenario.has_traps() {
                assert_eq!(w.rects.len(), 6, "two H traps of three bars each");
            }
            if scenario.has_dynamic() {
                assert!((1..=3).contains(&w.dynamic.len()));
            }
        }
    }
}

#[test]
fn impossible_world_fails_loudly() {
    let mut cfg = SimConfig::default();
    cfg.static_count.lo = 60;
    cfg.static_count.hi = 60;
    cfg.static_radius.lo = 0.3;
    cfg.max_world_attempts = 20;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let err = World::generate(&cfg, Scenario::Static, &mut rng).unwrap_err();
    assert!(err.to_string().contains("too crowded"), "{err}");
}

fn scripted_actions(step: usize, n: usize) -> Vec<f32> {
    (0..n * 2).map(|k| (((step * 31 + k * 17) % 13) as f32 / 6.0) - 1.0).collect()
}

#[test]
fn same_seed_gives_the_same_episodes_bit_for_bit() {
    let cfg = SimConfig::default();
    let run = |seed: u64| {
        let mut v = VecEnv::new(&cfg, Scenario::Dynamic, 16, seed).unwrap();
        let mut trace: Vec<u32> = v.observations().iter().map(|x| x.to_bits()).collect();
        let mut records = vec![];
        for t in 0..300 {
            v.step(&scripted_actions(t, 16)).unwrap();
            trace.extend(v.observations().iter().map(|x| x.to_bits()));
            trace.extend(v.rewards().iter().map(|x| x.to_bits()));
            records.extend(v.finished().iter().copied());
        }
        (trace, records)
    };
    let (a, ra) = run(5);
    let (b, rb) = run(5);
    assert!(a == b, "same seed must reproduce observations and rewards exactly");
    assert_eq!(ra, rb);
    assert!(!ra.is_empty(), "episodes ended during the run");
    let (c, _) = run(6);
    assert!(a != c, "a different seed gives different episodes");
}

#[test]
fn any_episode_regenerates_from_its_indices() {
    let cfg = SimConfig::default();
    let mut v = VecEnv::new(&cfg, Scenario::Static, 4, 9).unwrap();
    for t in 0..400 {
        v.step(&scripted_actions(t, 4)).unwrap();
    }
    for (i, e) in v.envs().iter().enumerate() {
        // Rebuild env i's current episode from (seed, env index, episode index) alone.
        let mut rebuilt = Env::new(&cfg, Scenario::Static, 9, i).unwrap();
        rebuilt.reset_to(e.episode()).unwrap();
        let fresh = rebuilt.world();
        let now = e.world();
        assert_eq!(fresh.discs, now.discs);
        assert_eq!(fresh.rects, now.rects);
        assert_eq!((fresh.start, fresh.goal), (now.start, now.goal));
    }
    assert!(v.envs().iter().any(|e| e.episode() > 0), "some environment moved past its first episode");
}

#[test]
fn auto_reset_keeps_the_final_observation_and_records_the_episode() {
    let cfg = SimConfig::default();
    let mut v = VecEnv::new(&cfg, Scenario::Static, 8, 3).unwrap();
    let mut seen = 0;
    for t in 0..600 {
        v.step(&scripted_actions(t, 8)).unwrap();
        for r in v.finished() {
            seen += 1;
            assert!(v.terminated()[r.env] || v.truncated()[r.env]);
            assert_eq!(v.truncated()[r.env], r.outcome == Outcome::Timeout);
            // The new episode starts at rest; the final observation is the ended one's.
            let obs = &v.observations()[r.env * v.obs_dim()..(r.env + 1) * v.obs_dim()];
            assert_eq!(&obs[2..4], &[0.0, 0.0]);
            assert_ne!(v.final_observation(r.env), obs);
            assert!(r.path_length > 0.0 && r.start_goal_distance >= 1.0);
            assert!((r.time_s - r.steps as f32 * 0.1).abs() < 1e-4);
        }
    }
    assert!(seen > 0);
}

#[test]
fn stacked_scans_hold_the_previous_steps_scans_whether_or_not_each_step_was_observed() {
    use dfps_nav::sim::lidar::Lidar;
    let mut cfg = SimConfig::default();
    cfg.contract.scan_history = 3;
    let (n, d) = (cfg.contract.n_beams, cfg.contract.obs_dim());
    assert_eq!(d, 4 + 3 * n);
    let lidar = Lidar::new(n, cfg.contract.lidar_range);
    let scan_at = |env: &Env| {
        let mut s = vec![0.0; n];
        lidar.scan(env.world(), env.position()[0], env.position()[1], &mut s);
        s
    };
    let mut env = Env::new(&cfg, Scenario::Dynamic, 5, 0).unwrap();
    let mut obs = vec![0.0; d];
    // An episode's first observation repeats its first scan into the older frames.
    env.observe(&mut obs);
    let s0 = scan_at(&env);
    for k in 0..3 {
        assert_eq!(obs[4 + k * n..4 + (k + 1) * n], s0[..]);
    }
    // Observed every step: frame k is the scan of k steps ago (discs moved in between).
    env.step([0.5, 0.2]);
    let s1 = scan_at(&env);
    env.observe(&mut obs);
    assert_eq!((&obs[4..4 + n], &obs[4 + n..4 + 2 * n], &obs[4 + 2 * n..]), (&s1[..], &s0[..], &s0[..]));
    // Not observed at one step: the frame of that step is still the scan from where the agent stood.
    env.step([0.5, 0.2]);
    let s2 = scan_at(&env);
    env.step([0.5, 0.2]);
    let s3 = scan_at(&env);
    env.observe(&mut obs);
    assert_eq!((&obs[4..4 + n], &obs[4 + n..4 + 2 * n], &obs[4 + 2 * n..]), (&s3[..], &s2[..], &s1[..]));
    assert_ne!(s3, s1, "the agent and the discs moved");
    // A new episode starts its frames afresh.
    env.reset_next().unwrap();
    env.observe(&mut obs);
    assert_eq!(obs[4..4 + n], obs[4 + 2 * n..]);
}

// ---- reward ranking ----------------------------------------------------------------------------------

/// A fixed, open world: start (−0.6, −0.3), goal (0.6, −0.3), one disc up and to the right of the start.
fn ranking_world() -> World {
    World {
        half_size: 1.0,
        discs: vec![Disc { x: 0.0, y: 0.5, r: 0.2 }],
        rects: vec![],
        dynamic: vec![],
        start: [-0.6, -0.3],
        goal: [0.6, -0.3],
    }
}

/// Drive `env` with a velocity-tracking controller: `desired(pos, vel, t)` gives the wanted velocity and the
/// action is the acceleration that reaches it in one step. Returns (return, outcome).
fn drive(env: &mut Env, mut desired: impl FnMut([f32; 2], usize) -> [f32; 2]) -> (f32, Outcome) {
    let mut ret = 0.0;
    for t in 0..1000 {
        let (p, v) = (env.position(), env.velocity());
        let d = desired(p, t);
        let a = [(d[0] - v[0]) / 0.1, (d[1] - v[1]) / 0.1];
        let r = env.step(a);
        ret += r.reward;
        if let Some(rec) = r.record {
            assert!((rec.episode_return - ret).abs() < 1e-2);
            return (ret, rec.outcome);
        }
    }
    unreachable!("the horizon ends every episode")
}

fn toward(p: [f32; 2], target: [f32; 2], speed: f32) -> [f32; 2] {
    let (dx, dy) = (target[0] - p[0], target[1] - p[1]);
    let n = (dx * dx + dy * dy).sqrt().max(1e-9);
    let s = speed.min(n / 0.1); // do not overshoot in one step
    [dx / n * s, dy / n * s]
}

#[test]
fn reward_ranks_fast_over_slow_over_circling_over_colliding() {
    let cfg = SimConfig::default();
    let mut env = Env::new(&cfg, Scenario::StaticNoH, 0, 0).unwrap();
    let goal = ranking_world().goal;

    env.set_world(ranking_world());
    let (fast, o_fast) = drive(&mut env, |p, _| toward(p, goal, 0.5));
    env.set_world(ranking_world());
    let (slow, o_slow) = drive(&mut env, |p, _| toward(p, goal, 0.1));
    env.set_world(ranking_world());
    let centre = [-0.6, -0.1];
    let (circle, o_circle) = drive(&mut env, |p, _| {
        // Orbit (−0.6, −0.1) at radius 0.2 and full speed: tangent plus a radial correction.
        let (rx, ry) = (p[0] - centre[0], p[1] - centre[1]);
        let r = (rx * rx + ry * ry).sqrt().max(1e-6);
        let corr = (0.2 - r) * 2.0;
        [(-ry / r) * 0.45 + rx / r * corr, (rx / r) * 0.45 + ry / r * corr]
    });
    env.set_world(ranking_world());
    let (crash, o_crash) = drive(&mut env, |p, _| toward(p, [0.0, 0.5], 0.5));

    eprintln!("returns: fast {fast:.1}, slow {slow:.1}, circling {circle:.1}, colliding {crash:.1}");
    assert_eq!(
        (o_fast, o_slow, o_circle, o_crash),
        (Outcome::Success, Outcome::Success, Outcome::Timeout, Outcome::Collision)
    );
    assert!(fast > slow, "full speed straight ({fast}) must beat creeping ({slow})");
    assert!(slow > circle, "creeping to the goal ({slow}) must beat circling until timeout ({circle})");
    assert!(circle > crash, "circling until timeout ({circle}) must beat colliding ({crash})");
}

#[test]
fn nan_actions_do_not_poison_the_state() {
    let cfg = SimConfig::default();
    let mut env = Env::new(&cfg, Scenario::Static, 1, 0).unwrap();
    let r = env.step([f32::NAN, f32::INFINITY]);
    assert!(r.reward.is_finite());
    assert!(env.position().iter().all(|x| x.is_finite()));
    let mut obs = vec![0.0; 184];
    env.observe(&mut obs);
    assert!(obs.iter().all(|x| x.is_finite()));
}

/// A wider agent (`contract.agent_radius`, the one radius the world reads) collides, spawns and is planned for
/// at its own radius, and its reward keeps the paper's clearance from its edge.
#[test]
fn a_wider_agent_collides_spawns_and_plans_at_its_own_radius() {
    use dfps_nav::sim::global_plan::plan_for;
    let wide = {
        let mut c = SimConfig::default();
        c.contract.agent_radius = 0.1;
        c
    };
    let paper = SimConfig::default();
    assert_eq!((wide.agent_radius(), paper.agent_radius()), (0.1, 0.05));

    // Collision: a disc of radius 0.2 at the origin, the agent at rest on the +x axis.
    let world = World {
        half_size: 1.0,
        discs: vec![Disc { x: 0.0, y: 0.0, r: 0.2 }],
        rects: vec![],
        dynamic: vec![],
        start: [-0.7, -0.7],
        goal: [0.8, 0.8],
    };
    let step_at = |cfg: &SimConfig, surface: f32| {
        let mut env = Env::new(cfg, Scenario::StaticNoH, 1, 0).unwrap();
        env.set_world(world.clone());
        env.set_agent_state([0.2 + surface, 0.0], [0.0, 0.0]);
        env.step([0.0, 0.0])
    };
    let outcome = |cfg: &SimConfig, surface: f32| step_at(cfg, surface).record.map(|r| r.outcome);
    assert_eq!(outcome(&wide, 0.095), Some(Outcome::Collision), "0.095 m from the surface is inside a 0.1 m disc");
    assert_eq!(outcome(&wide, 0.105), None);
    assert_eq!(outcome(&paper, 0.095), None, "the paper's 5 cm disc clears it");
    assert_eq!(outcome(&paper, 0.045), Some(Outcome::Collision));
    // The obstacle terms see the distance from the wider agent's edge as the paper's disc would.
    let (w, p) = (step_at(&wide, 0.2).terms, step_at(&paper, 0.15).terms);
    assert!((w.obstacle_proximity - p.obstacle_proximity).abs() < 1e-5, "{w:?} vs {p:?}");
    assert!(w.obstacle_proximity < 0.0, "within rho0 of the edge");

    // Spawns and plans over many generated worlds: the start keeps 0.10 m beyond its edge from static surfaces
    // and dynamic_spawn_clearance from moving discs, and the A* plan keeps its centre a radius from every
    // static surface. The paper's disc comes closer on both, so the checks can fail.
    let clearances = |cfg: &SimConfig| {
        let (mut start, mut dynamic, mut plan) = (f32::INFINITY, f32::INFINITY, f32::INFINITY);
        for seed in 0..300u64 {
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(episode_seed(7, 0, seed));
            let w = World::generate(cfg, Scenario::Dynamic, &mut rng).unwrap();
            start = start.min(w.static_surface_distance(w.start[0], w.start[1]));
            start = start.min(w.static_surface_distance(w.goal[0], w.goal[1]));
            for d in &w.dynamic {
                dynamic = dynamic.min(d.disc.surface_distance(w.start[0], w.start[1]));
            }
            let path = plan_for(&w, cfg).expect("a reachable world has a plan");
            plan = path.iter().map(|q| w.static_surface_distance(q[0], q[1])).fold(plan, f32::min);
        }
        (start, dynamic, plan)
    };
    let (start, dynamic, plan) = clearances(&wide);
    assert!(start >= 0.2 - 1e-6, "start/goal {start} m from a static surface");
    assert!(dynamic >= 0.4 - 1e-6, "a moving disc {dynamic} m from the start");
    assert!(plan >= 0.1 - 1e-4, "the plan passes {plan} m from a static surface");
    let (start, dynamic, plan) = clearances(&paper);
    assert!(start < 0.2 && dynamic < 0.4 && plan < 0.1, "the paper's disc: {start} {dynamic} {plan}");
}

/// A radius the map cannot hold is an error at once (the config) or after a bounded number of worlds (the
/// generator), never an endless loop, and the message names the radius.
#[test]
fn a_radius_too_large_for_the_map_fails_loudly() {
    let mut cfg = SimConfig::default();
    cfg.contract.agent_radius = 0.4;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let e = World::generate(&cfg, Scenario::Static, &mut rng).unwrap_err().to_string();
    assert!(e.contains("agent radius 0.4 m") && e.contains("contract.agent_radius"), "{e}");
    cfg.contract.agent_radius = 0.5;
    let e = Env::new(&cfg, Scenario::Static, 1, 0).expect_err("a 0.5 m disc is refused").to_string();
    assert!(e.contains("contract.agent_radius"), "{e}");
    cfg.contract.agent_radius = 0.2;
    cfg.map_half_size = 0.3;
    let e = cfg.validate().unwrap_err();
    assert!(e.contains("below half of map_half_size"), "{e}");
}
