//! The node's DDS plumbing end to end over loopback, with a scripted planner in the same process: topic
//! names and QoS match a ROS-style harness (reliable `cmd_vel`, best-effort `scan`, transient-local
//! `/tf_static` received as a late joiner), the 10 Hz loop, stop-on-stale-scan, topic mode, and the whole
//! `follow_path` action (feedback, success, cancel, invalid path, failure, preemption) with Jazzy error
//! codes. The planner here is a deterministic stand-in so the test checks the node, not a policy; the real
//! binary with the real planner is exercised in `node_binary.rs`.
//!
//! Each test runs inside `unshare -rn` (own network namespace, loopback only) on its own ROS_DOMAIN_ID.

mod node_support;

use dfps_nav::node::planner_api::{Command, Decision, PlannerCore, StopReason};
use dfps_nav::node::run::{block_on_local, run, NodeSetup, RunOptions, RunStats};
use dfps_nav::node::Wire;
use msg_bridge::msgs::{self, FollowPathResult};
use node_support::*;
use ros2_client::action::GoalStatusEnum;
use ros2_client::{ActionTypeName, Name, ServiceMapping};
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What the stand-in planner saw, for assertions from the test thread.
#[derive(Debug, Default)]
struct Seen {
    static_tf: bool,
    scan_beams: usize,
    speed_limit: Option<f64>,
}

/// Drives straight at the plan's last pose at 0.3 m/s (map = odom), stops on a scan older than 0.2 s,
/// succeeds within 0.1 m. Enough behaviour to exercise every branch of the node.
struct StandIn {
    seen: Arc<Mutex<Seen>>,
    goal: Option<[f64; 2]>,
    pose: [f64; 2],
    last_scan: f64,
}

impl PlannerCore for StandIn {
    fn set_plan(&mut self, path: msgs::Path) -> Result<(), String> {
        let last = path.poses.last().ok_or("empty")?;
        self.goal = Some([last.pose.position.x, last.pose.position.y]);
        Ok(())
    }
    fn clear_plan(&mut self) {
        self.goal = None;
    }
    fn on_scan(&mut self, scan: &msgs::LaserScan, now: f64) {
        self.last_scan = now;
        self.seen.lock().unwrap().scan_beams = scan.ranges.len();
    }
    fn on_odom(&mut self, odom: &msgs::Odometry, _now: f64) {
        self.pose = [odom.pose.pose.position.x, odom.pose.pose.position.y];
    }
    fn on_tf(&mut self, tf: &msgs::TFMessage, is_static: bool) {
        if is_static && tf.transforms.iter().any(|t| t.child_frame_id == "laser") {
            self.seen.lock().unwrap().static_tf = true;
        }
    }
    fn on_speed_limit(&mut self, lim: &msgs::SpeedLimit) -> Result<(), String> {
        self.seen.lock().unwrap().speed_limit = Some(lim.speed_limit);
        Ok(())
    }
    fn step(&mut self, now: f64) -> Decision {
        let Some(g) = self.goal else { return Decision::Stop(StopReason::NoPlan) };
        if now - self.last_scan > 0.2 {
            return Decision::Stop(StopReason::StaleScan(now - self.last_scan));
        }
        let d = [g[0] - self.pose[0], g[1] - self.pose[1]];
        let dist = d[0].hypot(d[1]);
        if dist < 0.1 {
            return Decision::Stop(StopReason::GoalReached);
        }
        let s = 0.3 / dist;
        Decision::Drive(Command {
            velocity: [(d[0] * s) as f32, (d[1] * s) as f32],
            local_goal: d,
            distance_to_goal: dist,
            speed: 0.3,
            action: [0.0, 0.0],
            min_clearance: 1.0,
            escaping: false,
            guard_limited: false,
            shielded: false,
            moving_obstacles: 0,
        })
    }
}

/// Start the node on its own thread; returns the shutdown trigger and the join handle.
fn start_node(
    setup: NodeSetup,
    seen: Arc<Mutex<Seen>>,
) -> (tokio::sync::oneshot::Sender<()>, std::thread::JoinHandle<RunStats>) {
    let _ =
        env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn,rustdds=off,ros2_client=off"))
            .is_test(true)
            .try_init();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let h = std::thread::spawn(move || {
        let planner = StandIn { seen, goal: None, pose: [0.0, 0.0], last_scan: f64::NEG_INFINITY };
        block_on_local(run(&setup, planner, RunOptions::default(), async {
            let _ = rx.await;
        }))
        .unwrap()
        .unwrap()
    });
    (tx, h)
}

#[test]
fn node_topic_mode_rate_speed_direction_and_stale_scan_stop() {
    const DOMAIN: u16 = 61;
    if !enter_netns("node_topic_mode_rate_speed_direction_and_stale_scan_stop", DOMAIN) {
        return;
    }
    let seen = Arc::new(Mutex::new(Seen::default()));
    let setup = NodeSetup::from_args_and_env(["--ros-args", "-r", "cmd_vel:=/robot/cmd_vel"], dds(DOMAIN)).unwrap();
    assert_eq!(setup.topics.cmd_vel, "/robot/cmd_vel");
    block_on_local(async {
        let mut h = harness_node(DOMAIN, "harness").unwrap();
        let world = Rc::new(RefCell::new(World::default()));
        // The robot (with its latched /tf_static) is up before the planner starts.
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/robot/cmd_vel").unwrap();
        let diag = record::<msgs::DiagnosticArray>(&mut h, "/diagnostics").unwrap();
        let plan_pub = publisher::<msgs::Path>(&mut h, "/plan", qos(true, false, 1)).unwrap();
        let limit_pub = publisher::<msgs::SpeedLimit>(&mut h, "/speed_limit", qos(true, false, 10)).unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let (stop, join) = start_node(setup, Arc::clone(&seen));

        // `plan` is volatile: republish until the node has matched and starts driving.
        let started = {
            let end = Instant::now() + Duration::from_secs(20);
            loop {
                let _ = plan_pub.publish(Wire(straight_path([2.0, 0.0])));
                let _ = limit_pub.publish(Wire(msgs::SpeedLimit {
                    speed_limit: 42.0,
                    percentage: true,
                    ..Default::default()
                }));
                if wait_until(Duration::from_millis(500), || cmd.borrow().iter().any(|(_, v)| norm(*v) > 0.0)).await {
                    break true;
                }
                if Instant::now() > end {
                    break false;
                }
            }
        };
        assert!(started, "no non-zero cmd_vel within 20 s of starting the node");
        let t0 = Instant::now();
        tokio::time::sleep(Duration::from_secs(3)).await;
        let window = between(&cmd, t0, Instant::now());
        let hz = window.len() as f64 / t0.elapsed().as_secs_f64();
        assert!((9.0..=11.0).contains(&hz), "cmd_vel at {hz:.2} Hz, expected 10 ± 1");
        assert!(window.iter().all(|(_, v)| norm(*v) <= 0.5 + 1e-9), "a command exceeded 0.5 m/s");
        assert!(window.iter().all(|(_, v)| v[0] > 0.25 && v[1].abs() < 1e-6), "commands must point at the goal (+x)");
        {
            let s = seen.lock().unwrap();
            assert!(s.static_tf, "/tf_static (transient local) was not received by the late-joining node");
            assert_eq!(s.scan_beams, 360);
            assert_eq!(s.speed_limit, Some(42.0));
        }
        // /diagnostics while driving: OK, topic mode, the commanded speed, once a second (and nothing
        // between: the state did not change).
        let driving = statuses(&diag, t0, Instant::now());
        assert!((2..=4).contains(&driving.len()), "{} reports in 3 s of driving, expected ~1 Hz", driving.len());
        for s in &driving {
            assert_eq!(s.name, "dfps_nav_local_planner: local planner");
            assert_eq!((s.level, s.value("mode"), s.value("state")), (0, Some("topic"), Some("driving")), "{s:?}");
            assert_eq!(s.value("speed"), Some("0.300"), "{s:?}");
        }
        let rate: f64 = driving.last().unwrap().value("control_rate_hz").unwrap().parse().unwrap();
        assert!((9.0..=11.0).contains(&rate), "reported control rate {rate}");

        // Scan stops: a zero command within 0.3 s, and nothing but zeros afterwards.
        world.borrow_mut().scans_on = false;
        let t_stop = Instant::now();
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let after = between(&cmd, t_stop, Instant::now());
        let first_zero = after.iter().find(|(_, v)| norm(*v) == 0.0).map(|(t, _)| t.duration_since(t_stop));
        assert!(first_zero.is_some_and(|d| d <= Duration::from_millis(300)), "zero cmd_vel after {first_zero:?}");
        let zero_at = t_stop + first_zero.unwrap();
        assert!(between(&cmd, zero_at, Instant::now()).iter().all(|(_, v)| norm(*v) == 0.0));
        assert!(after.len() >= 5, "stopped robot must keep receiving zeros at the loop rate while a plan is active");
        // ... and /diagnostics says why, as an error, within the same 0.3 s.
        let stopped = statuses(&diag, t_stop, Instant::now());
        let first = stopped.iter().position(|s| s.value("state") == Some("stale_scan"));
        let first = first.unwrap_or_else(|| panic!("no stale_scan report after the scan stopped: {stopped:?}"));
        assert_eq!(stopped[first].level, msgs::DiagnosticStatus::ERROR);
        assert!(stopped[first].message.contains("scan"), "{:?}", stopped[first]);
        let reported_at = diag
            .borrow()
            .iter()
            .find(|(t, a)| *t >= t_stop && a.status[0].value("state") == Some("stale_scan"))
            .unwrap()
            .0;
        assert!(reported_at - t_stop <= Duration::from_millis(300), "stop reported after {:?}", reported_at - t_stop);

        // Scans resume at the goal: one zero within 0.3 s, then the node goes quiet (plan finished).
        {
            let mut w = world.borrow_mut();
            w.pose = [2.0, 0.0];
            w.scans_on = true;
        }
        let t_goal = Instant::now();
        tokio::time::sleep(Duration::from_millis(800)).await;
        let after = between(&cmd, t_goal, Instant::now());
        assert!(after.iter().all(|(_, v)| norm(*v) == 0.0), "no motion at the goal: {after:?}");
        let last = cmd.borrow().last().cloned().unwrap();
        assert_eq!(last.1, [0.0, 0.0]);
        let at_goal = statuses(&diag, t_goal, Instant::now());
        assert!(
            at_goal.iter().any(|s| s.value("state") == Some("goal_reached")) && at_goal.last().unwrap().level == 0,
            "{at_goal:?}"
        );

        // Clean shutdown publishes a final zero twist.
        let n_before = cmd.borrow().len();
        stop.send(()).unwrap();
        let stats = tokio::task::spawn_blocking(move || join.join().unwrap()).await.unwrap();
        assert!(wait_until(Duration::from_secs(2), || cmd.borrow().len() > n_before).await, "no final twist");
        assert_eq!(cmd.borrow().last().unwrap().1, [0.0, 0.0]);
        assert!(stats.scans > 20, "{stats:?}");
        assert!(
            wait_until(Duration::from_secs(2), || diag
                .borrow()
                .last()
                .is_some_and(|(_, a)| a.status[0].value("state") == Some("shutdown")))
            .await,
            "the last /diagnostics report must say the node shut down"
        );
    })
    .unwrap();
}

/// The node's `/diagnostics` statuses that arrived between `from` and `to`.
fn statuses(
    log: &RefCell<Vec<(Instant, msgs::DiagnosticArray)>>,
    from: Instant,
    to: Instant,
) -> Vec<msgs::DiagnosticStatus> {
    let log = log.borrow();
    log.iter().filter(|(t, _)| (from..to).contains(t)).flat_map(|(_, a)| a.status.iter().cloned()).collect()
}

type Goal = Wire<msgs::FollowPathGoal>;
type Res = Wire<msgs::FollowPathResult>;
type Fb = Wire<msgs::FollowPathFeedback>;

#[test]
fn node_follow_path_action_succeeds_cancels_fails_and_preempts() {
    const DOMAIN: u16 = 62;
    if !enter_netns("node_follow_path_action_succeeds_cancels_fails_and_preempts", DOMAIN) {
        return;
    }
    let seen = Arc::new(Mutex::new(Seen::default()));
    let setup = NodeSetup::from_args_and_env(["--ros-args", "-p", "failure_tolerance:=0.3"], dds(DOMAIN)).unwrap();
    block_on_local(async {
        let mut h = harness_node(DOMAIN, "bt_navigator_stand_in").unwrap();
        let world = Rc::new(RefCell::new(World::default()));
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/cmd_vel").unwrap();
        let client = h
            .create_action_client::<Goal, Res, Fb>(
                ServiceMapping::Enhanced,
                &Name::parse("/follow_path").unwrap(),
                &ActionTypeName::new("nav2_msgs", "FollowPath"),
                dfps_nav::node::qos::action_client(),
            )
            .unwrap();
        let (stop, join) = start_node(setup, seen);
        let waited = poll_until_ready(Duration::from_secs(20), || client.goal_client().wait_for_service(&h)).await;
        assert!(waited, "follow_path action server not discovered within 20 s");
        tokio::time::sleep(Duration::from_millis(300)).await;
        let goal = |to: [f64; 2]| Wire(msgs::FollowPathGoal { path: straight_path(to), ..Default::default() });
        let send = |g: Goal| {
            let c = &client;
            async move { tokio::time::timeout(Duration::from_secs(10), c.async_send_goal(g)).await.unwrap().unwrap() }
        };
        let result = |id| {
            let c = &client;
            async move { tokio::time::timeout(Duration::from_secs(10), c.async_request_result(id)).await.unwrap().unwrap() }
        };

        // 1. Success: drives with feedback, succeeds once odometry is at the goal.
        let (id, resp) = send(goal([2.0, 0.0])).await;
        assert!(resp.accepted);
        let fb = tokio::time::timeout(Duration::from_secs(5), futures::StreamExt::next(&mut Box::pin(client.feedback_stream(id))))
            .await
            .expect("feedback within 5 s")
            .unwrap()
            .unwrap();
        assert!((fb.0.distance_to_goal - 2.0).abs() < 0.1 && (fb.0.speed - 0.3).abs() < 1e-6, "{fb:?}");
        assert!(wait_until(Duration::from_secs(3), || cmd.borrow().iter().any(|(_, v)| v[0] > 0.25)).await);
        world.borrow_mut().pose = [2.0, 0.0];
        let (status, r) = result(id).await;
        assert_eq!(status, GoalStatusEnum::Succeeded);
        assert_eq!(r.0.error_code, FollowPathResult::NONE);
        world.borrow_mut().pose = [0.0, 0.0];

        // 2. Cancel stops the robot.
        let (id, _) = send(goal([2.0, 0.0])).await;
        assert!(wait_until(Duration::from_secs(3), || cmd.borrow().last().is_some_and(|(_, v)| v[0] > 0.25)).await);
        let t_cancel = Instant::now();
        let c = tokio::time::timeout(Duration::from_secs(5), client.async_cancel_goal(id, ros2_client::builtin_interfaces::Time::ZERO))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(c.goals_canceling.len(), 1);
        let (status, _) = result(id).await;
        assert_eq!(status, GoalStatusEnum::Canceled);
        assert!(wait_until(Duration::from_millis(300), || cmd.borrow().last().is_some_and(|(t, v)| *t > t_cancel && norm(*v) == 0.0)).await);
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert!(between(&cmd, t_cancel + Duration::from_millis(150), Instant::now()).iter().all(|(_, v)| norm(*v) == 0.0));

        // 3. An empty path fails with INVALID_PATH.
        let (id, _) = send(Wire(msgs::FollowPathGoal::default())).await;
        let (status, r) = result(id).await;
        assert_eq!((status, r.0.error_code), (GoalStatusEnum::Aborted, FollowPathResult::INVALID_PATH));

        // 4. Losing the scan for longer than failure_tolerance fails with NO_VALID_CONTROL.
        let (id, _) = send(goal([2.0, 0.0])).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        world.borrow_mut().scans_on = false;
        let (status, r) = result(id).await;
        assert_eq!((status, r.0.error_code), (GoalStatusEnum::Aborted, FollowPathResult::NO_VALID_CONTROL), "{}", r.0.error_msg);
        world.borrow_mut().scans_on = true;

        // 5. A new goal preempts the running one.
        let (old, _) = send(goal([2.0, 0.0])).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let (new, _) = send(goal([0.0, 2.0])).await;
        let (status, _) = result(old).await;
        assert_eq!(status, GoalStatusEnum::Aborted);
        assert!(wait_until(Duration::from_secs(2), || cmd.borrow().last().is_some_and(|(_, v)| v[1] > 0.25)).await, "new goal (+y) not driven");
        world.borrow_mut().pose = [0.0, 2.0];
        assert_eq!(result(new).await.0, GoalStatusEnum::Succeeded);

        stop.send(()).unwrap();
        tokio::task::spawn_blocking(move || join.join().unwrap()).await.unwrap();
    })
    .unwrap();
}

#[test]
fn node_use_sim_time_waits_for_clock_then_drives() {
    const DOMAIN: u16 = 64;
    if !enter_netns("node_use_sim_time_waits_for_clock_then_drives", DOMAIN) {
        return;
    }
    let seen = Arc::new(Mutex::new(Seen::default()));
    let setup = NodeSetup::from_args_and_env(["--ros-args", "-p", "use_sim_time:=true"], dds(DOMAIN)).unwrap();
    block_on_local(async {
        let mut h = harness_node(DOMAIN, "sim").unwrap();
        let world = Rc::new(RefCell::new(World::default()));
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/cmd_vel").unwrap();
        let plan_pub = publisher::<msgs::Path>(&mut h, "/plan", qos(true, false, 1)).unwrap();
        let clock_pub = publisher::<dfps_nav::node::run::Clock>(&mut h, "/clock", qos(true, false, 1)).unwrap();
        let (stop, join) = start_node(setup, seen);
        // No /clock yet: a plan and fresh sensors, but the node must not control.
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(3) {
            let _ = plan_pub.publish(Wire(straight_path([2.0, 0.0])));
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        assert!(cmd.borrow().is_empty(), "commands before any /clock: {:?}", cmd.borrow());
        // The simulator starts: 100 s of sim time, advancing in real time.
        let sim0 = Instant::now();
        let driving = async {
            loop {
                let t = 100.0 + sim0.elapsed().as_secs_f64();
                let _ = clock_pub
                    .publish(Wire(dfps_nav::node::run::Clock { clock: msgs::Time::from_nanos((t * 1e9) as i64) }));
                let _ = plan_pub.publish(Wire(straight_path([2.0, 0.0])));
                if cmd.borrow().iter().any(|(_, v)| v[0] > 0.25) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        };
        assert!(tokio::time::timeout(Duration::from_secs(10), driving).await.is_ok(), "no drive after /clock started");
        stop.send(()).unwrap();
        tokio::task::spawn_blocking(move || join.join().unwrap()).await.unwrap();
    })
    .unwrap();
}

/// `goal_pose` (RViz's "2D Goal Pose") drives the robot only with `accept_goal_pose`: off, the node does
/// not even subscribe and stays silent; on, it drives toward the pose, stops there, and a later `plan`
/// replaces the goal.
#[test]
fn node_drives_to_a_goal_pose_only_with_accept_goal_pose() {
    const DOMAIN: u16 = 74;
    if !enter_netns("node_drives_to_a_goal_pose_only_with_accept_goal_pose", DOMAIN) {
        return;
    }
    block_on_local(async {
        let mut h = harness_node(DOMAIN, "rviz").unwrap();
        let world = Rc::new(RefCell::new(World::default()));
        spawn_robot(&mut h, Rc::clone(&world)).unwrap();
        let cmd = record_cmd_vel(&mut h, "/cmd_vel").unwrap();
        // What RViz's goal tool publishes: reliable, volatile.
        let goal_pub = publisher::<msgs::PoseStamped>(&mut h, "/goal_pose", qos(true, false, 5)).unwrap();
        let plan_pub = publisher::<msgs::Path>(&mut h, "/plan", qos(true, false, 1)).unwrap();
        let goal = |x: f64, y: f64| msgs::PoseStamped {
            header: msgs::Header::new(msgs::Time::default(), "map"),
            pose: msgs::Pose { position: msgs::Point { x, y, z: 0.0 }, orientation: msgs::Quaternion::IDENTITY },
        };

        // Off (the default): goal poses are not heard.
        let setup = NodeSetup::from_args_and_env(Vec::<String>::new(), dds(DOMAIN)).unwrap();
        let (stop, join) = start_node(setup, Arc::new(Mutex::new(Seen::default())));
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(3) {
            let _ = goal_pub.publish(Wire(goal(0.0, 2.0)));
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        assert!(cmd.borrow().iter().all(|(_, v)| norm(*v) == 0.0), "drove on a goal_pose without accept_goal_pose");
        stop.send(()).unwrap();
        tokio::task::spawn_blocking(move || join.join().unwrap()).await.unwrap();
        cmd.borrow_mut().clear();

        // On: it drives toward the pose (+y).
        let setup = NodeSetup::from_args_and_env(["--ros-args", "-p", "accept_goal_pose:=true"], dds(DOMAIN)).unwrap();
        let (stop, join) = start_node(setup, Arc::new(Mutex::new(Seen::default())));
        let end = Instant::now() + Duration::from_secs(20);
        let mut driving = false;
        while !driving && Instant::now() < end {
            let _ = goal_pub.publish(Wire(goal(0.0, 2.0)));
            driving = wait_until(Duration::from_millis(500), || cmd.borrow().iter().any(|(_, v)| norm(*v) > 0.0)).await;
        }
        assert!(driving, "no cmd_vel toward the goal_pose within 20 s");
        let t1 = Instant::now();
        tokio::time::sleep(Duration::from_secs(1)).await;
        let window = between(&cmd, t1, Instant::now());
        assert!(window.len() >= 8, "{} commands in 1 s", window.len());
        assert!(window.iter().all(|(_, v)| v[1] > 0.25 && v[0].abs() < 1e-6), "not toward the goal: {window:?}");

        // A plan replaces it (topic mode: latest wins): now +x.
        let end = Instant::now() + Duration::from_secs(10);
        let mut turned = false;
        while !turned && Instant::now() < end {
            let _ = plan_pub.publish(Wire(straight_path([2.0, 0.0])));
            turned =
                wait_until(Duration::from_millis(500), || cmd.borrow().last().is_some_and(|(_, v)| v[0] > 0.25)).await;
        }
        assert!(turned, "a plan after the goal_pose did not take over");

        // At the goal it stops.
        let _ = goal_pub.publish(Wire(goal(0.0, 2.0)));
        tokio::time::sleep(Duration::from_millis(300)).await;
        world.borrow_mut().pose = [0.0, 2.0];
        tokio::time::sleep(Duration::from_millis(600)).await;
        assert_eq!(cmd.borrow().last().unwrap().1, [0.0, 0.0], "no stop at the goal_pose");
        stop.send(()).unwrap();
        tokio::task::spawn_blocking(move || join.join().unwrap()).await.unwrap();
    })
    .unwrap();
}

/// Signals this thread's mask blocks, read from `/proc/self/task/TID/status` (`SigBlk`, a hex bit set).
fn blocked_signals(task_status: &str) -> u64 {
    let line = task_status.lines().find(|l| l.starts_with("SigBlk:")).expect("SigBlk line");
    u64::from_str_radix(line.split_whitespace().nth(1).unwrap(), 16).unwrap()
}

/// RustDDS's event loop stops for good when `epoll_wait` returns EINTR, so a Ctrl-C that the kernel hands
/// to one of its threads used to kill the participant: the final zero twist was lost and creating an entity
/// afterwards deadlocked (seen in `dfps-nav bench node`). Every participant is built by `DdsEnv::context`
/// with asynchronous signals blocked, so its threads never take them; the calling thread's mask is restored.
#[test]
fn dds_threads_never_take_async_signals() {
    const DOMAIN: u16 = 67;
    if !enter_netns("dds_threads_never_take_async_signals", DOMAIN) {
        return;
    }
    let bit = |sig: i32| 1u64 << (sig - 1);
    let (sigint, sigterm, sigchld, sigusr1, sigsegv) = (2, 15, 17, 10, 11);
    let own = || blocked_signals(&std::fs::read_to_string("/proc/thread-self/status").unwrap());
    let before = own();
    let _ctx = dds(DOMAIN).context().unwrap();
    assert_eq!(own(), before, "the caller's signal mask is restored");
    let mut dds_threads = 0;
    for task in std::fs::read_dir("/proc/self/task").unwrap() {
        let dir = task.unwrap().path();
        let comm = std::fs::read_to_string(dir.join("comm")).unwrap_or_default();
        if !comm.starts_with("RustDDS") {
            continue;
        }
        dds_threads += 1;
        let m = blocked_signals(&std::fs::read_to_string(dir.join("status")).unwrap());
        for (name, s) in [("SIGINT", sigint), ("SIGTERM", sigterm), ("SIGCHLD", sigchld), ("SIGUSR1", sigusr1)] {
            assert!(m & bit(s) != 0, "{} does not block {name} (SigBlk {m:016x})", comm.trim());
        }
        assert!(m & bit(sigsegv) == 0, "{} must still take SIGSEGV (stack-overflow reports)", comm.trim());
    }
    assert!(dds_threads >= 2, "expected RustDDS's event-loop and discovery threads, found {dds_threads}");
}
