//! The replay's files: `commands.csv` and the `path.svg` plot.

use super::harness::{ReplayError, TickRecord};
use plotters::prelude::*;
use std::io::Write;
use std::path::Path;

/// Header of `commands.csv`.
pub const CSV_HEADER: &str =
    "t,v_x,v_y,decision,local_goal_x,local_goal_y,min_clearance,robot_x,robot_y,robot_yaw,recorded_v_x,recorded_v_y,\
guard_limited";

/// Write one row per tick. `decision` is `drive` or the stop label, `guard_limited` 1 when the collision guard
/// cut the command; empty cells mean "not available at this tick" (no local goal on a stop, no pose without
/// fresh TF, no recorded command yet). Floats use Rust's shortest round-trip formatting, so the file is a
/// deterministic function of the ticks.
pub fn write_commands_csv(path: &Path, ticks: &[TickRecord]) -> Result<(), ReplayError> {
    let err = |source| ReplayError::Output { path: path.to_owned(), source };
    let f = std::fs::File::create(path).map_err(err)?;
    let mut w = std::io::BufWriter::new(f);
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| x.to_string());
    writeln!(w, "{CSV_HEADER}").map_err(err)?;
    for t in ticks {
        let decision = t.stop.as_ref().map_or("drive", |r| r.label());
        writeln!(
            w,
            "{:.3},{},{},{},{},{},{},{},{},{},{},{},{}",
            t.t,
            t.velocity[0],
            t.velocity[1],
            decision,
            opt(t.local_goal.map(|g| g[0])),
            opt(t.local_goal.map(|g| g[1])),
            t.min_clearance.map_or(String::new(), |c| c.to_string()),
            opt(t.robot_pose.map(|p| p[0])),
            opt(t.robot_pose.map(|p| p[1])),
            opt(t.robot_pose.map(|p| p[2])),
            opt(t.recorded_cmd.map(|c| c[0])),
            opt(t.recorded_cmd.map(|c| c[1])),
            u8::from(t.guard_limited),
        )
        .map_err(err)?;
    }
    w.flush().map_err(err)
}

/// A point of the base frame at `pose` (x, y, yaw) in the global frame.
fn to_global(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let (s, c) = pose[2].sin_cos();
    [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
}

/// Draw the robot's path (from TF, global frame) in blue, the first recorded plan in grey, local goals as orange
/// dots and the commanded velocity (scaled to 1 s of travel) as red segments every 5th tick. No text: plotters
/// without a font backend cannot lay out labels, and the colours are described in docs/replay.md.
pub fn plot_path(path: &Path, ticks: &[TickRecord], plan: Option<&[[f64; 2]]>) -> Result<(), ReplayError> {
    let perr = |why: String| ReplayError::Plot { path: path.to_owned(), why };
    let poses: Vec<[f64; 3]> = ticks.iter().filter_map(|t| t.robot_pose).collect();
    let mut xs: Vec<f64> = poses.iter().map(|p| p[0]).collect();
    let mut ys: Vec<f64> = poses.iter().map(|p| p[1]).collect();
    for p in plan.unwrap_or(&[]) {
        xs.push(p[0]);
        ys.push(p[1]);
    }
    for t in ticks {
        if let (Some(pose), Some(g)) = (t.robot_pose, t.local_goal) {
            let q = to_global(pose, g);
            xs.push(q[0]);
            ys.push(q[1]);
        }
    }
    let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (mut x0, mut x1, mut y0, mut y1) =
        if xs.is_empty() { (-1.0, 1.0, -1.0, 1.0) } else { (lo(&xs), hi(&xs), lo(&ys), hi(&ys)) };
    // Equal scale on both axes, 0.5 m margin.
    let span = (x1 - x0).max(y1 - y0) + 1.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    (x0, x1, y0, y1) = (cx - span / 2.0, cx + span / 2.0, cy - span / 2.0, cy + span / 2.0);
    const PX: u32 = 800;
    let root = SVGBackend::new(path, (PX, PX)).into_drawing_area();
    let to_px = |p: [f64; 2]| -> (i32, i32) {
        (((p[0] - x0) / (x1 - x0) * PX as f64) as i32, ((y1 - p[1]) / (y1 - y0) * PX as f64) as i32)
    };
    let draw = || -> Result<(), DrawingAreaErrorKind<<SVGBackend<'_> as DrawingBackend>::ErrorType>> {
        root.fill(&WHITE)?;
        // 1 m grid.
        let grey = RGBColor(225, 225, 225);
        for gx in (x0.floor() as i64)..=(x1.ceil() as i64) {
            root.draw(&PathElement::new(vec![to_px([gx as f64, y0]), to_px([gx as f64, y1])], grey))?;
        }
        for gy in (y0.floor() as i64)..=(y1.ceil() as i64) {
            root.draw(&PathElement::new(vec![to_px([x0, gy as f64]), to_px([x1, gy as f64])], grey))?;
        }
        if let Some(plan) = plan {
            let pts: Vec<_> = plan.iter().map(|p| to_px(*p)).collect();
            root.draw(&PathElement::new(pts, RGBColor(140, 140, 140).stroke_width(3)))?;
        }
        let pts: Vec<_> = poses.iter().map(|p| to_px([p[0], p[1]])).collect();
        root.draw(&PathElement::new(pts, BLUE.stroke_width(2)))?;
        for (k, t) in ticks.iter().enumerate() {
            let Some(pose) = t.robot_pose else { continue };
            if let Some(g) = t.local_goal {
                root.draw(&Circle::new(to_px(to_global(pose, g)), 2, RGBColor(255, 140, 0).filled()))?;
            }
            if k % 5 == 0 && t.stop.is_none() {
                let v = [t.velocity[0] as f64, t.velocity[1] as f64];
                let tip = to_global(pose, v);
                root.draw(&PathElement::new(vec![to_px([pose[0], pose[1]]), to_px(tip)], RED.stroke_width(2)))?;
                root.draw(&Circle::new(to_px(tip), 2, RED.filled()))?;
            }
        }
        root.present()
    };
    draw().map_err(|e| perr(e.to_string()))
}
