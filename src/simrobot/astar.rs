//! The global planner the sim-robot publishes on `/plan`: A* on the known static map, as Nav2's planner server
//! would hand the controller a path — around obstacles and traps, not the straight line to the goal.
//!
//! The search runs on the simulator's own [`OccupancyGrid`] (cells whose centre is at least the agent radius
//! from every static surface), so a goal the world generator accepted as reachable always gets a path. Like a
//! Nav2 costmap's inflation layer, cells closer than `clearance` to a static surface cost more, which keeps the
//! path off the walls where the robot can follow it; dynamic obstacles are not on the map (the local planner
//! handles them).

use crate::sim::grid::OccupancyGrid;
use crate::sim::World;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// How much a cell touching the inflated obstacle costs relative to open space (the multiplier rises
/// quadratically from 1 at `clearance` to `1 + INFLATION_WEIGHT` at the surface).
const INFLATION_WEIGHT: f32 = 8.0;

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f32,
    cell: usize,
}
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on f; ties broken by cell index so the search is deterministic.
        o.f.total_cmp(&self.f).then_with(|| o.cell.cmp(&self.cell))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// A path from `world.start` to `world.goal` around the static obstacles: the exact start, the centres of
/// the grid cells in between (8-connected, no corner cutting past a blocked cell), the exact goal. `None`
/// when the goal is not reachable on the grid.
pub fn plan_path(world: &World, agent_radius: f32, resolution: f32, clearance: f32) -> Option<Vec<[f32; 2]>> {
    let mut grid = OccupancyGrid::new(world.half_size, resolution);
    grid.rasterise(world, agent_radius);
    let n = grid.side();
    let (sx, sy) = grid.cell_of(world.start);
    let (gx, gy) = grid.cell_of(world.goal);
    let (s, g) = (sy * n + sx, gy * n + gx);
    // The start and goal cells count as free, as in the generator's reachability test.
    let free = |c: usize| c == s || c == g || grid.is_free(c % n, c / n);
    let clearance = clearance.max(1e-3);
    let penalty: Vec<f32> = (0..n * n)
        .map(|c| {
            let p = grid.cell_centre(c % n, c / n);
            let d = world.static_surface_distance(p[0], p[1]);
            let x = ((clearance - d) / clearance).clamp(0.0, 1.0);
            1.0 + INFLATION_WEIGHT * x * x
        })
        .collect();
    let h = |c: usize| {
        let (dx, dy) = ((c % n).abs_diff(gx) as f32, (c / n).abs_diff(gy) as f32);
        resolution * (dx.max(dy) + (std::f32::consts::SQRT_2 - 1.0) * dx.min(dy))
    };
    let mut cost = vec![f32::INFINITY; n * n];
    let mut parent = vec![usize::MAX; n * n];
    let mut heap = BinaryHeap::new();
    cost[s] = 0.0;
    heap.push(Open { f: h(s), cell: s });
    while let Some(Open { f, cell }) = heap.pop() {
        if cell == g {
            break;
        }
        if f > cost[cell] + h(cell) + 1e-6 {
            continue; // a stale heap entry
        }
        let (x, y) = ((cell % n) as i64, (cell / n) as i64);
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= n as i64 || ny >= n as i64 {
                continue;
            }
            let next = ny as usize * n + nx as usize;
            if !free(next) {
                continue;
            }
            if dx != 0 && dy != 0 && !(free(y as usize * n + nx as usize) && free(ny as usize * n + x as usize)) {
                continue;
            }
            let len = if dx != 0 && dy != 0 { std::f32::consts::SQRT_2 } else { 1.0 } * resolution;
            let c = cost[cell] + len * 0.5 * (penalty[cell] + penalty[next]);
            if c < cost[next] {
                cost[next] = c;
                parent[next] = cell;
                heap.push(Open { f: c + h(next), cell: next });
            }
        }
    }
    if !cost[g].is_finite() {
        return None;
    }
    let mut cells = vec![g];
    while let Some(&c) = cells.last() {
        if c == s {
            break;
        }
        cells.push(parent[c]);
    }
    cells.reverse();
    let mut points = vec![world.start];
    points.extend(cells.iter().skip(1).take(cells.len().saturating_sub(2)).map(|&c| grid.cell_centre(c % n, c / n)));
    points.push(world.goal);
    Some(points)
}

/// Length of a polyline, m.
pub fn path_length(points: &[[f32; 2]]) -> f32 {
    points.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Rect;

    fn world(rects: Vec<Rect>) -> World {
        World { half_size: 1.0, discs: vec![], rects, dynamic: vec![], start: [-0.7, 0.0], goal: [0.7, 0.0] }
    }

    #[test]
    fn open_map_gives_a_near_straight_path() {
        let p = plan_path(&world(vec![]), 0.05, 0.05, 0.25).unwrap();
        assert_eq!(p.first(), Some(&[-0.7, 0.0]));
        assert_eq!(p.last(), Some(&[0.7, 0.0]));
        assert!(path_length(&p) < 1.5, "{}", path_length(&p));
    }

    #[test]
    fn a_wall_is_walked_around_with_clearance() {
        // A wall across the middle with a gap at the top.
        let w = world(vec![Rect::new(0.0, -0.25, 0.04, 0.75, 0.0)]);
        let p = plan_path(&w, 0.05, 0.05, 0.25).unwrap();
        assert!(path_length(&p) > 1.6, "the path must detour: {}", path_length(&p));
        let min_d = p.iter().map(|q| w.static_surface_distance(q[0], q[1])).fold(f32::INFINITY, f32::min);
        assert!(min_d >= 0.05, "path point {min_d} m from a surface");
        // Every step is at most one diagonal cell (plus the exact start and goal inside their cells).
        assert!(p.windows(2).all(|s| (s[1][0] - s[0][0]).hypot(s[1][1] - s[0][1]) < 0.11));
    }

    #[test]
    fn an_enclosed_goal_has_no_path() {
        let w = world(vec![Rect::new(0.0, 0.0, 0.04, 1.0, 0.0)]);
        assert!(plan_path(&w, 0.05, 0.05, 0.25).is_none());
    }
}
