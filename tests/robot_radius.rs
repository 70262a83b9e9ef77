//! A policy sized for the robot (issue #34, item 4): a model trained as a wider disc records its radius, and
//! the planner core (hence the node, replay and demo) refuses a robot wider than the model's disc unless
//! footprint inflation shortens the ranges by exactly the difference.

mod common;

use common::*;
use dfps_nav::eval::{evaluate, EvalOptions};
use dfps_nav::model::PolicyModel;
use dfps_nav::planner::{Decision, Planner, PlannerConfig};
use dfps_nav::rl::distill::{distill, DistillConfig};
use dfps_nav::sim::{Scenario, SimConfig};

/// A distillation run of seconds, from a config file with `--set sim.contract.agent_radius=0.1`, as the
/// documented workflow runs it (launch_docs/README.md, "A policy for your robot's size").
const TINY_DISTILL: &str = r#"
scenarios = ["static"]
iterations = 1
episodes_per_iteration = 2
max_episode_steps = 10
epochs = 1
minibatch_size = 8
[mppi]
samples = 8
horizon = 4
[sim.contract]
goal = "plan"
"#;

fn planner_for(model: PolicyModel, robot_radius: f32, footprint_inflation: bool) -> Result<Planner, String> {
    Planner::new(model, PlannerConfig { robot_radius, footprint_inflation, ..Default::default() })
        .map_err(|e| e.to_string())
}

/// One tick facing a wall of ranges `wall` m all round: the smallest range the policy was shown.
fn clearance_shown(p: &mut Planner, wall: f32) -> f32 {
    let now = t(10.0);
    p.on_tf(&tf_static(0.0), true);
    p.on_tf(&tf_dynamic(now, 0.0, 0.0, 0.0), false);
    p.on_scan(&scan(now, "laser", 360, -std::f32::consts::PI, std::f32::consts::TAU / 360.0, |_| wall), now);
    p.on_odom(&odom(now, 0.0, 0.0, 0.0, 0.0), now);
    p.set_plan(straight_path(now, [0.0, 0.0], [2.0, 0.0])).unwrap();
    match p.step(t(10.05)) {
        Decision::Drive(c) => c.min_clearance,
        Decision::Stop(r) => panic!("should drive, stopped: {r}"),
    }
}

#[test]
fn a_model_distilled_at_another_radius_records_it_and_is_evaluated_at_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY_DISTILL).unwrap();
    let cfg = DistillConfig::load(&config, &["sim.contract.agent_radius=0.1".into()]).unwrap();
    assert_eq!(cfg.sim.agent_radius(), 0.1);
    let out = dir.path().join("run");
    distill(cfg.initial_model().unwrap(), &cfg, &out, false, |_| {}).unwrap();
    let model = PolicyModel::load(&out.join("policy.safetensors")).unwrap();
    assert_eq!(model.contract.agent_radius, 0.1, "the file records the radius it was distilled at");

    // `eval` without --sim-config takes the model's contract, radius included; a simulator of another
    // radius is refused with the fix named.
    let opts = EvalOptions {
        scenario: Scenario::Static,
        episodes: 2,
        sim: SimConfig { contract: model.contract, ..SimConfig::default() },
        ..Default::default()
    };
    assert_eq!(evaluate(&model, &opts).unwrap().agent_radius, 0.1);
    let e = evaluate(&model, &EvalOptions { sim: SimConfig::default(), ..opts }).unwrap_err().to_string();
    assert!(e.contains("radius 0.1 m") && e.contains("agent_radius = 0.1"), "{e}");

    // The planner drives it on a robot of 0.1 m as is, and refuses a 0.3 m one without inflation.
    planner_for(model.clone(), 0.1, false).unwrap();
    let e = planner_for(model, 0.3, false).unwrap_err();
    assert!(e.contains("robot_radius") && e.contains("agent_radius 0.1 m"), "{e}");
}

#[test]
fn a_robot_wider_than_the_model_is_refused_without_inflation_and_inflated_by_the_difference_with_it() {
    let mut model = goal_seeking_model(2.0, 1.0);
    model.contract.agent_radius = 0.1;

    let e = planner_for(model.clone(), 0.3, false).unwrap_err();
    for fix in ["footprint_inflation:=true", "--set sim.contract.agent_radius=0.3", "dfps-nav distill"] {
        assert!(e.contains(fix), "the refusal names `{fix}`: {e}");
    }
    // With inflation every range is 0.3 − 0.1 = 0.2 m shorter (not 0.3 − 0.05, the paper's disc).
    let mut p = planner_for(model.clone(), 0.3, true).unwrap();
    assert!((p.footprint_inflation() - 0.2).abs() < 1e-6, "{}", p.footprint_inflation());
    let shown = clearance_shown(&mut p, 0.7);
    assert!((shown - 0.5).abs() < 1e-4, "a wall 0.7 m away is shown at {shown} m");
    // A robot no wider than the model's disc is driven as is; inflation then takes nothing off.
    let mut p = planner_for(model.clone(), 0.08, false).unwrap();
    assert!((clearance_shown(&mut p, 0.7) - 0.7).abs() < 1e-4);
    assert_eq!(planner_for(model, 0.08, true).unwrap().footprint_inflation(), 0.0);

    // The paper's 5 cm model (every file without the key, the shipped ones): the old inflation.
    let paper = goal_seeking_model(2.0, 1.0);
    assert_eq!(paper.contract.agent_radius, 0.05);
    assert!(planner_for(paper.clone(), 0.3, false).unwrap_err().contains("agent_radius 0.05 m"));
    assert!((planner_for(paper, 0.3, true).unwrap().footprint_inflation() - 0.25).abs() < 1e-6);
}

/// The node's own start-up path (parameters → `load_planner`), without DDS: the shipped models start with
/// the built-in defaults and with the shipped parameter file, and a wider robot is refused unless inflated.
#[cfg(feature = "node")]
#[test]
fn the_node_refuses_a_wider_robot_at_start_and_starts_the_shipped_models() {
    use dfps_nav::node::dds_env::DdsEnv;
    use dfps_nav::node::planner_api::load_planner;
    use dfps_nav::node::run::NodeSetup;
    let root = env!("CARGO_MANIFEST_DIR");
    let dds = || DdsEnv::from_vars(None, Some("1".into()), None).unwrap();
    let setup = |args: &[&str]| {
        let mut argv = vec!["--ros-args"];
        argv.extend_from_slice(args);
        NodeSetup::from_args_and_env(argv, dds()).unwrap()
    };
    let yaml = format!("{root}/launch_docs/config/local_planner.yaml");
    for model in ["dfps_nav_plan.safetensors", "dfps_nav.safetensors"] {
        let m = format!("model_path:={root}/models/{model}");
        let p = load_planner(&setup(&["-p", &m])).unwrap();
        assert_eq!((p.contract().agent_radius, p.footprint_inflation()), (0.05, 0.0), "{model}");
        load_planner(&setup(&["--params-file", &yaml, "-p", &m])).unwrap();
        let e = load_planner(&setup(&["-p", &m, "-p", "robot_radius:=0.25"])).unwrap_err();
        assert!(e.contains("footprint_inflation:=true") && e.contains("sim.contract.agent_radius=0.25"), "{e}");
        let p =
            load_planner(&setup(&["-p", &m, "-p", "robot_radius:=0.25", "-p", "footprint_inflation:=true"])).unwrap();
        assert!((p.footprint_inflation() - 0.2).abs() < 1e-6, "{model}: {}", p.footprint_inflation());
    }
}

/// `dfps-nav train --set sim.contract.agent_radius=…`: the PPO run trains and exports at that radius, and a
/// checkpoint of the paper's disc (written before the key moved, like the shipped one) warm-starts it.
#[test]
fn a_ppo_run_at_another_radius_exports_it_and_warm_starts_from_the_papers_checkpoint() {
    use dfps_nav::rl::checkpoint::Checkpoint;
    use dfps_nav::rl::train::{files, run, TrainOptions};
    const CFG: &str = "scenario = \"static-noh\"\nseed = 5\ntotal_steps = 64\nnum_envs = 4\nrollout_len = 16\n\
                       minibatch_size = 32\nepochs = 1\nhidden = [8]\n[sim]\nhorizon = 20\n";
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("c.toml");
    std::fs::write(&config, CFG).unwrap();
    let opts = |out: &str, set: &[&str]| TrainOptions {
        config: config.clone(),
        out: dir.path().join(out),
        seed: None,
        steps: None,
        init_from: None,
        resume: false,
        overrides: set.iter().map(|s| s.to_string()).collect(),
        progress: false,
    };
    let wide = opts("wide", &["sim.contract.agent_radius=0.15"]);
    run(&wide, &|_| Ok(Vec::new())).unwrap();
    let model = PolicyModel::load(&wide.out.join(files::POLICY)).unwrap();
    assert_eq!(model.contract.agent_radius, 0.15);
    assert!(model.info.config.contains("agent_radius = 0.15"), "{}", model.info.config);

    // The old key is refused with its new name.
    let e = run(&opts("old", &["sim.agent_radius=0.15"]), &|_| Ok(Vec::new())).err().unwrap().to_string();
    assert!(e.contains("sim.contract.agent_radius"), "{e}");

    // The shipped checkpoint stores `[sim] agent_radius`: it reads as the 5 cm disc, and fine-tunes at 0.15 m.
    let ship = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/runs/ship/checkpoint.safetensors");
    let ck = Checkpoint::load(&ship).unwrap();
    assert!(ck.meta.config.contains("agent_radius"), "the shipped checkpoint predates the move");
    assert_eq!(ck.config().unwrap().sim.agent_radius(), 0.05);
    let mut tuned = opts("tuned", &["sim.contract.agent_radius=0.15", "total_steps=0", "hidden=[256, 256, 128]"]);
    tuned.init_from = Some(ship);
    let t = run(&tuned, &|_| Ok(Vec::new())).unwrap();
    assert_eq!(t.agent.actor, ck.agent.actor, "warm-started across radii");
    assert_eq!(PolicyModel::load(&tuned.out.join(files::POLICY)).unwrap().contract.agent_radius, 0.15);
}
