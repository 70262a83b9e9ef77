//! The replay harness on the bag fixtures (`tests/fixtures/bags/`, see PROVENANCE.md there), checked against the
//! generator's ground truth in `corridor_truth.json`: message counts, the yaw-π laser mount seen through the
//! 180-beam observation, local goals on the plan ahead of the robot, the speed bound, the stop at the goal,
//! storage independence and determinism of every output, and the scan-only Humble bag.
#![cfg(feature = "replay")]

mod common;

use common::dir_contents as files;
use dfps_nav::planner::{PlannerConfig, StopReason};
use dfps_nav::replay::bag::{Bag, TopicSelection};
use dfps_nav::replay::{run, run_file, run_with, ReplayError, ReplayOptions, Report};
use msg_bridge::msgs::{decode, LaserScan, Path as PathMsg};
use std::fs;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bags")
}

fn truth() -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(fixtures().join("corridor_truth.json")).unwrap()).unwrap()
}

fn model() -> dfps_nav::model::PolicyModel {
    common::goal_seeking_model(2.0, 1.0)
}

fn pts(v: &serde_json::Value) -> Vec<[f64; 2]> {
    v.as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect()
}

fn replay(bag: &str, opts: &ReplayOptions) -> Report {
    run(&fixtures().join(bag), &model(), opts).unwrap()
}

#[test]
fn every_message_is_read_and_the_planner_inputs_decoded_with_the_truth_counts() {
    let truth = truth();
    for bag in ["corridor_sqlite3", "corridor_mcap"] {
        let r = replay(bag, &ReplayOptions::default());
        let counts = truth["bags"][bag]["counts"].as_object().unwrap();
        assert_eq!(r.topics.len(), counts.len(), "{bag}");
        for (topic, n) in counts {
            let c = &r.topics[topic];
            assert_eq!(c.messages, n.as_u64().unwrap(), "{bag} {topic}");
            // /goal_pose is not a planner input; everything else is decoded.
            let expect_decoded = if topic == "/goal_pose" { 0 } else { c.messages };
            assert_eq!(c.decoded, expect_decoded, "{bag} {topic}");
        }
        assert_eq!(r.messages, truth["bags"][bag]["message_count"].as_u64().unwrap());
        assert_eq!(r.roles.scan.as_deref(), Some("/scan"));
        assert_eq!(r.roles.odom.as_deref(), Some("/odom"));
        assert_eq!(r.roles.plan.as_deref(), Some("/plan"));
        assert_eq!(r.roles.cmd_vel.as_deref(), Some("/cmd_vel"));
        assert_eq!(r.roles.tf.as_deref(), Some("/tf"));
        assert_eq!(r.roles.tf_static.as_deref(), Some("/tf_static"));
        assert_eq!(r.plans_received, 15);
        assert_eq!(r.plans_rejected, 0, "{:?}", r.plan_rejections);
        assert!(r.tf_errors.is_empty(), "{:?}", r.tf_errors);
        // Ticks at start + k·0.1 s up to the last message: 16.8 s → 169 ticks (k = 0..=168).
        assert_eq!(r.ticks, 169, "{bag}");
        assert_eq!(r.tick_records.len(), 169);
    }
}

// ---- ground-truth ray casting for the laser check ----------------------------------------------------------

fn ray_segment(o: [f64; 2], d: [f64; 2], a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    let e = [b[0] - a[0], b[1] - a[1]];
    let den = d[0] * e[1] - d[1] * e[0];
    if den.abs() < 1e-12 {
        return None;
    }
    let w = [a[0] - o[0], a[1] - o[1]];
    let t = (w[0] * e[1] - w[1] * e[0]) / den;
    let u = (w[0] * d[1] - w[1] * d[0]) / den;
    (t > 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
}

fn ray_circle(o: [f64; 2], d: [f64; 2], c: [f64; 2], r: f64) -> Option<f64> {
    let w = [o[0] - c[0], o[1] - c[1]];
    let b = w[0] * d[0] + w[1] * d[1];
    let disc = b * b - (w[0] * w[0] + w[1] * w[1] - r * r);
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 0.0).then_some(t)
}

/// The 180-beam observation the truth world predicts at time `t` (s) for the robot at `pose` (map x, y, yaw),
/// with the laser mounted at (0.05, 0) and yaw `mount_yaw`: the same 360 rays, projected to the base origin and
/// binned to the nearest 2° beam (minimum per bin), clipped to 1 m.
fn expected_beams(truth: &serde_json::Value, pose: [f64; 3], t: f64, mount_yaw: f64) -> Vec<f64> {
    let w = &truth["world"];
    let mut segs: Vec<([f64; 2], [f64; 2])> = Vec::new();
    for wall in w["walls"].as_array().unwrap() {
        let (a, b) = (
            pts(&serde_json::json!([wall["p0"], wall["p1"]]))[0],
            pts(&serde_json::json!([wall["p0"], wall["p1"]]))[1],
        );
        segs.push((a, b));
    }
    let corners = pts(&w["box"]["corners"]);
    for k in 0..4 {
        segs.push((corners[k], corners[(k + 1) % 4]));
    }
    let mut circles: Vec<([f64; 2], f64)> = w["pillars"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (pts(&serde_json::json!([p["center"]]))[0], p["radius"].as_f64().unwrap()))
        .collect();
    circles.push(([3.0, (0.5 * (t - 5.0)).clamp(-0.8, 0.8)], 0.2));

    let (s, c) = pose[2].sin_cos();
    let laser = [pose[0] + 0.05 * c, pose[1] + 0.05 * s];
    let sc = &truth["scan"];
    let (amin, inc) = (sc["angle_min"].as_f64().unwrap() as f32, sc["angle_increment"].as_f64().unwrap() as f32);
    let mut out = vec![f64::INFINITY; 180];
    for j in 0..360 {
        let a_laser = (amin + inc * j as f32) as f64;
        let ang = pose[2] + mount_yaw + a_laser;
        let d = [ang.cos(), ang.sin()];
        let mut best = f64::INFINITY;
        for (a, b) in &segs {
            if let Some(h) = ray_segment(laser, d, *a, *b) {
                best = best.min(h);
            }
        }
        for (cc, r) in &circles {
            if let Some(h) = ray_circle(laser, d, *cc, *r) {
                best = best.min(h);
            }
        }
        if best > 12.0 {
            continue;
        }
        // Hit point in the base frame.
        let hw = [laser[0] + best * d[0] - pose[0], laser[1] + best * d[1] - pose[1]];
        let hb = [c * hw[0] + s * hw[1], -s * hw[0] + c * hw[1]];
        let bearing = hb[1].atan2(hb[0]);
        let bin = ((bearing / (std::f64::consts::TAU / 180.0)).round() as i64).rem_euclid(180) as usize;
        out[bin] = out[bin].min(hb[0].hypot(hb[1]));
    }
    out.iter().map(|r| r.min(1.0)).collect()
}

/// (log time ns, header stamp s since bag start) of every scan.
fn scan_stamps(bag: &Path, start_ns: i64) -> Vec<(i64, f64)> {
    let bag = Bag::open(bag).unwrap();
    bag.messages(&TopicSelection::topics(["/scan"]))
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let s: LaserScan = decode(&m.data).unwrap();
            (m.log_time_ns, (s.header.stamp.to_nanos() - start_ns) as f64 * 1e-9)
        })
        .collect()
}

/// Fraction of the beams the truth puts on an obstacle (< 0.9 m) that the observation matches within 5 cm.
fn match_fraction(obs: &[f32], expected: &[f64]) -> (usize, usize) {
    let near: Vec<usize> = (0..180).filter(|&i| expected[i] < 0.9).collect();
    let ok = near.iter().filter(|&&i| (obs[4 + i] as f64 - expected[i]).abs() < 0.05).count();
    (ok, near.len())
}

#[test]
fn the_yaw_pi_laser_mount_puts_obstacles_where_the_truth_world_has_them() {
    let truth = truth();
    let start_ns = truth["bag_start_time_ns"].as_i64().unwrap();
    let traj: Vec<[f64; 4]> = truth["trajectory_10hz"]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| [r[0].as_f64().unwrap(), r[1].as_f64().unwrap(), r[2].as_f64().unwrap(), r[3].as_f64().unwrap()])
        .collect();
    let bag = fixtures().join("corridor_mcap");
    let scans = scan_stamps(&bag, start_ns);
    let (mut ok, mut near, mut ok_flipped, mut checked_ticks) = (0, 0, 0, 0);
    let mut per_tick_worst = 1.0f64;
    run_with(&bag, &model(), &ReplayOptions::default(), |rec, planner| {
        if rec.stop.is_some() {
            return;
        }
        // The scan the planner used: the latest logged at or before the tick.
        let (_, stamp) = *scans.iter().rev().find(|(log, _)| *log <= rec.time_ns).unwrap();
        let row = traj.iter().min_by(|a, b| (a[0] - stamp).abs().total_cmp(&(b[0] - stamp).abs())).unwrap();
        assert!((row[0] - stamp).abs() < 1e-6, "trajectory rows are at scan stamps");
        let pose = [row[1], row[2], row[3]];
        let obs = planner.last_observation();
        let exp = expected_beams(&truth, pose, stamp, std::f64::consts::PI);
        let (o, n) = match_fraction(obs, &exp);
        // A harness that ignored the mount (took laser angles as body angles) would see the world turned by π:
        // beam i would hold what the truth puts at beam i + 90.
        let turned: Vec<f64> = (0..180).map(|i| exp[(i + 90) % 180]).collect();
        let (of, _) = match_fraction(obs, &turned);
        if n >= 10 {
            per_tick_worst = per_tick_worst.min(o as f64 / n as f64);
            checked_ticks += 1;
        }
        ok += o;
        near += n;
        ok_flipped += of;
    })
    .unwrap();
    assert!(checked_ticks >= 50, "only {checked_ticks} driving ticks with obstacles in view");
    let frac = ok as f64 / near as f64;
    let frac_flipped = ok_flipped as f64 / near as f64;
    // Dropouts (1%), σ = 1 cm noise and beams grazing an edge account for the misses.
    assert!(frac > 0.95, "{ok}/{near} obstacle beams match the truth world");
    assert!(per_tick_worst > 0.8, "worst tick matched only {per_tick_worst:.2}");
    // Ignoring the mount would put the pillars, the box and the person on the wrong side.
    assert!(
        frac_flipped < 0.6,
        "the world turned by π also matched {frac_flipped:.2}: the check cannot tell them apart"
    );
    eprintln!("obstacle beams matched: {frac:.3} (turned by π: {frac_flipped:.3}), {checked_ticks} ticks, worst {per_tick_worst:.2}");
}

#[test]
fn local_goals_lie_on_the_plan_ahead_of_the_robot_and_speed_stays_within_limits() {
    let bag = fixtures().join("corridor_sqlite3");
    let b = Bag::open(&bag).unwrap();
    let first: PathMsg =
        decode(&b.messages(&TopicSelection::topics(["/plan"])).unwrap().next().unwrap().unwrap().data).unwrap();
    let plan: Vec<[f64; 2]> = first.poses.iter().map(|p| [p.pose.position.x, p.pose.position.y]).collect();
    // Arc length of the closest point of the plan polyline to p, and the distance to it.
    let project = |p: [f64; 2]| -> (f64, f64) {
        let (mut best, mut best_s, mut s0) = (f64::INFINITY, 0.0, 0.0);
        for w in plan.windows(2) {
            let (a, b) = (w[0], w[1]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let len = e[0].hypot(e[1]);
            let u = (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / (len * len)).clamp(0.0, 1.0);
            let q = [a[0] + u * e[0], a[1] + u * e[1]];
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d < best {
                (best, best_s) = (d, s0 + u * len);
            }
            s0 += len;
        }
        (best_s, best)
    };
    let r = run(&bag, &common::random_model(3), &ReplayOptions::default()).unwrap();
    let mut driving = 0;
    for t in &r.tick_records {
        let v = (t.velocity[0] as f64).hypot(t.velocity[1] as f64);
        assert!(v <= 0.5 + 1e-6, "t = {}: commanded {v} m/s", t.t);
        let (Some(g), Some(pose)) = (t.local_goal, t.robot_pose) else { continue };
        driving += 1;
        let (s, c) = pose[2].sin_cos();
        let gm = [pose[0] + c * g[0] - s * g[1], pose[1] + s * g[0] + c * g[1]];
        let (s_goal, d_goal) = project(gm);
        let (s_robot, _) = project([pose[0], pose[1]]);
        assert!(d_goal < 0.03, "t = {}: local goal {gm:?} is {d_goal:.3} m off the plan", t.t);
        assert!(
            s_goal > s_robot,
            "t = {}: local goal at s = {s_goal:.2} is not ahead of the robot ({s_robot:.2})",
            t.t
        );
        assert!(g[0].hypot(g[1]) <= 0.8 + 1e-6, "beyond the lookahead");
    }
    assert!(driving > 100, "only {driving} driving ticks");
    // A random actor saturates its acceleration, so the 0.5 m/s clamp is what holds the bound.
    assert!(r.speed.max > 0.45 && r.speed.max <= 0.5 + 1e-6, "max speed {}", r.speed.max);
}

#[test]
fn the_planner_stops_at_the_goal_exactly_when_the_truth_robot_is_within_tolerance() {
    let truth = truth();
    let goal = pts(&serde_json::json!([truth["robot"]["goal_map"]]))[0];
    let rows = truth["trajectory_10hz"]["rows"].as_array().unwrap();
    let r = replay("corridor_mcap", &ReplayOptions::default());
    let tol = ReplayOptions::default().planner.xy_goal_tolerance;
    for t in &r.tick_records {
        let Some(pose) = t.robot_pose else { continue };
        let d = (pose[0] - goal[0]).hypot(pose[1] - goal[1]);
        let k = (t.t * 10.0).round() as usize;
        let truth_d = (rows[k.min(rows.len() - 1)][1].as_f64().unwrap() - goal[0])
            .hypot(rows[k.min(rows.len() - 1)][2].as_f64().unwrap() - goal[1]);
        // TF-derived pose agrees with the truth (one control period of motion at most).
        assert!((d - truth_d).abs() < 0.05, "t = {}: TF distance {d:.3} vs truth {truth_d:.3}", t.t);
        if d < tol - 0.02 {
            assert_eq!(t.stop, Some(StopReason::GoalReached), "t = {}: {d:.3} m from the goal", t.t);
        } else if d > tol + 0.02 {
            assert_ne!(t.stop, Some(StopReason::GoalReached), "t = {}", t.t);
        }
    }
    assert_eq!(r.final_decision, "goal_reached");
    assert!(r.stopped["goal_reached"] >= 15, "{:?}", r.stopped);
    // Before the first plan (t = 0.2 s) the planner has nothing to follow.
    assert_eq!(r.tick_records[0].stop, Some(StopReason::NoPlan));
    // The recorded controller drove the same route: agreement is computed over every tick.
    let a = r.agreement.as_ref().unwrap();
    assert_eq!(a.pairs, 168, "the first recorded /cmd_vel is logged after the t = 0 tick");
    assert!(a.cosine_similarity.unwrap() > 0.5, "{a:?}");
}

#[test]
fn sqlite3_and_mcap_give_byte_identical_outputs_and_reruns_are_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| ReplayOptions {
        out_dir: Some(dir.path().join(name)),
        plot: true,
        write_mcap: true,
        ..Default::default()
    };
    replay("corridor_sqlite3", &out("sqlite"));
    replay("corridor_mcap", &out("mcap"));
    replay("corridor_mcap", &out("mcap_again"));
    let (s, m, m2) =
        (files(&dir.path().join("sqlite")), files(&dir.path().join("mcap")), files(&dir.path().join("mcap_again")));
    let names: Vec<_> = m.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["commands.csv", "path.svg", "replayed.mcap", "report.json"]);
    assert_eq!(m, m2, "the same bag twice must give byte-identical outputs");
    for ((name, a), (_, b)) in s.iter().zip(&m) {
        assert!(a == b, "{name} differs between the sqlite3 and MCAP copies");
    }
    let csv = String::from_utf8(m[0].1.clone()).unwrap();
    assert_eq!(csv.lines().count(), 170);
    assert!(csv.lines().last().unwrap().contains(",goal_reached,"));
    let json: serde_json::Value = serde_json::from_slice(&m[3].1).unwrap();
    assert_eq!(json["ticks"], 169);
    assert!(json.get("timing").is_none(), "wall-clock figures would break determinism");
}

/// `commands.csv` says on which ticks the collision guard cut the command, and `report.json` counts them.
#[test]
fn commands_csv_marks_the_ticks_the_collision_guard_cut() {
    let dir = tempfile::tempdir().unwrap();
    let csv_and_report = |name: &str, planner: PlannerConfig| {
        let out = dir.path().join(name);
        let r = replay("corridor_mcap", &ReplayOptions { out_dir: Some(out.clone()), planner, ..Default::default() });
        (fs::read_to_string(out.join("commands.csv")).unwrap(), r)
    };
    let flags = |csv: &str| -> Vec<(String, u8)> {
        let mut lines = csv.lines();
        assert!(lines.next().unwrap().ends_with(",recorded_v_y,guard_limited"));
        lines
            .map(|l| {
                let cells: Vec<&str> = l.split(',').collect();
                (cells[3].to_string(), cells.last().unwrap().parse().unwrap())
            })
            .collect()
    };
    let (csv, r) = csv_and_report("off", PlannerConfig::default());
    assert!(flags(&csv).iter().all(|(_, g)| *g == 0) && r.guard_ticks == 0);
    // A 0.6 m margin in a corridor: the walls bind whenever the robot drifts toward one.
    let on = PlannerConfig { collision_guard: true, guard_margin: 0.6, ..Default::default() };
    let (csv, r) = csv_and_report("on", on);
    let f = flags(&csv);
    let cut = f.iter().filter(|(_, g)| *g == 1).count() as u64;
    assert!(cut > 0 && cut == r.guard_ticks, "{cut} rows marked, report says {}", r.guard_ticks);
    assert!(f.iter().all(|(d, g)| *g == 0 || d == "drive"), "only a driving tick can be cut");
}

#[test]
fn the_replayed_mcap_holds_the_original_topics_and_the_planner_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ReplayOptions { out_dir: Some(dir.path().to_owned()), write_mcap: true, ..Default::default() };
    let r = replay("corridor_mcap", &opts);
    let out = Bag::open(dir.path().join("replayed.mcap")).unwrap();
    assert!(out.warnings().is_empty(), "{:?}", out.warnings());
    for (topic, c) in &r.topics {
        assert_eq!(out.topic(topic).unwrap().message_count, c.messages, "{topic}");
    }
    assert_eq!(out.topic("/dfps_nav/cmd_vel").unwrap().message_count, r.ticks);
    assert_eq!(out.topic("/dfps_nav/cmd_vel").unwrap().type_name, "geometry_msgs/msg/Twist");
    assert_eq!(out.topic("/local_goal").unwrap().message_count, r.driving_ticks);
    // The copies are the recorded bytes, and the planner's commands decode back to the report's.
    let orig = Bag::open(fixtures().join("corridor_mcap")).unwrap();
    let a: Vec<_> = orig.messages(&TopicSelection::topics(["/scan"])).unwrap().map(|m| m.unwrap().data).collect();
    let b: Vec<_> = out.messages(&TopicSelection::topics(["/scan"])).unwrap().map(|m| m.unwrap().data).collect();
    assert_eq!(a, b);
    let cmds: Vec<msg_bridge::msgs::Twist> = out
        .messages(&TopicSelection::topics(["/dfps_nav/cmd_vel"]))
        .unwrap()
        .map(|m| decode(&m.unwrap().data).unwrap())
        .collect();
    for (c, t) in cmds.iter().zip(&r.tick_records) {
        assert_eq!([c.linear.x as f32, c.linear.y as f32], t.velocity);
    }
}

#[test]
fn the_scan_only_humble_bag_replays_with_every_tick_stopped_for_want_of_a_plan() {
    let r = replay("mumble_straight", &ReplayOptions::default());
    assert_eq!(r.topics["/scan"].messages, 147);
    assert_eq!(r.topics["/scan"].decoded, 147);
    assert_eq!(r.roles.scan.as_deref(), Some("/scan"));
    assert_eq!((r.roles.odom.as_deref(), r.roles.plan.as_deref(), r.roles.cmd_vel.as_deref()), (None, None, None));
    assert_eq!(r.driving_ticks, 0);
    assert!(r.ticks >= 190, "{} ticks over {:.1} s", r.ticks, r.duration_s);
    assert_eq!(r.stopped.len(), 1);
    assert_eq!(r.stopped["no_plan"], r.ticks);
    assert!(r.first_stop_message["no_plan"].contains("no global plan"));
    assert!(r.agreement.is_none() && r.min_clearance.is_none());
}

#[test]
fn a_missing_model_says_how_to_get_one_and_bad_overrides_name_the_candidates() {
    let e =
        run_file(&fixtures().join("corridor_mcap"), Path::new("/nonexistent/m.safetensors"), &ReplayOptions::default())
            .unwrap_err()
            .to_string();
    assert!(e.contains("dfps-nav train") && e.contains("--model"), "{e}");
    let opts = ReplayOptions { scan_topic: Some("/front_scan".into()), ..Default::default() };
    let e = run(&fixtures().join("corridor_mcap"), &model(), &opts).unwrap_err();
    assert!(matches!(e, ReplayError::Topic { .. }));
    assert!(e.to_string().contains("/front_scan") && e.to_string().contains("/scan"), "{e}");
    let opts = ReplayOptions { scan_topic: Some("/odom".into()), ..Default::default() };
    let e = run(&fixtures().join("corridor_mcap"), &model(), &opts).unwrap_err().to_string();
    assert!(e.contains("nav_msgs/msg/Odometry"), "{e}");
}

/// A bare MCAP with `/scan` messages `(log time ns, payload)`.
fn scan_mcap(path: &Path, msgs: &[(u64, Vec<u8>)]) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(fs::File::create(path).unwrap())).unwrap();
    let s = w.add_schema("sensor_msgs/msg/LaserScan", "ros2msg", b"").unwrap();
    let ch = w.add_channel(s, "/scan", "cdr", &Default::default()).unwrap();
    for (k, (t, data)) in msgs.iter().enumerate() {
        let h = mcap::records::MessageHeader { channel_id: ch, sequence: k as u32, log_time: *t, publish_time: *t };
        w.write_to_known_channel(&h, data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_message_that_does_not_decode_is_an_error_naming_topic_and_index() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let good = msg_bridge::msgs::encode(&common::open_scan(common::t(1.0)));
    scan_mcap(&path, &[(1_000_000_000, good.clone()), (1_100_000_000, good), (1_200_000_000, vec![0, 1, 0, 0, 7])]);
    let e = run(&path, &model(), &ReplayOptions::default()).unwrap_err();
    assert!(matches!(e, ReplayError::Decode { index: 2, .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("/scan") && msg.contains("#2") && msg.contains("--scan-topic"), "{msg}");
}

#[test]
fn a_mis_stamped_message_a_month_away_is_an_error_not_a_billion_ticks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("far.mcap");
    let good = msg_bridge::msgs::encode(&common::open_scan(common::t(1.0)));
    scan_mcap(&path, &[(1_000_000_000, good.clone()), (1_000_000_000 + 30 * 86_400 * 1_000_000_000, good)]);
    let e = run(&path, &model(), &ReplayOptions::default()).unwrap_err();
    assert!(matches!(e, ReplayError::TooLong { .. }), "{e:?}");
    assert!(e.to_string().contains("mis-stamped"), "{e}");
}

/// Not a check: writes a paper-sized random actor (184→256→256→128→2) to `$DFPS_BENCH_MODEL` so the replay
/// speed in docs/performance.md is measured with real inference cost before a trained model exists.
#[test]
#[ignore = "helper for the benchmark in docs/performance.md"]
fn write_bench_model() {
    let path = std::env::var("DFPS_BENCH_MODEL").expect("set DFPS_BENCH_MODEL=/path/model.safetensors");
    common::random_model(0).save(Path::new(&path)).unwrap();
}

/// `dfps-nav replay BAG -- --ros-args …` replays through the planner as the node's command line configures it,
/// and refuses what the node would refuse, naming the parameter.
#[cfg(feature = "node")]
#[test]
fn replay_takes_the_nodes_ros_arguments() {
    let bag = fixtures().join("corridor_mcap");
    let replay_cli = |extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
            .arg("replay")
            .arg(&bag)
            .args(["--json", "--model"])
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dfps_nav.safetensors"))
            .args(extra)
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let max_speed = |json: &str| {
        let v: serde_json::Value = serde_json::from_str(json.lines().last().unwrap()).unwrap();
        v["speed"]["max"].as_f64().unwrap()
    };
    let (ok, plain, err) = replay_cli(&[]);
    assert!(ok, "{err}");
    assert!(max_speed(&plain) > 0.3, "the shipped model drives this corridor fast: {}", max_speed(&plain));
    let params = Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_docs/config/local_planner.yaml");
    let params = params.to_str().unwrap();
    let (ok, slow, err) = replay_cli(&["--", "--ros-args", "--params-file", params, "-p", "max_speed:=0.2"]);
    assert!(ok, "{err}");
    assert!(max_speed(&slow) <= 0.2 + 1e-6, "max_speed from -p: {}", max_speed(&slow));
    let (ok, _, err) = replay_cli(&["--", "--ros-args", "-p", "max_speed:=0.9"]);
    assert!(!ok && err.contains("max_speed") && err.contains("0.5"), "{err}");
}

/// `dfps-nav replay BAG --json FLAGS -- --ros-args ROS`: the report (`None` when the replay failed) and stderr.
#[cfg(feature = "node")]
fn replay_json(bag: &Path, flags: &[&str], ros: &[&str]) -> (Option<serde_json::Value>, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .arg("replay")
        .arg(bag)
        .arg("--json")
        .args(flags)
        .arg("--")
        .arg("--ros-args")
        .args(ros)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let json = out
        .status
        .success()
        .then(|| serde_json::from_str::<serde_json::Value>(stdout.lines().last().unwrap()).unwrap());
    (json, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The rest of the node's command line applies too: remaps and the namespace pick the topics the node would
/// subscribe, `control_frequency` the tick rate, `model_path` the model; the replay's flags win over them.
#[cfg(feature = "node")]
#[test]
fn replay_follows_the_nodes_remaps_rate_and_model() {
    let bag = fixtures().join("corridor_mcap");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dfps_nav.safetensors");
    let replay_cli = |flags: &[&str], ros: &[&str]| replay_json(&bag, flags, ros);
    let (plain, err) = replay_cli(&[], &[]);
    let plain = plain.unwrap_or_else(|| panic!("{err}"));
    assert_eq!(plain["roles"]["scan"], "/scan");
    assert_eq!(plain["control_rate_hz"], 10.0);

    // A remap to a topic the bag does not have: the node would hear nothing there, so the replay refuses.
    let (none, err) = replay_cli(&[], &["-r", "scan:=/front/scan"]);
    assert!(none.is_none() && err.contains("/front/scan") && err.contains("not in the bag"), "{err}");
    // So does a namespace, which moves every relative topic.
    let (none, err) = replay_cli(&[], &["-r", "__ns:=/robot"]);
    assert!(none.is_none() && err.contains("/robot/scan"), "{err}");
    // A remap onto the recorded name is followed, and --scan-topic wins over a remap.
    let (r, err) = replay_cli(
        &[],
        &[
            "-r",
            "__ns:=/robot",
            "-r",
            "scan:=/scan",
            "-r",
            "odom:=/odom",
            "-r",
            "plan:=/plan",
            "-r",
            "cmd_vel:=/cmd_vel",
        ],
    );
    let r = r.unwrap_or_else(|| panic!("{err}"));
    assert_eq!(r["roles"]["scan"], "/scan");
    let (r, err) = replay_cli(&["--scan-topic", "/scan"], &["-r", "scan:=/front/scan"]);
    assert!(r.is_some(), "--scan-topic wins over the remap: {err}");

    // control_frequency sets the tick rate on bag time; --rate wins.
    let (r, err) = replay_cli(&[], &["-p", "control_frequency:=5.0"]);
    let r = r.unwrap_or_else(|| panic!("{err}"));
    assert_eq!(r["control_rate_hz"], 5.0);
    let ratio = r["ticks"].as_f64().unwrap() / plain["ticks"].as_f64().unwrap();
    assert!((ratio - 0.5).abs() < 0.02, "half the ticks at 5 Hz: {ratio}");
    let (r, err) = replay_cli(&["--rate", "20"], &["-p", "control_frequency:=5.0"]);
    assert_eq!(r.unwrap_or_else(|| panic!("{err}"))["control_rate_hz"], 20.0);

    // model_path picks the model (a missing one is named); --model wins.
    let (none, err) = replay_cli(&[], &["-p", "model_path:=/nonexistent/policy.safetensors"]);
    assert!(none.is_none() && err.contains("/nonexistent/policy.safetensors"), "{err}");
    let (r, err) =
        replay_cli(&["--model", shipped.to_str().unwrap()], &["-p", "model_path:=/nonexistent/policy.safetensors"]);
    assert_eq!(r.unwrap_or_else(|| panic!("{err}"))["ticks"], plain["ticks"]);
}

/// The corridor bag rewritten as one MCAP file, without the topics in `drop`, and with `robot2_tf` a second
/// robot's transforms beside the first's: `/robot2/tf` carries every `/tf` message again with each
/// translation moved 3 m along x (same frame names, as in a multi-robot recording).
fn corridor_rewritten(path: &Path, drop: &[&str], robot2_tf: bool) {
    use msg_bridge::msgs::{encode, TFMessage};
    let bag = Bag::open(fixtures().join("corridor_mcap")).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(fs::File::create(path).unwrap())).unwrap();
    let mut channels = Vec::new();
    for t in bag.topics() {
        let s = w.add_schema(&t.type_name, "ros2msg", b"").unwrap();
        channels.push(w.add_channel(s, &t.name, "cdr", &Default::default()).unwrap());
    }
    let tf_schema = w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", b"").unwrap();
    let robot2 = w.add_channel(tf_schema, "/robot2/tf", "cdr", &Default::default()).unwrap();
    for (k, m) in bag.messages(&TopicSelection::All).unwrap().enumerate() {
        let m = m.unwrap();
        let t = m.log_time_ns as u64;
        let h =
            |channel_id| mcap::records::MessageHeader { channel_id, sequence: k as u32, log_time: t, publish_time: t };
        if !drop.contains(&&*m.topic) {
            w.write_to_known_channel(&h(channels[m.topic_index]), &m.data).unwrap();
        }
        if robot2_tf && &*m.topic == "/tf" {
            let mut tf: TFMessage = decode(&m.data).unwrap();
            for x in &mut tf.transforms {
                x.transform.translation.x += 3.0;
            }
            w.write_to_known_channel(&h(robot2), &encode(&tf)).unwrap();
        }
    }
    w.finish().unwrap();
}

/// A bag with two robots' `/tf` (the same frame names on `/tf` and `/robot2/tf`) replays one robot: `/tf` by
/// default, exactly as the one-robot bag; the other with `--tf-topic` or the node's `/tf` remap; a name that is
/// not in the bag is an error listing the TF topics.
#[test]
fn a_two_robot_bag_replays_the_tf_topic_asked_for_not_both() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("two_robots.mcap");
    corridor_rewritten(&bag, &[], true);
    let poses = |bag: &Path, opts: &ReplayOptions| {
        let mut p = Vec::new();
        let r = run_with(bag, &model(), opts, |t, _| p.push((t.robot_pose, t.velocity))).unwrap();
        (r, p)
    };
    let (one, one_poses) = poses(&fixtures().join("corridor_mcap"), &ReplayOptions::default());
    let (two, two_poses) = poses(&bag, &ReplayOptions::default());
    assert_eq!(two.roles.tf.as_deref(), Some("/tf"));
    assert_eq!(two.roles.tf_static.as_deref(), Some("/tf_static"));
    assert!(two.tf_errors.is_empty(), "{:?}", two.tf_errors);
    assert_eq!(two.topics["/robot2/tf"].decoded, 0, "the other robot's transforms are not read");
    assert_eq!(two_poses, one_poses, "the first robot's poses and commands, untouched by the second's TF");
    assert_eq!(one.ticks, two.ticks);

    let opts = ReplayOptions { tf_topic: Some("/robot2/tf".into()), ..Default::default() };
    let (r2, r2_poses) = poses(&bag, &opts);
    assert_eq!(r2.roles.tf.as_deref(), Some("/robot2/tf"));
    assert_eq!(r2.topics["/tf"].decoded, 0);
    let shifted = r2_poses
        .iter()
        .zip(&one_poses)
        .filter_map(|((a, _), (b, _))| Some(((*a)?[0] - (*b)?[0]).abs()))
        .collect::<Vec<_>>();
    assert!(!shifted.is_empty() && shifted.iter().all(|d| *d > 1.0), "robot2's poses: {shifted:?}");

    let opts = ReplayOptions { tf_topic: Some("/robot3/tf".into()), ..Default::default() };
    let e = run(&bag, &model(), &opts).unwrap_err().to_string();
    assert!(e.contains("/robot3/tf") && e.contains("/robot2/tf") && e.contains("/tf_static"), "{e}");

    // Through the CLI, the node's remap picks the topic (Nav2's multi-robot launch remaps `/tf`), and a
    // remap to a missing topic names where the name came from.
    #[cfg(feature = "node")]
    {
        let (json, err) = replay_json(&bag, &[], &["-r", "/tf:=/robot2/tf"]);
        assert_eq!(json.unwrap_or_else(|| panic!("{err}"))["roles"]["tf"], "/robot2/tf");
        let (json, err) = replay_json(&bag, &[], &["-r", "/tf:=/robot3/tf"]);
        assert!(json.is_none() && err.contains("the node's tf topic after the remaps"), "{err}");
        assert!(err.contains("--tf-topic"), "{err}");
    }
}

/// A bag without a plan but with the `/goal_pose` the operator sent: with the node's `accept_goal_pose` the
/// planner drives toward it, the local goal on the straight line from the robot to the goal and at most
/// `lookahead_distance` away, and stops when the recorded robot gets there; without it, nothing drives.
#[test]
fn a_goal_pose_drives_a_bag_without_a_plan_with_accept_goal_pose() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("no_plan.mcap");
    corridor_rewritten(&bag, &["/plan"], false);
    let truth = truth();
    let goal = pts(&serde_json::json!([truth["goal_pose"]["pose_map"]]))[0];

    let off = run(&bag, &model(), &ReplayOptions::default()).unwrap();
    assert_eq!(off.roles.goal_pose, None);
    assert_eq!(off.stopped.get("no_plan").copied(), Some(off.ticks), "{:?}", off.stopped);

    let opts = ReplayOptions { accept_goal_pose: true, ..Default::default() };
    let mut ticks = Vec::new();
    let on = run_with(&bag, &model(), &opts, |t, _| ticks.push(t.clone())).unwrap();
    assert_eq!(on.roles.goal_pose.as_deref(), Some("/goal_pose"));
    assert_eq!((on.plans_received, on.plans_rejected), (1, 0));
    let lookahead = opts.planner.lookahead_distance;
    let mut driven = 0;
    for t in &ticks {
        let (Some(g), Some([x, y, yaw])) = (t.local_goal, t.robot_pose) else { continue };
        driven += 1;
        // The goal in base_link, from the TF pose: the local goal lies on the way to it.
        let (dx, dy) = (goal[0] - x, goal[1] - y);
        let to_goal = [yaw.cos() * dx + yaw.sin() * dy, -yaw.sin() * dx + yaw.cos() * dy];
        let (ng, nt) = (g[0].hypot(g[1]), to_goal[0].hypot(to_goal[1]));
        assert!(ng <= lookahead + 1e-9, "t {:.1}: local goal {ng:.3} m away", t.t);
        assert!((g[0] * to_goal[0] + g[1] * to_goal[1]) / (ng * nt) > 0.999, "t {:.1}: {g:?} vs {to_goal:?}", t.t);
        assert!((ng - nt.min(lookahead)).abs() < 1e-6, "t {:.1}: {ng} vs {nt}", t.t);
    }
    assert!(driven > 100, "only {driven} of {} ticks drove", ticks.len());
    assert_eq!(on.final_decision, "goal_reached", "{:?}", on.stopped);

    // Through the CLI: the node's parameter turns it on, its remap moves the topic.
    #[cfg(feature = "node")]
    {
        let (json, err) = replay_json(&bag, &[], &["-p", "accept_goal_pose:=true"]);
        let json = json.unwrap_or_else(|| panic!("{err}"));
        assert_eq!(json["roles"]["goal_pose"], "/goal_pose");
        assert_eq!(json["final_decision"], "goal_reached");
        let (json, err) = replay_json(&bag, &[], &["-p", "accept_goal_pose:=true", "-r", "goal_pose:=/operator/goal"]);
        assert!(json.is_none() && err.contains("/operator/goal") && err.contains("goal_pose topic"), "{err}");
    }
}

/// Several bags in one command: each is replayed as it would be alone, into `--out`'s subdirectory named after
/// it; one that cannot be read is named in the table and the exit status, and the others still run.
#[test]
fn several_bags_replay_each_as_alone_and_a_bad_one_loses_none_of_the_others() {
    let tmp = tempfile::tempdir().unwrap();
    let cli = |args: &[&str], out: &Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
            .arg("replay")
            .args(args)
            .arg("--out")
            .arg(out)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap()
    };
    let single = tmp.path().join("single");
    assert!(cli(&["tests/fixtures/bags/corridor_sqlite3"], &single).status.success());

    let many = tmp.path().join("many");
    let bags = [
        "tests/fixtures/bags/corridor_sqlite3",
        "tests/fixtures/bags/no_such_bag",
        "tests/fixtures/bags/corridor_mcap",
    ];
    let o = cli(&bags, &many);
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(!o.status.success(), "a failed bag fails the command");
    assert!(stdout.contains("3 bags: 2 replayed, 1 failed"), "{stdout}");
    assert!(stdout.contains("failed: tests/fixtures/bags/no_such_bag: cannot open bag"), "{stdout}");
    assert!(stderr.contains("1 of 3 bags failed"), "{stderr}");
    let row = stdout.lines().find(|l| l.starts_with("tests/fixtures/bags/corridor_mcap ")).expect("a row per bag");
    assert!(row.contains("169") && row.contains("goal_reached"), "{row}");
    let mut dirs: Vec<_> =
        fs::read_dir(&many).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    dirs.sort();
    assert_eq!(dirs, ["corridor_mcap", "corridor_sqlite3", "summary.csv"]);
    let csv = fs::read_to_string(many.join("summary.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4, "a header and a row per bag, in order:\n{csv}");
    assert_eq!((rows[1][0], rows[1][1], rows[1][3], rows[1][6]), (bags[0], "ok", "169", "goal_reached"));
    assert_eq!((rows[2][0], rows[2][1]), (bags[1], "error"));
    assert!(csv.lines().nth(2).unwrap().contains(",\"cannot open bag"), "the message, quoted:\n{csv}");
    for d in &dirs[..2] {
        assert!(files(&many.join(d)) == files(&single), "{d}: differs from the bag replayed alone");
    }

    // --json: one line per bag, in order, the failure as {bag, error}.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .args(["replay", "--json"])
        .args(bags)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3);
    assert_eq!((lines[0]["ticks"].as_u64(), lines[2]["ticks"].as_u64()), (Some(169), Some(169)));
    assert!(lines[1]["error"].as_str().unwrap().contains("no_such_bag"), "{}", lines[1]);
    assert!(!o.status.success());
}
