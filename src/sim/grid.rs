//! An occupancy grid of the static world, inflated by the agent radius: used to reject worlds whose goal is
//! unreachable, and (by the sim-robot) as the map a global planner searches.
//!
//! World generation runs this on every episode reset, so it is built for microseconds: each row is a `u128`
//! bit mask, obstacles are stamped only over their bounding boxes, and connectivity is a bit-parallel flood
//! fill (whole free runs of a row are filled in one carry-propagating add) instead of a cell-by-cell BFS.

use super::geometry::Rect;
use super::world::World;

/// Largest grid side supported by the bit-row representation.
pub const MAX_SIDE: usize = 128;

/// Square grid over `[-h, h]²`; a cell is free when its centre is at least the agent radius from every static
/// surface. Connectivity is 4-neighbour (no corner cutting).
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    half_size: f32,
    resolution: f32,
    n: usize,
    free: Vec<u128>,
    reach: Vec<u128>,
}

impl OccupancyGrid {
    /// An all-free grid with cells of `resolution` metres. Panics if the side exceeds [`MAX_SIDE`]
    /// (`SimConfig::validate` rejects such configs first).
    pub fn new(half_size: f32, resolution: f32) -> Self {
        let n = Self::side_for(half_size, resolution);
        assert!(n <= MAX_SIDE, "grid side {n} exceeds {MAX_SIDE}");
        let mask = if n == 128 { u128::MAX } else { (1u128 << n) - 1 };
        Self { half_size, resolution, n, free: vec![mask; n], reach: vec![0; n] }
    }

    /// Cells per side for a map half size and resolution.
    pub fn side_for(half_size: f32, resolution: f32) -> usize {
        ((2.0 * half_size / resolution).ceil() as usize).max(1)
    }

    /// Cells per side.
    pub fn side(&self) -> usize {
        self.n
    }

    /// Cell size in metres.
    pub fn resolution(&self) -> f32 {
        self.resolution
    }

    /// Whether cell `(ix, iy)` is free.
    pub fn is_free(&self, ix: usize, iy: usize) -> bool {
        self.free[iy] >> ix & 1 == 1
    }

    /// World coordinates of a cell centre.
    pub fn cell_centre(&self, ix: usize, iy: usize) -> [f32; 2] {
        [-self.half_size + (ix as f32 + 0.5) * self.resolution, -self.half_size + (iy as f32 + 0.5) * self.resolution]
    }

    /// The cell containing a world point (clamped to the grid).
    pub fn cell_of(&self, p: [f32; 2]) -> (usize, usize) {
        let f = |v: f32| (((v + self.half_size) / self.resolution).floor().max(0.0) as usize).min(self.n - 1);
        (f(p[0]), f(p[1]))
    }

    /// Mark cells occupied by the world's static obstacles, inflated by `agent_radius`. Every inflated shape
    /// is convex, so its cells in a row form one interval, computed analytically per row and cleared with one
    /// mask: O(rows) per obstacle rather than O(cells).
    pub fn rasterise(&mut self, world: &World, agent_radius: f32) {
        let n = self.n;
        // Walls: a cell is free when its centre is at least `agent_radius` inside the map.
        let inner = world.half_size - agent_radius;
        let band = self.x_interval_mask(-inner, inner);
        for iy in 0..n {
            let y = self.cell_centre(0, iy)[1];
            self.free[iy] = if y.abs() <= inner { band } else { 0 };
        }
        for d in &world.discs {
            let reach = d.r + agent_radius;
            self.clear_rows(d.y - reach, d.y + reach, |y| {
                let dy = y - d.y;
                let h2 = reach * reach - dy * dy;
                (h2 > 0.0).then(|| {
                    let h = h2.sqrt();
                    (d.x - h, d.x + h)
                })
            });
        }
        for r in &world.rects {
            let reach = r.bounding_radius() + agent_radius;
            self.clear_rows(r.cy - reach, r.cy + reach, |y| inflated_rect_row(r, agent_radius, y));
        }
    }

    /// For each row whose centre lies in `[y0, y1]`, clear the cells whose centres fall in the open x-interval
    /// `interval(y)` returns.
    fn clear_rows(&mut self, y0: f32, y1: f32, interval: impl Fn(f32) -> Option<(f32, f32)>) {
        let (_, ay) = self.cell_of([0.0, y0]);
        let (_, by) = self.cell_of([0.0, y1]);
        for iy in ay..=by {
            let y = self.cell_centre(0, iy)[1];
            if let Some((x0, x1)) = interval(y) {
                self.free[iy] &= !self.x_interval_mask_open(x0, x1);
            }
        }
    }

    /// Bits of the cells whose centre x lies in the closed interval `[x0, x1]`.
    fn x_interval_mask(&self, x0: f32, x1: f32) -> u128 {
        let lo = ((x0 + self.half_size) / self.resolution - 0.5).ceil();
        let hi = ((x1 + self.half_size) / self.resolution - 0.5).floor();
        self.bit_range(lo, hi)
    }

    /// Bits of the cells whose centre x lies in the open interval `(x0, x1)`.
    fn x_interval_mask_open(&self, x0: f32, x1: f32) -> u128 {
        let lo = ((x0 + self.half_size) / self.resolution - 0.5).floor() + 1.0;
        let hi = ((x1 + self.half_size) / self.resolution - 0.5).ceil() - 1.0;
        self.bit_range(lo, hi)
    }

    fn bit_range(&self, lo: f32, hi: f32) -> u128 {
        let lo = lo.max(0.0);
        let hi = hi.min(self.n as f32 - 1.0);
        if lo > hi || lo.is_nan() || hi.is_nan() {
            return 0;
        }
        let (lo, hi) = (lo as u32, hi as u32);
        let upto = |k: u32| if k >= 127 { u128::MAX } else { (1u128 << (k + 1)) - 1 };
        upto(hi) & !(if lo == 0 { 0 } else { upto(lo - 1) })
    }

    /// Whether `a` and `b` lie in the same 4-connected free region. The start and goal cells count as free
    /// (the spawn clearance already guarantees the points themselves are).
    pub fn connected(&mut self, a: [f32; 2], b: [f32; 2]) -> bool {
        let (ax, ay) = self.cell_of(a);
        let (bx, by) = self.cell_of(b);
        let saved = (self.free[ay], self.free[by]);
        self.free[ay] |= 1 << ax;
        self.free[by] |= 1 << bx;
        self.reach.iter_mut().for_each(|r| *r = 0);
        self.reach[ay] = fill_row(1 << ax, self.free[ay]);
        let n = self.n;
        let mut changed = true;
        while changed && self.reach[by] >> bx & 1 == 0 {
            changed = false;
            // Alternate sweeps down and up, each growing every row from its neighbour's reach.
            for iy in (1..n).chain((0..n - 1).rev()) {
                let mut seed = self.reach[iy];
                if iy > 0 {
                    seed |= self.reach[iy - 1];
                }
                if iy + 1 < n {
                    seed |= self.reach[iy + 1];
                }
                seed &= self.free[iy];
                if seed & !self.reach[iy] != 0 {
                    self.reach[iy] = fill_row(seed, self.free[iy]);
                    changed = true;
                }
            }
        }
        let ok = self.reach[by] >> bx & 1 == 1;
        self.free[ay] = saved.0;
        self.free[by] = saved.1;
        ok
    }
}

/// The x-interval where the horizontal line at `y` meets `rect` inflated by `a` (the Minkowski sum with a
/// disc): the union of the rectangle widened along each of its axes and the four corner discs. The set is
/// convex, so the union of the parts' intervals is one interval.
fn inflated_rect_row(r: &Rect, a: f32, y: f32) -> Option<(f32, f32)> {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    let mut add = |iv: Option<(f32, f32)>| {
        if let Some((l, h)) = iv {
            lo = lo.min(l);
            hi = hi.max(h);
        }
    };
    // Points on the line: p(x) = (x, y); local coordinates are affine in x:
    // lx = (x − cx)·c + (y − cy)·s, ly = −(x − cx)·s + (y − cy)·c.
    let dy = y - r.cy;
    let slab = |hx: f32, hy: f32| -> Option<(f32, f32)> {
        let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
        // |k·u + m| ≤ h for u = x − cx.
        for (k, m, h) in [(r.cos, dy * r.sin, hx), (-r.sin, dy * r.cos, hy)] {
            if k.abs() < 1e-9 {
                if m.abs() > h {
                    return None;
                }
            } else {
                let (a1, a2) = ((-h - m) / k, (h - m) / k);
                lo = lo.max(a1.min(a2));
                hi = hi.min(a1.max(a2));
            }
        }
        (lo <= hi).then_some((r.cx + lo, r.cx + hi))
    };
    add(slab(r.hx + a, r.hy));
    add(slab(r.hx, r.hy + a));
    for (cx, cy) in r.corners() {
        let d = y - cy;
        let h2 = a * a - d * d;
        if h2 > 0.0 {
            let h = h2.sqrt();
            add(Some((cx - h, cx + h)));
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Fill the runs of set bits of `free` that contain a bit of `seed` (`seed ⊆ free`): upward by carry
/// propagation (`free + seed` clears each run from its lowest seed bit up), downward by the same on the
/// bit-reversed masks.
#[inline]
fn fill_row(seed: u128, free: u128) -> u128 {
    let up = |s: u128, x: u128| (x & (x.wrapping_add(s) ^ x)) | s;
    up(seed, free) | up(seed.reverse_bits(), free.reverse_bits()).reverse_bits()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::{Disc, Rect};
    use rand::{Rng, SeedableRng};
    use std::collections::VecDeque;

    fn empty_world() -> World {
        World { half_size: 1.0, discs: vec![], rects: vec![], dynamic: vec![], start: [0.0; 2], goal: [0.0; 2] }
    }

    #[test]
    fn fill_row_fills_whole_runs() {
        let free = 0b0111_0111_1100u128;
        assert_eq!(fill_row(1 << 5, free), 0b0000_0111_1100);
        assert_eq!(fill_row(1 << 9, free), 0b0111_0000_0000);
        assert_eq!(fill_row((1 << 9) | (1 << 3), free), 0b0111_0111_1100);
    }

    #[test]
    fn analytic_rasterisation_matches_per_cell_distances() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let mut g = OccupancyGrid::new(1.0, 0.05);
        let mut mismatches = 0;
        for _ in 0..100 {
            let mut w = empty_world();
            for _ in 0..8 {
                w.discs.push(Disc {
                    x: rng.random_range(-1.0..1.0),
                    y: rng.random_range(-1.0..1.0),
                    r: rng.random_range(0.1..0.3),
                });
            }
            for _ in 0..4 {
                w.rects.push(Rect::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.04,
                    rng.random_range(0.1..0.3),
                    rng.random_range(0.0..std::f32::consts::PI),
                ));
            }
            g.rasterise(&w, 0.05);
            for iy in 0..g.side() {
                for ix in 0..g.side() {
                    let c = g.cell_centre(ix, iy);
                    let d = w.static_surface_distance(c[0], c[1]);
                    // Cells within float rounding of the inflated boundary may go either way.
                    if (d - 0.05).abs() > 1e-4 && g.is_free(ix, iy) != (d >= 0.05) {
                        mismatches += 1;
                    }
                }
            }
        }
        assert_eq!(mismatches, 0);
    }

    #[test]
    fn open_map_is_connected() {
        let mut g = OccupancyGrid::new(1.0, 0.05);
        g.rasterise(&empty_world(), 0.05);
        assert!(g.connected([-0.8, -0.8], [0.8, 0.8]));
    }

    #[test]
    fn a_full_wall_disconnects() {
        let mut w = empty_world();
        w.rects.push(Rect::new(0.0, 0.0, 0.05, 1.0, 0.0));
        let mut g = OccupancyGrid::new(1.0, 0.05);
        g.rasterise(&w, 0.05);
        assert!(!g.connected([-0.5, 0.0], [0.5, 0.0]));
        assert!(g.connected([-0.5, 0.5], [-0.5, -0.5]));
    }

    /// Plain 4-neighbour BFS over `is_free`, the reference for the bit-parallel fill.
    fn bfs(g: &OccupancyGrid, a: [f32; 2], b: [f32; 2]) -> bool {
        let n = g.side();
        let (s, t) = (g.cell_of(a), g.cell_of(b));
        let free = |c: (usize, usize)| c == s || c == t || g.is_free(c.0, c.1);
        let mut seen = vec![false; n * n];
        let mut q = VecDeque::from([s]);
        seen[s.1 * n + s.0] = true;
        while let Some((x, y)) = q.pop_front() {
            if (x, y) == t {
                return true;
            }
            let mut nb = vec![];
            if x > 0 {
                nb.push((x - 1, y));
            }
            if y > 0 {
                nb.push((x, y - 1));
            }
            if x + 1 < n {
                nb.push((x + 1, y));
            }
            if y + 1 < n {
                nb.push((x, y + 1));
            }
            for c in nb {
                if !seen[c.1 * n + c.0] && free(c) {
                    seen[c.1 * n + c.0] = true;
                    q.push_back(c);
                }
            }
        }
        false
    }

    #[test]
    fn flood_fill_matches_bfs_on_random_worlds() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let mut g = OccupancyGrid::new(1.0, 0.05);
        let (mut yes, mut no) = (0, 0);
        for _ in 0..400 {
            let mut w = empty_world();
            for _ in 0..rng.random_range(5..20) {
                w.discs.push(Disc {
                    x: rng.random_range(-1.0..1.0),
                    y: rng.random_range(-1.0..1.0),
                    r: rng.random_range(0.1..0.35),
                });
            }
            for _ in 0..rng.random_range(0..8) {
                w.rects.push(Rect::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.04,
                    rng.random_range(0.1..0.6),
                    rng.random_range(0.0..std::f32::consts::PI),
                ));
            }
            g.rasterise(&w, 0.05);
            let a = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let b = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let fast = g.connected(a, b);
            assert_eq!(fast, bfs(&g, a, b));
            if fast {
                yes += 1
            } else {
                no += 1
            }
        }
        assert!(yes > 20 && no > 20, "both cases exercised: {yes} connected, {no} not");
    }
}
