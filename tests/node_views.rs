//! The node's views over DDS loopback, with the real planner core (a hand-built goal-seeking policy from
//! `tests/common`): while the node drives, `local_plan` (remapped here, to show it can be) arrives in
//! `odom_frame` with `local_plan_steps + 1` poses starting at the robot, `received_global_plan` in the plan's
//! `global_frame` with the poses sent, and `~/policy_scan` in `base_frame` with the contract's `n_beams`
//! bins clipped to its LiDAR range.
//!
//! Runs inside `unshare -rn` (own network namespace, loopback only) on its own ROS_DOMAIN_ID.

#[path = "common/mod.rs"]
mod common;
mod node_support;

use dfps_nav::node::planner_api::load_planner;
use dfps_nav::node::run::{block_on_local, run, NodeSetup, RunOptions};
use msg_bridge::contract::ObservationContract;
use msg_bridge::msgs;
use node_support::*;
use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

#[test]
fn node_publishes_local_plan_received_global_plan_and_policy_scan_while_driving() {
    const DOMAIN: u16 = 85;
    const STEPS: usize = 8;
    if !enter_netns("node_publishes_local_plan_received_global_plan_and_policy_scan_while_driving", DOMAIN) {
        return;
    }
    let _ =
        env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn,rustdds=off,ros2_client=off"))
            .is_test(true)
            .try_init();
    let (_dir, model) = common::goal_seeking_model_file(2.0, 1.0);
    let model_arg = format!("model_path:={}", model.display());
    let steps_arg = format!("local_plan_steps:={STEPS}");
    let setup = NodeSetup::from_args_and_env(
        ["--ros-args", "-p", &model_arg, "-p", &steps_arg, "-r", "local_plan:=/viz/local_plan"],
        dds(DOMAIN),
    )
    .unwrap();
    assert_eq!(setup.topics.local_plan, "/viz/local_plan");
    assert_eq!(setup.topics.received_global_plan, "/received_global_plan");
    assert_eq!(setup.topics.policy_scan, "/dfps_nav_local_planner/policy_scan");
    let robot = [0.4, -0.3];
    block_on_local(async {
        let mut h = harness_node(DOMAIN, "rviz").unwrap();
        let world = Rc::new(RefCell::new(World { pose: robot, ..Default::default() }));
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/cmd_vel").unwrap();
        let local = record::<msgs::Path>(&mut h, "/viz/local_plan").unwrap();
        let global = record::<msgs::Path>(&mut h, "/received_global_plan").unwrap();
        let scans = record::<msgs::LaserScan>(&mut h, "/dfps_nav_local_planner/policy_scan").unwrap();
        let plan_pub = publisher::<msgs::Path>(&mut h, "/plan", qos(true, false, 1)).unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;

        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let node_setup = setup.clone();
        let node = std::thread::spawn(move || {
            let planner = load_planner(&node_setup).unwrap();
            block_on_local(run(&node_setup, planner, RunOptions::default(), async {
                let _ = stop_rx.await;
            }))
            .unwrap()
            .unwrap()
        });

        // `plan` is volatile: republish until the node drives and all three views have come.
        let sent = straight_path([2.0, 0.5]);
        let end = Instant::now() + Duration::from_secs(30);
        let all_came = loop {
            let _ = plan_pub.publish(dfps_nav::node::Wire(sent.clone()));
            let ok = wait_until(Duration::from_millis(500), || {
                cmd.borrow().iter().any(|(_, v)| norm(*v) > 0.01)
                    && local.borrow().iter().filter(|(_, p)| !p.poses.is_empty()).count() >= 5
                    && !global.borrow().is_empty()
                    && scans.borrow().len() >= 5
            })
            .await;
            if ok || Instant::now() >= end {
                break ok;
            }
        };
        let _ = stop_tx.send(());
        let stats = node.join().unwrap();
        assert!(
            all_came,
            "views missing after 30 s: {} cmd_vel, {} local_plan, {} received_global_plan, {} policy_scan ({} ticks)",
            cmd.borrow().len(),
            local.borrow().len(),
            global.borrow().len(),
            scans.borrow().len(),
            stats.ticks
        );

        // local_plan: odom frame, steps + 1 poses, the first at the robot, each step within v_max·dt.
        let c = ObservationContract::default();
        for (_, p) in local.borrow().iter().filter(|(_, p)| !p.poses.is_empty()) {
            assert_eq!(p.header.frame_id, "odom");
            assert_eq!(p.poses.len(), STEPS + 1, "{p:?}");
            let first = p.poses[0].pose.position;
            assert!((first.x - robot[0]).abs() < 1e-9 && (first.y - robot[1]).abs() < 1e-9, "{first:?}");
            for w in p.poses.windows(2) {
                let (a, b) = (w[0].pose.position, w[1].pose.position);
                assert!((b.x - a.x).hypot(b.y - a.y) <= (c.v_max * c.dt) as f64 + 1e-6, "{p:?}");
                assert_eq!(w[1].header.frame_id, "odom");
            }
            // Heading toward the plan's end (up and to the right of the robot).
            let last = p.poses[STEPS].pose.position;
            assert!(last.x > first.x, "{p:?}");
        }

        // received_global_plan: the plan as sent, in its frame (global_frame).
        for (_, g) in global.borrow().iter() {
            assert_eq!(g.header.frame_id, "map");
            assert_eq!(g.poses.len(), sent.poses.len());
            for (a, b) in g.poses.iter().zip(&sent.poses) {
                assert_eq!(a.pose.position, b.pose.position);
            }
        }

        // policy_scan: base frame, n_beams bins at the contract's angles, clipped to its range (the harness's
        // free space reads 3 m, so every bin reads the LiDAR range).
        for (_, s) in scans.borrow().iter() {
            assert_eq!(s.header.frame_id, "base_link");
            assert_eq!(s.ranges.len(), c.n_beams);
            assert_eq!((s.angle_min, s.angle_increment, s.range_max), (0.0, c.beam_increment(), c.lidar_range));
            assert!(s.ranges.iter().all(|r| *r == c.lidar_range), "{:?}", &s.ranges[..8]);
        }
    })
    .unwrap();
}
