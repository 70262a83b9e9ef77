//! SVG drawings of a scene — obstacles, traps, start, goal, LiDAR rays — and of episode trajectories over it
//! (the paper's Fig. 5).

use super::geometry::{Disc, Rect};
use super::lidar::Lidar;
use super::{Outcome, World};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::Path;

/// A path drawn over the scene.
#[derive(Debug, Clone)]
pub struct Trace {
    /// Positions in world coordinates.
    pub points: Vec<[f32; 2]>,
    /// The episode's outcome, which picks the colour (green success, red collision, orange timeout).
    pub outcome: Option<Outcome>,
    /// Dashed line (used for dynamic obstacles' paths).
    pub dashed: bool,
}

/// What to draw.
#[derive(Debug, Clone, Default)]
pub struct SceneDrawing<'a> {
    /// LiDAR rays from a position: `(lidar, origin, ranges)`.
    pub rays: Option<(&'a Lidar, [f32; 2], &'a [f32])>,
    /// Agent trajectories and dynamic obstacles' paths.
    pub traces: Vec<Trace>,
}

const PX: u32 = 640;

/// Render `world` and `drawing` to an SVG file at `path`.
pub fn render_svg(path: &Path, world: &World, drawing: &SceneDrawing<'_>) -> Result<(), String> {
    let root = SVGBackend::new(path, (PX, PX)).into_drawing_area();
    draw(&root, world, drawing).map_err(|e| format!("cannot draw {}: {e}", path.display()))?;
    root.present().map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Render several scenes side by side into one SVG at `path`: `cols` panels per row, each `panel_px` square,
/// in the order given (row by row).
pub fn render_grid_svg(
    path: &Path,
    panels: &[(&World, SceneDrawing<'_>)],
    cols: usize,
    panel_px: u32,
) -> Result<(), String> {
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let root = SVGBackend::new(path, (cols as u32 * panel_px, rows as u32 * panel_px)).into_drawing_area();
    let err = |e: String| format!("cannot draw {}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    for (area, (world, drawing)) in root.split_evenly((rows, cols)).iter().zip(panels) {
        draw(area, world, drawing).map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    world: &World,
    d: &SceneDrawing<'_>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let h = world.half_size;
    // Sized from the area, so a panel of a grid is drawn like a whole picture (640 px: 20 px margin).
    let (w_px, h_px) = root.dim_in_pixel();
    let side = w_px.min(h_px) as f32;
    let margin = 20.0f32 * side / PX as f32;
    let scale = (side - 2.0 * margin) / (2.0 * h);
    let to_px =
        |x: f32, y: f32| -> (i32, i32) { ((margin + (x + h) * scale) as i32, (margin + (h - y) * scale) as i32) };
    // Map boundary.
    root.draw(&Rectangle::new([to_px(-h, h), to_px(h, -h)], BLACK.stroke_width(3)))?;
    let obstacle = RGBColor(90, 90, 100).filled();
    let disc = |c: &Disc, style: ShapeStyle| Circle::new(to_px(c.x, c.y), (c.r * scale) as i32, style);
    for c in &world.discs {
        root.draw(&disc(c, obstacle))?;
    }
    let trap = RGBColor(150, 60, 30).filled();
    for r in &world.rects {
        root.draw(&Polygon::new(rect_px(r, &to_px), trap))?;
    }
    if let Some((lidar, o, ranges)) = d.rays {
        let ray = RGBColor(70, 130, 220).mix(0.35).stroke_width(1);
        for (i, &r) in ranges.iter().enumerate() {
            let (ux, uy) = lidar.direction(i);
            root.draw(&PathElement::new(vec![to_px(o[0], o[1]), to_px(o[0] + ux * r, o[1] + uy * r)], ray))?;
        }
    }
    for t in &d.traces {
        let colour = match t.outcome {
            Some(Outcome::Success) => RGBColor(20, 150, 60),
            Some(Outcome::Collision) => RGBColor(210, 30, 30),
            Some(Outcome::Timeout) => RGBColor(230, 140, 0),
            None => RGBColor(120, 60, 170),
        };
        let pts: Vec<(i32, i32)> = t.points.iter().map(|p| to_px(p[0], p[1])).collect();
        if t.dashed {
            root.draw(&DashedPathElement::new(pts, 6, 5, colour.stroke_width(2)))?;
        } else {
            root.draw(&PathElement::new(pts, colour.stroke_width(2)))?;
        }
    }
    let dynamic = RGBColor(200, 120, 200).mix(0.8).filled();
    for dd in &world.dynamic {
        root.draw(&disc(&dd.disc, dynamic))?;
    }
    root.draw(&Circle::new(to_px(world.start[0], world.start[1]), 7, BLUE.filled()))?;
    let (gx, gy) = to_px(world.goal[0], world.goal[1]);
    root.draw(&Cross::new((gx, gy), 9, RED.stroke_width(4)))?;
    Ok(())
}

fn rect_px(r: &Rect, to_px: &impl Fn(f32, f32) -> (i32, i32)) -> Vec<(i32, i32)> {
    r.corners().iter().map(|&(x, y)| to_px(x, y)).collect()
}
