//! The simulated 2-D LiDAR: exact analytic ray casting against discs, trap bars and the map boundary.
//!
//! This is the simulator's hot loop, so each obstacle is culled to the beams its angular span covers (a disc
//! at distance D with radius r covers `±asin(r/D)` around its bearing) instead of casting every beam against
//! every obstacle; obstacles farther than the range are skipped outright.

use super::geometry::{Disc, Rect};
use super::world::World;
use std::f32::consts::{PI, TAU};

/// Beam directions for a fixed beam count and range.
#[derive(Debug, Clone)]
pub struct Lidar {
    n: usize,
    range: f32,
    cos: Vec<f32>,
    sin: Vec<f32>,
    /// `1/cos`, `1/sin` (±inf on the axes): the boundary cast without divisions.
    inv_cos: Vec<f32>,
    inv_sin: Vec<f32>,
}

impl Lidar {
    /// `n_beams` beams, beam i at `i·2π/n` counter-clockwise from +x, maximum range `range`.
    pub fn new(n_beams: usize, range: f32) -> Self {
        let inc = TAU / n_beams as f32;
        let cos: Vec<f32> = (0..n_beams).map(|i| (i as f32 * inc).cos()).collect();
        let sin: Vec<f32> = (0..n_beams).map(|i| (i as f32 * inc).sin()).collect();
        // Snap near-zero components to exact zero so the axis beams are exactly axis-aligned.
        let snap = |v: f32| if v.abs() < 1e-6 { 0.0 } else { v };
        let cos: Vec<f32> = cos.into_iter().map(snap).collect();
        let sin: Vec<f32> = sin.into_iter().map(snap).collect();
        let inv = |v: &f32| if *v == 0.0 { f32::INFINITY } else { 1.0 / v };
        let inv_cos = cos.iter().map(inv).collect();
        let inv_sin = sin.iter().map(inv).collect();
        Self { n: n_beams, range, cos, sin, inv_cos, inv_sin }
    }

    /// Number of beams.
    pub fn n_beams(&self) -> usize {
        self.n
    }

    /// Maximum range.
    pub fn range(&self) -> f32 {
        self.range
    }

    /// Unit direction of beam `i`.
    pub fn direction(&self, i: usize) -> (f32, f32) {
        (self.cos[i], self.sin[i])
    }

    /// Scan `world` from `(ox, oy)` into `out` (`n_beams` ranges, each ≤ range).
    pub fn scan(&self, world: &World, ox: f32, oy: f32, out: &mut [f32]) {
        debug_assert_eq!(out.len(), self.n);
        let h = world.half_size;
        let r = self.range;
        // The boundary only matters when the agent is within range of a wall.
        if h - ox.abs() < r || h - oy.abs() < r {
            // Distance to the wall each beam points at: (±h − o)/u per axis, the nearer one.
            for (i, o) in out.iter_mut().enumerate() {
                let (c, s) = (self.cos[i], self.sin[i]);
                let tx = (h.copysign(c) - ox) * self.inv_cos[i].abs().copysign(c);
                let ty = (h.copysign(s) - oy) * self.inv_sin[i].abs().copysign(s);
                *o = tx.min(ty).min(r).max(0.0);
            }
        } else {
            out.iter_mut().for_each(|o| *o = r);
        }
        for d in &world.discs {
            self.cast_disc(d, ox, oy, out);
        }
        for dd in &world.dynamic {
            self.cast_disc(&dd.disc, ox, oy, out);
        }
        for rect in &world.rects {
            self.cast_rect(rect, ox, oy, out);
        }
    }

    #[inline]
    fn cast_disc(&self, d: &Disc, ox: f32, oy: f32, out: &mut [f32]) {
        let (dx, dy) = (d.x - ox, d.y - oy);
        let dist2 = dx * dx + dy * dy;
        let reach = self.range + d.r;
        if dist2 >= reach * reach {
            return;
        }
        if dist2 <= d.r * d.r {
            out.iter_mut().for_each(|o| *o = 0.0);
            return;
        }
        // asin(r/D) = atan2(r, sqrt(D² − r²)).
        let half_span = fast_atan2(d.r, (dist2 - d.r * d.r).sqrt());
        let bearing = fast_atan2(dy, dx);
        let c = dist2 - d.r * d.r;
        // b = f·u with f = o − c_disc = −(dx, dy).
        self.for_beams_in(
            bearing - half_span,
            bearing + half_span,
            |i, o| {
                let b = -(dx * self.cos[i] + dy * self.sin[i]);
                let disc = b * b - c;
                if disc >= 0.0 && b < 0.0 {
                    let t = -b - disc.sqrt();
                    if t < *o {
                        *o = t;
                    }
                }
            },
            out,
        );
    }

    #[inline]
    fn cast_rect(&self, rect: &Rect, ox: f32, oy: f32, out: &mut [f32]) {
        if rect.surface_distance(ox, oy) >= self.range {
            return;
        }
        let (dx, dy) = (rect.cx - ox, rect.cy - oy);
        let dist2 = dx * dx + dy * dy;
        let br = rect.bounding_radius();
        let (lo, hi) = if dist2 <= br * br {
            // Close enough that the angular span could exceed π: cast every beam (rare, and exact).
            (0.0, TAU - 1e-6)
        } else {
            // Angular interval of the corners around the bearing to the centre.
            let bearing = fast_atan2(dy, dx);
            let (mut lo, mut hi) = (0.0f32, 0.0f32);
            for (cx, cy) in rect.corners() {
                let mut a = fast_atan2(cy - oy, cx - ox) - bearing;
                if a > PI {
                    a -= TAU;
                } else if a < -PI {
                    a += TAU;
                }
                lo = lo.min(a);
                hi = hi.max(a);
            }
            (bearing + lo, bearing + hi)
        };
        self.for_beams_in(
            lo,
            hi,
            |i, o| {
                if let Some(t) = rect.ray_cast(ox, oy, self.cos[i], self.sin[i]) {
                    if t < *o {
                        *o = t;
                    }
                }
            },
            out,
        );
    }

    /// Call `f(i, &mut out[i])` for every beam whose angle lies in `[lo, hi]` (radians, any real values with
    /// `hi − lo < 2π`), widened by one beam on each side so that rays grazing the edge are not lost to
    /// rounding.
    #[inline]
    fn for_beams_in(&self, lo: f32, hi: f32, mut f: impl FnMut(usize, &mut f32), out: &mut [f32]) {
        let inc = TAU / self.n as f32;
        let first = (lo / inc).floor() as i64;
        let last = (hi / inc).ceil() as i64;
        let count = ((last - first + 1) as usize).min(self.n);
        let n = self.n as i64;
        let mut i = first.rem_euclid(n) as usize;
        for _ in 0..count {
            f(i, &mut out[i]);
            i += 1;
            if i == self.n {
                i = 0;
            }
        }
    }
}

/// `atan2(y, x)` to within 5e-4 rad — only used to pick which beams to cast (the beam window is widened by
/// a whole beam, 0.035 rad, so this error cannot drop a hit), at a fraction of libm's cost.
#[inline]
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (mn, mx) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if mx == 0.0 {
        return 0.0;
    }
    let a = mn / mx;
    let s = a * a;
    // Minimax polynomial for atan on [0, 1].
    let mut r = ((-0.046_496_473 * s + 0.159_314_22) * s - 0.327_622_77) * s * a + a;
    if ay > ax {
        r = std::f32::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::boundary_ray_cast;
    use crate::sim::world::DynamicDisc;
    use rand::{Rng, SeedableRng};

    fn world() -> World {
        World { half_size: 1.0, discs: vec![], rects: vec![], dynamic: vec![], start: [0.0; 2], goal: [0.0; 2] }
    }

    /// Brute force: every beam against every shape, no culling.
    fn brute(l: &Lidar, w: &World, ox: f32, oy: f32) -> Vec<f32> {
        (0..l.n_beams())
            .map(|i| {
                let (ux, uy) = l.direction(i);
                let mut t = boundary_ray_cast(w.half_size, ox, oy, ux, uy);
                for d in w.discs.iter().chain(w.dynamic.iter().map(|d| &d.disc)) {
                    if let Some(h) = d.ray_cast(ox, oy, ux, uy) {
                        t = t.min(h);
                    }
                }
                for r in &w.rects {
                    if let Some(h) = r.ray_cast(ox, oy, ux, uy) {
                        t = t.min(h);
                    }
                }
                t.min(l.range())
            })
            .collect()
    }

    #[test]
    fn fast_atan2_is_accurate() {
        let mut worst = 0.0f32;
        for i in 0..3600 {
            let t = i as f32 / 3600.0 * TAU;
            for r in [0.01f32, 1.0, 7.0] {
                let (y, x) = (r * t.sin(), r * t.cos());
                let mut d = fast_atan2(y, x) - y.atan2(x);
                if d > PI {
                    d -= TAU;
                } else if d < -PI {
                    d += TAU;
                }
                worst = worst.max(d.abs());
            }
        }
        assert!(worst < 5e-4, "max error {worst}");
    }

    #[test]
    fn empty_map_centre_reads_range_or_wall() {
        let l = Lidar::new(180, 1.0);
        let mut out = vec![0.0; 180];
        l.scan(&world(), 0.0, 0.0, &mut out);
        // From the centre the walls are exactly 1 m away along the axes and farther elsewhere.
        assert!(out.iter().all(|&r| (r - 1.0).abs() < 1e-5));
        l.scan(&world(), 0.5, 0.0, &mut out);
        assert!((out[0] - 0.5).abs() < 1e-5, "beam 0 sees the +x wall at 0.5 m");
        assert!((out[90] - 1.0).abs() < 1e-5, "beam 90 (-x) is beyond range");
    }

    #[test]
    fn disc_ahead_in_beam_zero() {
        let l = Lidar::new(180, 1.0);
        let mut w = world();
        w.discs.push(Disc { x: 0.5, y: 0.0, r: 0.2 });
        let mut out = vec![0.0; 180];
        l.scan(&w, 0.0, 0.0, &mut out);
        assert!((out[0] - 0.3).abs() < 1e-5);
        // Beam 45 (+y) is unaffected.
        assert!((out[45] - 1.0).abs() < 1e-5);
        // A disc straddling the ±π wrap (behind the agent along -x) is culled correctly.
        let mut w2 = world();
        w2.discs.push(Disc { x: -0.4, y: 0.0, r: 0.1 });
        l.scan(&w2, 0.0, 0.0, &mut out);
        assert!((out[90] - 0.3).abs() < 1e-5);
    }

    #[test]
    fn disc_within_range_edge_is_seen() {
        // Agent inside the max range of a disc's far side but the near surface just in range.
        let l = Lidar::new(180, 1.0);
        let mut w = world();
        w.half_size = 5.0;
        w.discs.push(Disc { x: 1.1, y: 0.0, r: 0.2 });
        let mut out = vec![0.0; 180];
        l.scan(&w, 0.0, 0.0, &mut out);
        assert!((out[0] - 0.9).abs() < 1e-5);
        w.discs[0].x = 1.25;
        l.scan(&w, 0.0, 0.0, &mut out);
        assert_eq!(out[0], 1.0, "surface at 1.05 m is beyond the 1 m range");
    }

    #[test]
    fn culled_scan_matches_brute_force_on_random_worlds() {
        let l = Lidar::new(180, 1.0);
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut out = vec![0.0; 180];
        for _ in 0..300 {
            let mut w = world();
            for _ in 0..rng.random_range(0..12) {
                w.discs.push(Disc {
                    x: rng.random_range(-1.0..1.0),
                    y: rng.random_range(-1.0..1.0),
                    r: rng.random_range(0.05..0.3),
                });
            }
            for _ in 0..rng.random_range(0..6) {
                let ang = rng.random_range(0.0..PI);
                w.rects.push(Rect::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.02..0.3),
                    rng.random_range(0.02..0.3),
                    ang,
                ));
            }
            w.dynamic.push(DynamicDisc {
                disc: Disc { x: rng.random_range(-1.0..1.0), y: rng.random_range(-1.0..1.0), r: 0.1 },
                vx: 0.0,
                vy: 0.0,
            });
            let (ox, oy) = (rng.random_range(-0.95..0.95), rng.random_range(-0.95..0.95));
            l.scan(&w, ox, oy, &mut out);
            let b = brute(&l, &w, ox, oy);
            for i in 0..180 {
                assert!((out[i] - b[i]).abs() < 1e-4, "beam {i}: culled {} vs brute {} at ({ox},{oy})", out[i], b[i]);
            }
        }
    }
}
