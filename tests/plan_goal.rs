//! The plan goal protocol (`contract.goal = "plan"`): the simulator plans A* on its static map at each reset
//! and shows the policy the planner core's carrot on that plan. These tests hold the two ends together: the
//! observation the trainer sees is the one the node computes on the robot, and the plan is one the robot can
//! follow.

mod common;

use dfps_nav::eval::{evaluate, EvalOptions, EVAL_ENV_INDEX};
use dfps_nav::planner::{Decision, Planner, PlannerConfig};
use dfps_nav::sim::global_plan::{episode_plan, plan_path};
use dfps_nav::sim::grid::OccupancyGrid;
use dfps_nav::sim::{Env, Scenario, SimConfig, World};
use dfps_nav::simrobot::{SimClock, SimRobot, SimRobotConfig};
use msg_bridge::contract::GOAL_OFFSET;
use msg_bridge::GoalProtocol;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

fn plan_config() -> SimConfig {
    let mut sim = SimConfig::default();
    sim.contract.goal = GoalProtocol::Plan;
    sim
}

/// The sim-robot publishes the simulator's plan on `/plan`, with `/tf` (map → odom → base_link), `/odom` and a
/// 360-beam `/scan`; the planner core turns them into the policy's goal. At every step of a driven episode the
/// simulator's own plan-protocol observation has the same goal, to float rounding of the TF chain.
#[test]
fn the_simulators_plan_goal_is_the_planner_cores_on_the_same_path_and_pose() {
    let sim = plan_config();
    let model = common::goal_seeking_model(2.0, 1.5);
    let cfg = PlannerConfig { lookahead_distance: sim.contract.lookahead_distance as f64, ..Default::default() };
    let mut compared = 0;
    let episodes = [Scenario::Static, Scenario::Dynamic].into_iter().flat_map(|s| (0..6).map(move |e| (s, e)));
    for (scenario, episode) in episodes {
        let seed = 4242;
        let mut robot = SimRobot::new(&sim, &SimRobotConfig::default(), scenario, seed, episode).unwrap();
        let mut env = Env::new(&sim, scenario, seed, EVAL_ENV_INDEX).unwrap();
        env.reset_to(episode).unwrap();
        let plan: Vec<[f32; 2]> = env.plan().iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
        assert_eq!(plan.as_slice(), robot.plan_points(), "{scenario} {episode}: the robot follows the sim's plan");
        assert!(plan.len() >= 2);

        let mut planner = Planner::new(model.clone(), cfg.clone()).unwrap();
        let mut clock = SimClock::new(sim.contract.dt);
        planner.on_tf(&robot.tf_static(), true);
        planner.set_plan(robot.plan(clock.now())).unwrap();
        let mut obs = vec![0.0; sim.contract.obs_dim()];
        for _ in 0..60 {
            if robot.done() {
                break;
            }
            let stamp = clock.now();
            planner.on_tf(&robot.tf(stamp), false);
            planner.on_odom(&robot.odom(stamp), stamp);
            planner.on_scan(&robot.scan(stamp), stamp);
            let c = match planner.step(stamp) {
                Decision::Drive(c) => c,
                Decision::Stop(why) => {
                    eprintln!("{scenario} {episode}: stopped after {compared} steps: {why}");
                    break;
                }
            };
            env.set_agent_state(robot.position(), robot.velocity());
            env.observe(&mut obs);
            let (sim_goal, core_goal) = ([obs[GOAL_OFFSET], obs[GOAL_OFFSET + 1]], c.local_goal);
            for k in 0..2 {
                assert!(
                    (sim_goal[k] as f64 - core_goal[k]).abs() < 1e-4,
                    "{scenario} {episode}: simulator goal {sim_goal:?} vs planner core {core_goal:?}"
                );
            }
            // The carrot is on the plan, at most lookahead_distance away.
            assert!(sim_goal[0].hypot(sim_goal[1]) <= sim.contract.lookahead_distance + 1e-4);
            compared += 1;
            robot.apply([c.velocity[0] as f64, c.velocity[1] as f64]);
            clock.advance();
        }
    }
    eprintln!("{compared} steps compared");
    assert!(compared > 100, "only {compared} steps compared");
}

/// On generated worlds of every family: whenever the generator promised a reachable goal, A* finds a path,
/// it starts and ends at the episode's start and goal, and no point of it (sampled along every segment) lies
/// in a cell the agent cannot occupy.
#[test]
fn a_star_finds_every_promised_path_and_never_enters_an_inflated_cell() {
    let sim = SimConfig::default();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
    for scenario in Scenario::ALL {
        for _ in 0..50 {
            let w = World::generate(&sim, scenario, &mut rng).unwrap();
            let plan = plan_path(&w, sim.agent_radius(), sim.grid_resolution, sim.plan_clearance)
                .unwrap_or_else(|| panic!("{scenario}: no path in a world generated as reachable"));
            assert_eq!((plan[0], *plan.last().unwrap()), (w.start, w.goal));
            assert_eq!(episode_plan(&w, &sim), plan);
            let mut grid = OccupancyGrid::new(w.half_size, sim.grid_resolution);
            grid.rasterise(&w, sim.agent_radius());
            let (start_cell, goal_cell) = (grid.cell_of(w.start), grid.cell_of(w.goal));
            for s in plan.windows(2) {
                for k in 0..=40 {
                    let t = (k as f32 + 0.37) / 41.37;
                    let q = [s[0][0] + t * (s[1][0] - s[0][0]), s[0][1] + t * (s[1][1] - s[0][1])];
                    let cell = grid.cell_of(q);
                    if cell == start_cell || cell == goal_cell {
                        continue;
                    }
                    assert!(
                        grid.is_free(cell.0, cell.1),
                        "{scenario}: the plan enters inflated cell {cell:?} at {q:?}"
                    );
                }
            }
        }
    }
}

/// A model is evaluated in its own protocol unless told otherwise, and a model fed the other protocol's goals
/// gets a warning in the report (and still runs).
#[test]
fn eval_warns_when_a_model_is_fed_the_other_protocols_goals() {
    let model = common::goal_seeking_model(2.0, 1.5);
    assert_eq!(model.contract.goal, GoalProtocol::Direct);
    let opts =
        |sim: SimConfig| EvalOptions { scenario: Scenario::StaticNoH, episodes: 4, seed: 5, sim, ..Default::default() };
    let direct = evaluate(&model, &opts(SimConfig::default())).unwrap();
    assert_eq!((direct.goal, direct.goal_warning.as_deref()), ("direct", None));
    let plan = evaluate(&model, &opts(plan_config())).unwrap();
    assert_eq!(plan.goal, "plan");
    assert_eq!(plan.lookahead_distance, Some(0.8));
    let w = plan.goal_warning.expect("a direct-goal model on plan goals is warned about");
    assert!(w.contains("`direct`") && w.contains("`plan`"), "{w}");
    let json = serde_json::to_value(&plan.metrics).unwrap();
    assert!(json.get("sr").is_some());

    let mut plan_model = model.clone();
    plan_model.contract.goal = GoalProtocol::Plan;
    assert_eq!(evaluate(&plan_model, &opts(plan_config())).unwrap().goal_warning, None);
    // The planner core says the same to the node: it always feeds the plan protocol.
    let p = Planner::new(model, PlannerConfig::default()).unwrap();
    assert!(p.goal_protocol_warning().is_some());
    let p = Planner::new(plan_model.clone(), PlannerConfig::default()).unwrap();
    assert_eq!(p.goal_protocol_warning(), None);
    let p = Planner::new(plan_model, PlannerConfig { lookahead_distance: 0.5, ..Default::default() }).unwrap();
    assert!(p.goal_protocol_warning().unwrap().contains("lookahead_distance"));
}
