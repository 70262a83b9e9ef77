//! The real `local_planner` binary with the real planner core, driven over loopback DDS by a harness that
//! plays robot (360-beam `/scan`, `/odom`, `/tf`, latched `/tf_static`), global planner (`/plan`) and
//! bt_navigator (`follow_path` client):
//!
//! `local_planner --ros-args --params-file launch_docs/config/local_planner.yaml -r cmd_vel:=/robot/cmd_vel`
//! must publish on the remapped topic only, at 10 ± 1 Hz, never faster than 0.5 m/s, toward the goal in
//! free space, stop within 0.3 s of the scan stopping and at the goal, serve `follow_path` (success when
//! odometry reaches the goal, cancel stops the robot) and the parameter services, and on SIGINT publish a
//! final zero twist and exit 0.
//!
//! The model is a hand-built goal-seeking linear policy (`tests/common`), not a trained one: a random
//! actor would not point at the goal, and this test checks the node's plumbing and safety behaviour.

#[path = "common/mod.rs"]
mod common;
mod node_support;

use dfps_nav::node::Wire;
use msg_bridge::msgs::{self, FollowPathResult};
use node_support::*;
use ros2_client::action::GoalStatusEnum;
use ros2_client::parameters::raw::{self, ParameterType};
use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{ActionTypeName, Name, ServiceMapping, ServiceTypeName};
use std::cell::RefCell;
use std::io::Read;
use std::process::{Command, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

#[test]
fn node_binary_remaps_drives_stops_serves_follow_path_and_exits_on_sigint() {
    const DOMAIN: u16 = 63;
    if !enter_netns("node_binary_remaps_drives_stops_serves_follow_path_and_exits_on_sigint", DOMAIN) {
        return;
    }
    let (_dir, model) = common::goal_seeking_model_file(2.0, 1.0);
    let params = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_docs/config/local_planner.yaml");

    block_on_local_ok(async {
        let mut h = harness_node(DOMAIN, "harness").unwrap();
        let world = Rc::new(RefCell::new(World::default()));
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/robot/cmd_vel").unwrap();
        let unmapped = record_cmd_vel(&mut h, "/cmd_vel").unwrap();
        let plan_pub = publisher::<msgs::Path>(&mut h, "/plan", qos(true, false, 1)).unwrap();
        let client = h
            .create_action_client::<Wire<msgs::FollowPathGoal>, Wire<msgs::FollowPathResult>, Wire<msgs::FollowPathFeedback>>(
                ServiceMapping::Enhanced,
                &Name::parse("/follow_path").unwrap(),
                &ActionTypeName::new("nav2_msgs", "FollowPath"),
                dfps_nav::node::qos::action_client(),
            )
            .unwrap();

        let model_arg = format!("model_path:={}", model.display());
        let node = LocalPlanner::start(&[
            "--ros-args",
            "--params-file",
            params,
            "-r",
            "cmd_vel:=/robot/cmd_vel",
            "-p",
            &model_arg,
        ]);

        let result = async {
            // `plan` is volatile: republish until the node drives.
            let end = Instant::now() + Duration::from_secs(20);
            let mut driving = false;
            while Instant::now() < end && !driving {
                let _ = plan_pub.publish(Wire(straight_path([2.0, 0.0])));
                driving =
                    wait_until(Duration::from_millis(500), || cmd.borrow().iter().any(|(_, v)| norm(*v) > 0.0)).await;
            }
            assert!(driving, "no non-zero cmd_vel on /robot/cmd_vel within 20 s");

            let t0 = Instant::now();
            tokio::time::sleep(Duration::from_secs(3)).await;
            let w = between(&cmd, t0, Instant::now());
            let hz = w.len() as f64 / t0.elapsed().as_secs_f64();
            assert!((9.0..=11.0).contains(&hz), "cmd_vel at {hz:.2} Hz, expected 10 ± 1");
            assert!(w.iter().all(|(_, v)| norm(*v) <= 0.5 + 1e-6), "a command exceeded 0.5 m/s: {w:?}");
            let late = &w[w.len() / 2..];
            assert!(
                late.iter().all(|(_, v)| v[0] > 0.05 && v[1].abs() < 0.5 * v[0]),
                "not heading to the goal (+x): {late:?}"
            );
            assert!(unmapped.borrow().is_empty(), "the node published on /cmd_vel despite the remap");

            // Scan stops → zero within 0.3 s, and zeros from then on.
            world.borrow_mut().scans_on = false;
            let t_stop = Instant::now();
            tokio::time::sleep(Duration::from_millis(800)).await;
            let after = between(&cmd, t_stop, Instant::now());
            let first_zero = after.iter().find(|(_, v)| norm(*v) == 0.0).map(|(t, _)| t.duration_since(t_stop));
            assert!(first_zero.is_some_and(|d| d <= Duration::from_millis(300)), "stop after {first_zero:?}");
            assert!(between(&cmd, t_stop + first_zero.unwrap(), Instant::now()).iter().all(|(_, v)| norm(*v) == 0.0));

            // At the goal (scan back): zero within 0.3 s and no motion afterwards.
            {
                let mut w = world.borrow_mut();
                w.scans_on = true;
                w.pose = [2.0, 0.0];
            }
            let t_goal = Instant::now();
            tokio::time::sleep(Duration::from_millis(600)).await;
            let after = between(&cmd, t_goal, Instant::now());
            assert!(!after.is_empty() && after.iter().all(|(_, v)| norm(*v) == 0.0), "motion at the goal: {after:?}");

            // follow_path: drives, succeeds when odometry reaches the goal.
            world.borrow_mut().pose = [0.0, 0.0];
            assert!(poll_until_ready(Duration::from_secs(10), || client.goal_client().wait_for_service(&h)).await);
            let goal = || Wire(msgs::FollowPathGoal { path: straight_path([2.0, 0.0]), ..Default::default() });
            let (id, resp) =
                tokio::time::timeout(Duration::from_secs(10), client.async_send_goal(goal())).await.unwrap().unwrap();
            assert!(resp.accepted);
            let t_goal = Instant::now();
            assert!(
                wait_until(Duration::from_secs(3), || between(&cmd, t_goal, Instant::now())
                    .iter()
                    .any(|(_, v)| v[0] > 0.05))
                .await
            );
            world.borrow_mut().pose = [2.0, 0.0];
            let (status, r) =
                tokio::time::timeout(Duration::from_secs(10), client.async_request_result(id)).await.unwrap().unwrap();
            assert_eq!((status, r.0.error_code), (GoalStatusEnum::Succeeded, FollowPathResult::NONE));

            // Cancel stops the robot.
            world.borrow_mut().pose = [0.0, 0.0];
            let (id, _) =
                tokio::time::timeout(Duration::from_secs(10), client.async_send_goal(goal())).await.unwrap().unwrap();
            let t_goal = Instant::now();
            assert!(
                wait_until(Duration::from_secs(3), || between(&cmd, t_goal, Instant::now())
                    .iter()
                    .any(|(_, v)| v[0] > 0.05))
                .await
            );
            let t_cancel = Instant::now();
            let c = tokio::time::timeout(
                Duration::from_secs(10),
                client.async_cancel_goal(id, ros2_client::builtin_interfaces::Time::ZERO),
            )
            .await
            .unwrap()
            .unwrap();
            assert_eq!(c.goals_canceling.len(), 1);
            let (status, _) =
                tokio::time::timeout(Duration::from_secs(10), client.async_request_result(id)).await.unwrap().unwrap();
            assert_eq!(status, GoalStatusEnum::Canceled);
            assert!(
                wait_until(Duration::from_millis(300), || cmd
                    .borrow()
                    .last()
                    .is_some_and(|(t, v)| *t > t_cancel && norm(*v) == 0.0))
                .await
            );

            // Parameter services, as `ros2 param get/set` call them (Fast DDS's service layout here; the
            // Cyclone layout is covered by node_cyclone_peer): `-p` wins over the params file, and a change
            // at run time is refused with the reason.
            let svc = |name: &str, ty: &str| {
                (
                    Name::parse(&format!("/dfps_nav_local_planner/{name}")).unwrap(),
                    ServiceTypeName::new("rcl_interfaces", ty),
                )
            };
            let q = dfps_nav::node::qos::SERVICE;
            let (n, t) = svc("get_parameters", "GetParameters");
            let get = h
                .create_client::<GetParametersRequest, GetParametersResponse>(
                    ServiceMapping::Enhanced,
                    &n,
                    &t,
                    q.clone(),
                    q.clone(),
                )
                .unwrap();
            let (n, t) = svc("set_parameters", "SetParameters");
            let set = h
                .create_client::<SetParametersRequest, SetParametersResponse>(
                    ServiceMapping::Enhanced,
                    &n,
                    &t,
                    q.clone(),
                    q,
                )
                .unwrap();
            assert!(
                poll_until_ready(Duration::from_secs(10), || get.wait_for_service(&h)).await,
                "get_parameters not found"
            );
            assert!(
                poll_until_ready(Duration::from_secs(10), || set.wait_for_service(&h)).await,
                "set_parameters not found"
            );
            // `wait_for_service` sees the match from the client's side only: the node's response writer may
            // not have matched this client's reader yet, and a response sent before that is lost (DDS's
            // discovery is not symmetric; `ros2 param` has the same race). So a call that gets no answer is
            // sent again, as a user would; both calls here only read or are refused, so repeating is safe.
            macro_rules! call {
                ($client:expr, $req:expr) => {{
                    let mut answer = None;
                    for _ in 0..4 {
                        if let Ok(r) =
                            tokio::time::timeout(Duration::from_secs(3), $client.async_call_service($req)).await
                        {
                            answer = Some(r.unwrap());
                            break;
                        }
                    }
                    answer.expect("no answer to four calls, 3 s each")
                }};
            }
            let names = vec!["model_path".to_string(), "max_speed".to_string(), "no_such".to_string()];
            let v = call!(get, GetParametersRequest { names: names.clone() }).values;
            let types: Vec<u8> = v.iter().map(|v| v.ptype).collect();
            assert_eq!(types, vec![ParameterType::STRING, ParameterType::DOUBLE, ParameterType::NOT_SET]);
            assert_eq!((v[0].string_value.as_str(), v[1].double_value), (model.to_str().unwrap(), 0.5));
            let change =
                raw::Parameter { name: "max_speed".into(), value: ros2_client::ParameterValue::Double(0.3).into() };
            let r = call!(set, SetParametersRequest { parameter: vec![change.clone()] }).results;
            assert!(r.len() == 1 && !r[0].successful && r[0].reason.contains("restart"), "set max_speed: {r:?}");
        }
        .await;

        let log = node.sigint_and_expect_clean_exit(&cmd).await;
        assert!(log.contains("cmd_vel=/robot/cmd_vel"), "startup line must show the remap; log:\n{log}");
        // A clean run logs no errors: not for an unheard `local_goal` at every tick, not for entities that
        // outlive the participant at shutdown. (RustDDS's `leave_multicast_group` on exit is its own.)
        let errors: Vec<&str> =
            log.lines().filter(|l| l.contains(" ERROR ") && !l.contains("leave_multicast_group")).collect();
        assert!(errors.is_empty(), "{} error lines, first: {:?}", errors.len(), &errors[..errors.len().min(3)]);
        result
    });
}

/// Ctrl-Z then `fg` (here SIGSTOP then SIGCONT) interrupts RustDDS's `epoll_wait`, which ends its event loop
/// and discovery threads for good: the node used to go on ticking, deaf and mute. Now it notices, rebuilds
/// its participant, stops the robot once `cmd_vel` is matched again and drives on the next plan; SIGINT
/// still ends it with a final zero twist and exit 0.
#[test]
fn node_binary_rebuilds_its_participant_after_a_stop_and_continue() {
    const DOMAIN: u16 = 77;
    if !enter_netns("node_binary_rebuilds_its_participant_after_a_stop_and_continue", DOMAIN) {
        return;
    }
    let (_dir, model) = common::goal_seeking_model_file(2.0, 1.0);
    block_on_local_ok(async {
        let mut h = harness_node(DOMAIN, "harness").unwrap();
        let world = Rc::new(RefCell::new(World::default()));
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/cmd_vel").unwrap();
        let diag = record::<msgs::DiagnosticArray>(&mut h, "/diagnostics").unwrap();
        let plan_pub = publisher::<msgs::Path>(&mut h, "/plan", qos(true, false, 1)).unwrap();
        let node = LocalPlanner::start(&["--ros-args", "-p", &format!("model_path:={}", model.display())]);
        let pid = node.pid();
        // Republish the (volatile) plan until the node drives, from `since` on.
        let drive = |since: Instant| {
            let (plan_pub, cmd) = (&plan_pub, &cmd);
            async move {
                let end = Instant::now() + Duration::from_secs(20);
                while Instant::now() < end {
                    let _ = plan_pub.publish(Wire(straight_path([2.0, 0.0])));
                    let moving = || between(cmd, since, Instant::now()).iter().any(|(_, v)| v[0] > 0.05);
                    if wait_until(Duration::from_millis(500), moving).await {
                        return true;
                    }
                }
                false
            }
        };
        assert!(drive(Instant::now()).await, "no motion toward the goal within 20 s");

        let signal = |sig: &str| assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
        signal("-STOP");
        tokio::time::sleep(Duration::from_millis(300)).await;
        signal("-CONT");
        let t_cont = Instant::now();
        // The path is dropped with the dead participant: a zero twist once the new writer is matched.
        let zero = wait_until(Duration::from_secs(10), || {
            between(&cmd, t_cont, Instant::now()).first().is_some_and(|(_, v)| *v == [0.0, 0.0])
        })
        .await;
        assert!(
            zero,
            "no zero twist from the rebuilt participant within 10 s: {:?}",
            between(&cmd, t_cont, Instant::now())
        );
        assert!(drive(t_cont).await, "the node did not drive on a new plan after the rebuild");
        // A monitor sees that it happened.
        let rebuilt =
            || diag.borrow().iter().any(|(t, d)| *t > t_cont && d.status[0].value("dds_rebuilds") == Some("1"));
        assert!(wait_until(Duration::from_secs(3), rebuilt).await, "no /diagnostics report with dds_rebuilds 1");

        let log = node.sigint_and_expect_clean_exit(&cmd).await;
        assert!(log.contains("DDS transport lost") && log.contains("(rebuild 1)"), "log:\n{log}");
        assert!(log.contains("matched again after the rebuild"), "log:\n{log}");
    });
}

/// The `local_planner` binary as a child process (`RUST_LOG=info`), its stderr collected on a thread.
/// Killed when dropped, so a failed assertion does not leave the node running.
struct LocalPlanner {
    child: Option<std::process::Child>,
    log: Option<std::thread::JoinHandle<String>>,
}

impl LocalPlanner {
    fn start(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_local_planner"))
            .args(args)
            .env("RUST_LOG", "info")
            .stderr(Stdio::piped())
            .spawn()
            .expect("start local_planner");
        let mut stderr = child.stderr.take().unwrap();
        let log = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = stderr.read_to_string(&mut s);
            s
        });
        Self { child: Some(child), log: Some(log) }
    }

    fn pid(&self) -> String {
        self.child.as_ref().unwrap().id().to_string()
    }

    /// SIGINT, as Ctrl-C sends: the node must exit 0 and a final zero twist must reach `cmd`. Returns the
    /// node's log.
    async fn sigint_and_expect_clean_exit(mut self, cmd: &CmdLog) -> String {
        let n = cmd.borrow().len();
        let mut child = self.child.take().unwrap();
        Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
        let status = tokio::task::spawn_blocking(move || child.wait()).await.unwrap().unwrap();
        let log = self.log.take().unwrap().join().unwrap();
        assert!(status.success(), "local_planner exited with {status}; log:\n{log}");
        assert!(wait_until(Duration::from_secs(1), || cmd.borrow().len() > n).await, "no final twist; log:\n{log}");
        assert_eq!(cmd.borrow().last().unwrap().1, [0.0, 0.0]);
        log
    }
}

impl Drop for LocalPlanner {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn block_on_local_ok<F: std::future::Future<Output = ()>>(f: F) {
    dfps_nav::node::run::block_on_local(f).unwrap()
}

/// `local_planner --help` prints the command line, topics and every parameter, and exits 0 without joining
/// DDS (run inside its own network namespace all the same, should it start a node by mistake).
#[test]
fn help_lists_the_parameters_and_starts_no_node() {
    const DOMAIN: u16 = 75;
    if !enter_netns("help_lists_the_parameters_and_starts_no_node", DOMAIN) {
        return;
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_local_planner"))
        .arg("--help")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            panic!("local_planner --help still running after 10 s: it started the node");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut out = String::new();
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    assert!(status.success(), "{status:?}");
    assert!(out.contains("Usage: ros2 run dfps_nav local_planner"), "{out}");
    for p in dfps_nav::node::params::NodeParams::specs() {
        assert!(out.contains(&format!("  {} (", p.name)), "`{}` not in --help", p.name);
    }
}
