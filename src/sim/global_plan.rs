//! The global planner of the simulator: A* on the known static map, as Nav2's planner server would hand the
//! controller a path — around obstacles and traps, not the straight line to the goal. The sim-robot publishes
//! it on `/plan`; under the plan goal protocol (`contract.goal = "plan"`) every episode plans it at reset and
//! the observation's goal is the carrot on it, as on the robot.
//!
//! The search runs on the simulator's own [`OccupancyGrid`] (cells whose centre is at least the agent radius
//! from every static surface), so a goal the world generator accepted as reachable always gets a path. Like a
//! Nav2 costmap's inflation layer, cells closer than `clearance` to a static surface cost more, which keeps the
//! path off the walls where the robot can follow it; dynamic obstacles are not on the map (the local planner
//! handles them).

use super::config::SimConfig;
use super::grid::OccupancyGrid;
use super::World;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// How much a cell touching the inflated obstacle costs relative to open space (the multiplier rises
/// quadratically from 1 at `clearance` to `1 + INFLATION_WEIGHT` at the surface).
const INFLATION_WEIGHT: f32 = 8.0;

/// A grid cell on a search's open list, ordered as a min-heap on `f` (A*'s f = g + h; Dijkstra's distance).
#[derive(Clone, Copy, PartialEq)]
pub(crate) struct Open {
    pub(crate) f: f32,
    pub(crate) cell: usize,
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

/// The 8-connected moves out of `cell` on an `n × n` grid whose cells `free` says are passable: `(next,
/// diagonal)`, a diagonal only when both cells it passes between are free (no corner cutting).
pub(crate) fn moves(n: usize, cell: usize, free: impl Fn(usize) -> bool) -> impl Iterator<Item = (usize, bool)> {
    let (x, y) = ((cell % n) as i64, (cell / n) as i64);
    [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)].into_iter().filter_map(move |(dx, dy)| {
        let (nx, ny) = (x + dx, y + dy);
        if nx < 0 || ny < 0 || nx >= n as i64 || ny >= n as i64 {
            return None;
        }
        let next = ny as usize * n + nx as usize;
        let diag = dx != 0 && dy != 0;
        let passable =
            free(next) && !(diag && !(free(y as usize * n + nx as usize) && free(ny as usize * n + x as usize)));
        passable.then_some((next, diag))
    })
}

/// A path from `world.start` to `world.goal` around the static obstacles: the exact start, the centres of
/// the grid cells in between where the path turns (8-connected, no corner cutting past a blocked cell; cells
/// inside a straight run are left out, as they lie on it), the exact goal. `None` when the goal is not
/// reachable on the grid.
pub fn plan_path(world: &World, agent_radius: f32, resolution: f32, clearance: f32) -> Option<Vec<[f32; 2]>> {
    let mut grid = OccupancyGrid::new(world.half_size, resolution);
    grid.rasterise(world, agent_radius);
    let n = grid.side();
    let (sx, sy) = grid.cell_of(world.start);
    let (gx, gy) = grid.cell_of(world.goal);
    let (s, g) = (sy * n + sx, gy * n + gx);
    // Per cell, computed once in row order (the search then needs no division per neighbour): whether it is
    // free (the start and goal cells count as free, as in the generator's reachability test) and the octile
    // distance to the goal, A*'s heuristic (admissible: every cell costs at least its length).
    let mut free = vec![false; n * n];
    let mut h = vec![0.0f32; n * n];
    for iy in 0..n {
        for ix in 0..n {
            let c = iy * n + ix;
            free[c] = c == s || c == g || grid.is_free(ix, iy);
            let (dx, dy) = (ix.abs_diff(gx) as f32, iy.abs_diff(gy) as f32);
            h[c] = resolution * (dx.max(dy) + (std::f32::consts::SQRT_2 - 1.0) * dx.min(dy));
        }
    }
    let penalty = inflation_penalty(world, &grid, clearance.max(1e-3));
    let mut cost = vec![f32::INFINITY; n * n];
    let mut parent = vec![usize::MAX; n * n];
    let mut heap = BinaryHeap::new();
    cost[s] = 0.0;
    heap.push(Open { f: h[s], cell: s });
    let (straight, diagonal) = (resolution, std::f32::consts::SQRT_2 * resolution);
    while let Some(Open { f, cell }) = heap.pop() {
        if cell == g {
            break;
        }
        if f > cost[cell] + h[cell] + 1e-6 {
            continue; // a stale heap entry
        }
        for (next, diag) in moves(n, cell, |c| free[c]) {
            let len = if diag { diagonal } else { straight };
            let c = cost[cell] + len * 0.5 * (penalty[cell] + penalty[next]);
            if c < cost[next] {
                cost[next] = c;
                parent[next] = cell;
                heap.push(Open { f: c + h[next], cell: next });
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
    // Keep the cells where the path turns: a cell in the middle of a straight run lies exactly on the
    // segment between its neighbours, so dropping it changes neither the path nor any carrot on it, and the
    // follower's closest-point search has a few segments to scan instead of one per cell.
    let mut points = vec![world.start];
    for k in 1..cells.len().saturating_sub(1) {
        let step = |a: usize, b: usize| ((b % n) as i64 - (a % n) as i64, (b / n) as i64 - (a / n) as i64);
        let straight = k >= 2 && k + 2 < cells.len() && step(cells[k - 1], cells[k]) == step(cells[k], cells[k + 1]);
        if !straight {
            points.push(grid.cell_centre(cells[k] % n, cells[k] / n));
        }
    }
    points.push(world.goal);
    Some(points)
}

/// Each cell's cost multiplier: `1 + INFLATION_WEIGHT·x²` with `x = clamp((clearance − d)/clearance, 0, 1)`
/// and `d` the cell centre's distance to the nearest static surface. The multiplier falls with `d`, so it is
/// the largest of the multipliers of each obstacle alone; each obstacle stamps only the cells within
/// `clearance` of its bounding circle, which is the same value as scanning every obstacle for every cell at a
/// fraction of the cost (this runs at every reset under the plan protocol).
pub fn inflation_penalty(world: &World, grid: &OccupancyGrid, clearance: f32) -> Vec<f32> {
    let n = grid.side();
    let mut penalty = vec![1.0f32; n * n];
    let weight = |d: f32| {
        let x = ((clearance - d) / clearance).clamp(0.0, 1.0);
        1.0 + INFLATION_WEIGHT * x * x
    };
    // Raise the cells of the box `lo..hi` to the multiplier of their distance `dist` to one obstacle.
    let mut stamp = |lo: [f32; 2], hi: [f32; 2], dist: &dyn Fn(f32, f32) -> f32| {
        let (x0, y0) = grid.cell_of(lo);
        let (x1, y1) = grid.cell_of(hi);
        for iy in y0..=y1 {
            for ix in x0..=x1 {
                let p = grid.cell_centre(ix, iy);
                let c = &mut penalty[iy * n + ix];
                *c = c.max(weight(dist(p[0], p[1])));
            }
        }
    };
    // The walls: the band within `clearance` of each side.
    let h = world.half_size;
    let b = clearance.min(h);
    let wall = |x: f32, y: f32| crate::sim::geometry::boundary_distance(h, x, y);
    for (lo, hi) in [([-h, -h], [-h + b, h]), ([h - b, -h], [h, h]), ([-h, -h], [h, -h + b]), ([-h, h - b], [h, h])] {
        stamp(lo, hi, &wall);
    }
    for d in &world.discs {
        let k = d.r + clearance;
        stamp([d.x - k, d.y - k], [d.x + k, d.y + k], &|x, y| d.surface_distance(x, y));
    }
    for r in &world.rects {
        let k = r.bounding_radius() + clearance;
        stamp([r.cx - k, r.cy - k], [r.cx + k, r.cy + k], &|x, y| r.surface_distance(x, y));
    }
    penalty
}

/// The plan an episode of `world` follows under `cfg`: [`plan_for`]. A world generated with `require_reachable` always has one; without it an
/// unreachable goal gets the straight line, so the carrot still points at the goal.
pub fn episode_plan(world: &World, cfg: &SimConfig) -> Vec<[f32; 2]> {
    plan_for(world, cfg).unwrap_or_else(|| vec![world.start, world.goal])
}

/// [`plan_path`] with the config's settings: first keeping `plan_margin` beyond the agent radius, then (when
/// no path keeps it) without. `None` when the goal is not reachable at all.
pub fn plan_for(world: &World, cfg: &SimConfig) -> Option<Vec<[f32; 2]>> {
    let plan = |r: f32| plan_path(world, r, cfg.grid_resolution, cfg.plan_clearance);
    (cfg.plan_margin > 0.0)
        .then(|| plan(cfg.agent_radius() + cfg.plan_margin))
        .flatten()
        .or_else(|| plan(cfg.agent_radius()))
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
        // Straight runs are one segment each, and no segment passes closer than the agent radius to a surface.
        assert!(p.len() < 20, "{} points", p.len());
        for s in p.windows(2) {
            for k in 0..=20 {
                let t = k as f32 / 20.0;
                let q = [s[0][0] + t * (s[1][0] - s[0][0]), s[0][1] + t * (s[1][1] - s[0][1])];
                assert!(w.static_surface_distance(q[0], q[1]) >= 0.05, "segment {s:?} passes {q:?}");
            }
        }
    }

    #[test]
    fn the_stamped_inflation_equals_the_nearest_surface_formula() {
        use crate::sim::geometry::Disc;
        let mut w = world(vec![Rect::new(0.3, -0.2, 0.04, 0.25, 0.7), Rect::new(-0.5, 0.5, 0.2, 0.04, 0.0)]);
        w.discs = vec![Disc { x: 0.1, y: 0.4, r: 0.2 }, Disc { x: -0.6, y: -0.6, r: 0.15 }];
        let mut grid = OccupancyGrid::new(w.half_size, 0.05);
        grid.rasterise(&w, 0.05);
        let pen = inflation_penalty(&w, &grid, 0.25);
        let n = grid.side();
        for (c, &got) in pen.iter().enumerate() {
            let p = grid.cell_centre(c % n, c / n);
            let x = ((0.25 - w.static_surface_distance(p[0], p[1])) / 0.25).clamp(0.0, 1.0);
            assert_eq!(got, 1.0 + INFLATION_WEIGHT * x * x, "cell {c} at {p:?}");
        }
    }

    #[test]
    fn an_enclosed_goal_has_no_path() {
        let w = world(vec![Rect::new(0.0, 0.0, 0.04, 1.0, 0.0)]);
        assert!(plan_path(&w, 0.05, 0.05, 0.25).is_none());
    }
}
