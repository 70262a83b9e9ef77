//! The LiDAR tracker: which of the things the scan sees are moving, and how fast.
//!
//! The motion shield (`planner::shield`) needs each moving obstacle's position and velocity; a single scan
//! has neither. Each tick the scan is cut into segments (neighbouring beams whose ranges differ by less
//! than `jump`); a segment no wider than `max_object_size` is an object, placed at the centre of the disc
//! it shows (the mid bearing, the nearest range plus the estimated radius) in the odometry frame, so the
//! robot's own motion drops out. Objects are matched to the tracks of the ticks before (nearest predicted
//! position within `gate`, greedily), and a track's velocity is the least-squares slope of its last
//! `history` centres, which averages out the beams' 2° quantisation (about 1.7 cm at 0.5 m, 0.17 m/s from
//! one frame difference, about 0.03 m/s from a fit over six). A track is *moving* once it has at least
//! `min_frames` centres and its speed is at least `moving_speed`; walls and large obstacles are never
//! tracked, so they stay static.
//!
//! Hand-rolled: the ROS tracking stacks (`spencer_people_tracking`, `obstacle_detector`) are C++ nodes, not
//! libraries, and the job here is a few hundred lines of plain geometry that must run inside the pure
//! planner core, the replay harness and the simulator's evaluation alike.

use super::shield::MovingObstacle;
use msg_bridge::contract::ObservationContract;
use serde::{Deserialize, Serialize};

/// The tracker's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Neighbouring beams whose ranges differ by more than this belong to different objects, m.
    pub jump: f32,
    /// A segment wider than this (first to last return) is a wall or a large obstacle, never tracked, m.
    pub max_object_size: f32,
    /// A track takes an object within this distance of where it predicts, m.
    pub gate: f32,
    /// Centres kept per track for the velocity fit.
    pub history: usize,
    /// Centres a track needs before it can count as moving.
    pub min_frames: usize,
    /// A track at least this fast is moving, m/s.
    pub moving_speed: f32,
    /// A fitted speed above this is a mismatch, not motion: the track restarts from its newest centre, m/s.
    pub max_speed: f32,
    /// An object farther than this from its track's prediction restarts the velocity fit, m.
    pub maneuver_gate: f32,
    /// Ticks a track survives without an object.
    pub max_missed: u32,
    /// The most a circle's returns may stray from it (RMS), m: the LiDAR's range noise. Larger lets a circle
    /// take in returns that are not on it.
    pub fit_tolerance: f32,
    /// Returns an object needs at least: fewer give no circle to fit.
    pub min_beams: usize,
    /// The most beams searched as one object inside a longer segment (a 0.35 m object 0.25 m away spans
    /// about 40 of 180 beams).
    pub max_window: usize,
}

impl TrackerConfig {
    /// `Err((parameter, rule))` when a value is unusable (the planner's parameter names).
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        if !(self.fit_tolerance.is_finite() && self.fit_tolerance > 0.0 && self.fit_tolerance <= 0.1) {
            return Err(("tracker_fit_tolerance", "must be in (0, 0.1] m"));
        }
        let positive =
            [self.jump, self.max_object_size, self.gate, self.moving_speed, self.max_speed, self.maneuver_gate];
        if !positive.iter().all(|v| v.is_finite() && *v > 0.0) || self.min_beams < 3 || self.history < 2 {
            return Err(("tracker", "distances and speeds must be > 0, min_beams >= 3, history >= 2"));
        }
        Ok(())
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            jump: 0.08,
            max_object_size: 0.35,
            gate: 0.2,
            history: 6,
            min_frames: 2,
            moving_speed: 0.12,
            max_speed: 2.0,
            maneuver_gate: 0.03,
            max_missed: 2,
            min_beams: 3,
            max_window: 60,
            fit_tolerance: 0.001,
        }
    }
}

#[derive(Debug, Clone)]
struct Track {
    /// (time s, centre in the odometry frame), oldest first.
    centres: Vec<(f64, [f64; 2])>,
    radius: f32,
    vel: [f64; 2],
    missed: u32,
    matched: Option<usize>,
}

impl Track {
    fn predict(&self, t: f64) -> [f64; 2] {
        let (t0, c) = *self.centres.last().expect("a track has a centre");
        [c[0] + self.vel[0] * (t - t0), c[1] + self.vel[1] * (t - t0)]
    }

    /// Least-squares velocity over the kept centres (0 with one).
    fn fit(&mut self) {
        let n = self.centres.len() as f64;
        if n < 2.0 {
            self.vel = [0.0, 0.0];
            return;
        }
        let tm = self.centres.iter().map(|c| c.0).sum::<f64>() / n;
        let xm = self.centres.iter().map(|c| c.1[0]).sum::<f64>() / n;
        let ym = self.centres.iter().map(|c| c.1[1]).sum::<f64>() / n;
        let (mut stt, mut stx, mut sty) = (0.0, 0.0, 0.0);
        for (t, c) in &self.centres {
            stt += (t - tm) * (t - tm);
            stx += (t - tm) * (c[0] - xm);
            sty += (t - tm) * (c[1] - ym);
        }
        self.vel = if stt > 0.0 { [stx / stt, sty / stt] } else { [0.0, 0.0] };
    }
}

/// One segment of the scan that is narrow enough to be an object.
#[derive(Debug, Clone, Copy)]
struct Object {
    /// Centre in the odometry frame.
    centre: [f64; 2],
    radius: f32,
    /// Beams `first..first + len` (mod n).
    first: usize,
    len: usize,
    /// RMS distance of the returns from the fitted circle, m.
    rms: f64,
}

/// The tracker with its tracks: build once, call [`Tracker::update`] each tick with the policy's bins.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    max_range: f32,
    /// Unit directions of the contract's beams in the base frame.
    dirs: Vec<[f32; 2]>,
    increment: f32,
    tracks: Vec<Track>,
    objects: Vec<Object>,
    on_moving: Vec<bool>,
    moving: Vec<MovingObstacle>,
    static_points: Vec<[f32; 2]>,
    /// This scan's returns in the base frame, one per bin.
    points: Vec<[f32; 2]>,
    /// Running moments over a segment's returns (`add_object`).
    prefix: Vec<[f64; 9]>,
    /// Candidate (distance, track, object) matches of this tick, and which objects a track took.
    pairs: Vec<(f64, usize, usize)>,
    object_taken: Vec<bool>,
    /// Time of the last update.
    last_t: Option<f64>,
}

/// Scans further apart than this restart every track, s.
const MAX_SCAN_GAP_S: f64 = 0.5;

impl Tracker {
    /// A tracker for `contract`'s beams.
    pub fn new(cfg: TrackerConfig, contract: &ObservationContract) -> Self {
        let n = contract.n_beams;
        let dirs = (0..n)
            .map(|i| {
                let a = contract.beam_angle(i);
                [a.cos(), a.sin()]
            })
            .collect();
        Self {
            cfg,
            max_range: contract.lidar_range,
            dirs,
            increment: contract.beam_increment(),
            tracks: Vec::new(),
            objects: Vec::new(),
            on_moving: vec![false; n],
            moving: Vec::new(),
            static_points: Vec::with_capacity(n),
            points: Vec::with_capacity(n),
            prefix: Vec::with_capacity(n + 1),
            pairs: Vec::new(),
            object_taken: Vec::new(),
            last_t: None,
        }
    }

    /// Forget every track (after a stop, a jump in odometry, a new episode).
    pub fn reset(&mut self) {
        self.tracks.clear();
        self.moving.clear();
        self.last_t = None;
    }

    /// Take one scan: `ranges[i]` is the contract's beam `i` in the base frame (the policy's bins), taken at
    /// time `t` (s) with the base at `pose` = (x, y, yaw) in the odometry frame. `bearings[i]`, when given, is
    /// the exact bearing of the reading bin `i` kept (`msg_bridge::scan::downsample_scan_with_bearings`): a
    /// real laser's readings do not lie on the bins' centre lines, and a circle fit needs the true points.
    pub fn update(&mut self, t: f64, pose: (f64, f64, f64), ranges: &[f32], bearings: Option<&[f32]>) {
        // A gap in the scans (a stop, a LiDAR dropout) or time running back leaves nothing to fit across.
        if self.last_t.is_some_and(|t0| !(t > t0 && t - t0 <= MAX_SCAN_GAP_S)) {
            self.reset();
        }
        self.last_t = Some(t);
        let n = self.dirs.len().min(ranges.len());
        self.points.clear();
        match bearings {
            Some(b) => self.points.extend((0..n).map(|i| {
                let (sn, cs) = b[i].sin_cos();
                [ranges[i] * cs, ranges[i] * sn]
            })),
            None => self.points.extend((0..n).map(|i| [ranges[i] * self.dirs[i][0], ranges[i] * self.dirs[i][1]])),
        }
        let (sy, cy) = pose.2.sin_cos();
        let to_odom =
            |p: [f32; 2]| [pose.0 + cy * p[0] as f64 - sy * p[1] as f64, pose.1 + sy * p[0] as f64 + cy * p[1] as f64];
        self.segment(&ranges[..n], to_odom);

        // Match objects to tracks, nearest pairs first (buffers kept across ticks).
        self.pairs.clear();
        for (ti, tr) in self.tracks.iter().enumerate() {
            let p = tr.predict(t);
            for (oi, o) in self.objects.iter().enumerate() {
                let d = (p[0] - o.centre[0]).hypot(p[1] - o.centre[1]);
                if d < self.cfg.gate as f64 {
                    self.pairs.push((d, ti, oi));
                }
            }
        }
        self.pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        self.object_taken.clear();
        self.object_taken.resize(self.objects.len(), false);
        let object_taken = &mut self.object_taken;
        for tr in &mut self.tracks {
            tr.matched = None;
        }
        for &(_, ti, oi) in &self.pairs {
            if object_taken[oi] || self.tracks[ti].matched.is_some() {
                continue;
            }
            object_taken[oi] = true;
            self.tracks[ti].matched = Some(oi);
        }
        let cfg = self.cfg;
        for tr in &mut self.tracks {
            match tr.matched {
                Some(oi) => {
                    let o = self.objects[oi];
                    // An object off the track's straight line has turned (a bounce, a person stopping): fit
                    // only from the last centre on, so the velocity follows within two ticks.
                    let p = tr.predict(t);
                    if tr.centres.len() >= 2
                        && (p[0] - o.centre[0]).hypot(p[1] - o.centre[1]) > cfg.maneuver_gate as f64
                    {
                        tr.centres.drain(..tr.centres.len() - 1);
                    }
                    tr.centres.push((t, o.centre));
                    if tr.centres.len() > cfg.history.max(2) {
                        tr.centres.remove(0);
                    }
                    tr.radius = o.radius;
                    tr.missed = 0;
                    tr.fit();
                    if tr.vel[0].hypot(tr.vel[1]) > cfg.max_speed as f64 {
                        tr.centres.drain(..tr.centres.len() - 1);
                        tr.vel = [0.0, 0.0];
                    }
                }
                None => tr.missed += 1,
            }
        }
        self.tracks.retain(|tr| tr.missed <= cfg.max_missed);
        for (oi, o) in self.objects.iter().enumerate() {
            if !self.object_taken[oi] {
                self.tracks.push(Track {
                    centres: vec![(t, o.centre)],
                    radius: o.radius,
                    vel: [0.0, 0.0],
                    missed: 0,
                    matched: Some(oi),
                });
            }
        }

        // What the shield gets: the moving tracks seen this tick, in the base frame, and every other return.
        self.moving.clear();
        self.on_moving.iter_mut().for_each(|b| *b = false);
        for tr in &self.tracks {
            let Some(oi) = tr.matched else { continue };
            let speed = tr.vel[0].hypot(tr.vel[1]);
            if tr.centres.len() < cfg.min_frames || speed < cfg.moving_speed as f64 {
                continue;
            }
            let o = self.objects[oi];
            for k in 0..o.len {
                self.on_moving[(o.first + k) % n] = true;
            }
            let c = tr.predict(t);
            let rel = [c[0] - pose.0, c[1] - pose.1];
            let to_base = |w: [f64; 2]| [(cy * w[0] + sy * w[1]) as f32, (-sy * w[0] + cy * w[1]) as f32];
            self.moving.push(MovingObstacle { pos: to_base(rel), vel: to_base(tr.vel), radius: tr.radius });
        }
        self.static_points.clear();
        for ((&r, &on_moving), &p) in ranges[..n].iter().zip(&self.on_moving).zip(&self.points) {
            if r.is_finite() && r < self.max_range && !on_moving {
                self.static_points.push(p);
            }
        }
    }

    /// The moving obstacles of the last update, relative to the robot, in the base frame.
    pub fn moving(&self) -> &[MovingObstacle] {
        &self.moving
    }

    /// The last scan's returns that are not on a moving obstacle, relative to the robot, in the base frame.
    pub fn static_points(&self) -> &[[f32; 2]] {
        &self.static_points
    }

    /// Cut the scan into segments and keep the narrow ones as objects.
    fn segment(&mut self, ranges: &[f32], to_odom: impl Fn([f32; 2]) -> [f64; 2]) {
        self.objects.clear();
        let n = ranges.len();
        let (max_range, jump) = (self.max_range, self.cfg.jump);
        let hit = |i: usize| ranges[i].is_finite() && ranges[i] < max_range;
        let joined = |i: usize, j: usize| hit(i) && hit(j) && (ranges[i] - ranges[j]).abs() < jump;
        if n < 3 {
            return;
        }
        // Start where a segment starts, so none wraps past the end unseen; a scan that is one ring (all joined)
        // is a room, not an object.
        let Some(start) = (0..n).find(|&i| hit(i) && !joined((i + n - 1) % n, i)) else { return };
        let mut k = 0;
        while k < n {
            let i = (start + k) % n;
            if !hit(i) {
                k += 1;
                continue;
            }
            let mut len = 1;
            while len < n && joined((i + len - 1) % n, (i + len) % n) {
                len += 1;
            }
            self.add_object(ranges, i, len, &to_odom);
            k += len;
        }
    }

    /// Keep beams `first..first + len` as an object if they show one. Otherwise look inside for the longest
    /// run of beams that does (a moving disc touching a wall, or crossing a static disc, joins their returns
    /// into one segment), keep it, and search what is left on either side of it.
    fn add_object(&mut self, ranges: &[f32], first: usize, len: usize, to_odom: &impl Fn([f32; 2]) -> [f64; 2]) {
        if len < self.cfg.min_beams {
            return;
        }
        if let Some(o) = self.object(ranges, first, len, to_odom) {
            self.objects.push(o);
            return;
        }
        let n = ranges.len();
        // Running sums of the segment's moments, so a window's circle costs O(1) to screen: only windows whose
        // circle is small enough get the exact fit (the search is otherwise cubic in the segment's length).
        self.prefix.clear();
        self.prefix.push([0.0; 9]);
        for k in 0..len {
            let p = self.points[(first + k) % n];
            let (x, y) = (p[0] as f64, p[1] as f64);
            let last = *self.prefix.last().expect("seeded");
            let m = [x, y, x * x, y * y, x * y, x * x * x, y * y * y, x * x * y, x * y * y];
            self.prefix.push(std::array::from_fn(|j| last[j] + m[j]));
        }
        let max_radius = self.cfg.max_object_size as f64 / 2.0;
        let longest = len.min(self.cfg.max_window).saturating_sub(1);
        for w in (self.cfg.min_beams..=longest).rev() {
            // The best-fitting window of this length, if any fits.
            let mut best: Option<(f64, usize, Object)> = None;
            for s in 0..=len - w {
                let sums: [f64; 9] = std::array::from_fn(|j| self.prefix[s + w][j] - self.prefix[s][j]);
                if !kasa_from_moments(&sums, w as f64).is_some_and(|(_, r)| r <= max_radius) {
                    continue;
                }
                if let Some(o) = self.object(ranges, (first + s) % n, w, to_odom) {
                    let rms = o.rms;
                    if best.as_ref().is_none_or(|b| rms < b.0) {
                        best = Some((rms, s, o));
                    }
                }
            }
            if let Some((_, s, o)) = best {
                self.objects.push(o);
                self.add_object(ranges, first, s, to_odom);
                self.add_object(ranges, (first + s + w) % n, len - s - w, to_odom);
                return;
            }
        }
    }

    fn object(
        &self,
        ranges: &[f32],
        first: usize,
        len: usize,
        to_odom: &impl Fn([f32; 2]) -> [f64; 2],
    ) -> Option<Object> {
        let n = ranges.len();
        let point = |k: usize| {
            let i = (first + k) % n;
            [self.points[i][0] as f64, self.points[i][1] as f64]
        };
        let (a, b) = (point(0), point(len - 1));
        let nearest = (0..len).map(|k| ranges[(first + k) % n]).fold(f32::INFINITY, f32::min) as f64;
        // The first and last returns sit up to one beam inside the object's edges.
        let width = (a[0] - b[0]).hypot(a[1] - b[1]) + nearest * self.increment as f64;
        if width > self.cfg.max_object_size as f64 {
            return None;
        }
        // A circle through the returns (Kåsa's algebraic fit): its centre is what moves, wherever the robot
        // sees the object from. A flat or concave segment (a wall, a bar's corner) is no object.
        let (centre, radius, rms) = fit_circle((0..len).map(point))?;
        let own = centre[0].hypot(centre[1]);
        if !(radius <= self.cfg.max_object_size as f64 / 2.0 && rms <= self.cfg.fit_tolerance as f64 && own > nearest) {
            return None;
        }
        let radius = radius.max(0.02) as f32;
        Some(Object { centre: to_odom([centre[0] as f32, centre[1] as f32]), radius, first, len, rms })
    }
}

/// Kåsa's circle from the raw moments of `n` points (Σx, Σy, Σx², Σy², Σxy, Σx³, Σy³, Σx²y, Σxy²):
/// (centre, radius), the same solution as [`fit_circle`] up to rounding.
fn kasa_from_moments(m: &[f64; 9], n: f64) -> Option<([f64; 2], f64)> {
    let [sx, sy, sxx, syy, sxy, sxxx, syyy, sxxy, sxyy] = *m;
    let (mx, my) = (sx / n, sy / n);
    let suu = sxx - n * mx * mx;
    let svv = syy - n * my * my;
    let suv = sxy - n * mx * my;
    let suuu = sxxx - 3.0 * mx * sxx + 3.0 * mx * mx * sx - n * mx * mx * mx;
    let svvv = syyy - 3.0 * my * syy + 3.0 * my * my * sy - n * my * my * my;
    let suvv = sxyy - 2.0 * my * sxy + my * my * sx - mx * syy + 2.0 * mx * my * sy - n * mx * my * my;
    let svuu = sxxy - 2.0 * mx * sxy + mx * mx * sy - my * sxx + 2.0 * mx * my * sx - n * my * mx * mx;
    kasa_solve([suu, suv, svv], [0.5 * (suuu + suvv), 0.5 * (svvv + svuu)], [mx, my], n)
}

/// The Kåsa circle from the centred second moments `[Suu, Suv, Svv]` and the right-hand side
/// `½ [Suuu + Suvv, Svvv + Svuu]` of `n` points with mean `mean`: solve the 2×2 system for the centre offset.
/// `None` for a degenerate (straight) set. Shared by the exact fit and the O(1) window screen.
fn kasa_solve(s: [f64; 3], r: [f64; 2], mean: [f64; 2], n: f64) -> Option<([f64; 2], f64)> {
    let [suu, suv, svv] = s;
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-12 {
        return None;
    }
    let uc = (r[0] * svv - r[1] * suv) / det;
    let vc = (suu * r[1] - suv * r[0]) / det;
    let radius = (uc * uc + vc * vc + (suu + svv) / n).sqrt();
    radius.is_finite().then_some(([uc + mean[0], vc + mean[1]], radius))
}

/// Kåsa's least-squares circle through `points`: (centre, radius, RMS distance of the points from it), or
/// `None` for fewer than three points or a degenerate (straight) set.
fn fit_circle(points: impl Iterator<Item = [f64; 2]> + Clone) -> Option<([f64; 2], f64, f64)> {
    let n = points.clone().count();
    if n < 3 {
        return None;
    }
    let m = points.clone().fold([0.0, 0.0], |s, p| [s[0] + p[0] / n as f64, s[1] + p[1] / n as f64]);
    // Centred coordinates u, v: solve [Suu Suv; Suv Svv] [uc vc] = ½ [Suuu + Suvv; Svvv + Svuu].
    let (mut suu, mut suv, mut svv, mut r1, mut r2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in points.clone() {
        let (u, v) = (p[0] - m[0], p[1] - m[1]);
        suu += u * u;
        suv += u * v;
        svv += v * v;
        r1 += 0.5 * (u * u * u + u * v * v);
        r2 += 0.5 * (v * v * v + v * u * u);
    }
    let (centre, radius) = kasa_solve([suu, suv, svv], [r1, r2], m, n as f64)?;
    let rms =
        (points.map(|p| ((p[0] - centre[0]).hypot(p[1] - centre[1]) - radius).powi(2)).sum::<f64>() / n as f64).sqrt();
    Some((centre, radius, rms))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Disc;
    use crate::sim::lidar::Lidar;
    use crate::sim::world::{DynamicDisc, World};

    fn empty(half_size: f32) -> World {
        World { half_size, discs: vec![], rects: vec![], dynamic: vec![], start: [0.0, 0.0], goal: [1.5, 1.5] }
    }

    /// The simulator's LiDAR on a world of one moving disc (and a static one), the robot driving: the tracker
    /// must report the moving disc's velocity to within 0.1 m/s and leave the static disc static.
    #[test]
    fn the_simulators_moving_disc_is_tracked_and_the_static_one_is_not() {
        let c = ObservationContract::default();
        let mut world = empty(2.0);
        world.discs.push(Disc { x: 0.5, y: -0.5, r: 0.1 });
        world.dynamic.push(DynamicDisc { disc: Disc { x: 0.7, y: 0.3, r: 0.1 }, vx: -0.3, vy: 0.2 });
        let lidar = Lidar::new(c.n_beams, c.lidar_range);
        let mut tr = Tracker::new(TrackerConfig::default(), &c);
        let mut ranges = vec![0.0; c.n_beams];
        let (mut p, v) = ([0.0f32, 0.0], [0.1f32, 0.05]);
        for k in 0..10 {
            lidar.scan(&world, p[0], p[1], &mut ranges);
            tr.update(k as f64 * 0.1, (p[0] as f64, p[1] as f64, 0.0), &ranges, None);
            if k >= 5 {
                assert_eq!(tr.moving().len(), 1, "tick {k}: {:?}", tr.moving());
                let m = tr.moving()[0];
                assert!((m.vel[0] + 0.3).abs() < 0.1 && (m.vel[1] - 0.2).abs() < 0.1, "{m:?}");
                let d = world.dynamic[0].disc;
                assert!((m.pos[0] - (d.x - p[0])).abs() < 0.05 && (m.pos[1] - (d.y - p[1])).abs() < 0.05, "{m:?}");
                // Its returns are not static points; the static disc's are.
                assert!(tr.static_points().iter().all(|q| (q[0] + p[0] - d.x).hypot(q[1] + p[1] - d.y) > 0.11));
                assert!(tr.static_points().iter().any(|q| (q[0] + p[0] - 0.5).hypot(q[1] + p[1] + 0.5) < 0.11));
            }
            p = [p[0] + v[0] * 0.1, p[1] + v[1] * 0.1];
            world.step_dynamic(0.1);
        }
    }

    #[test]
    fn the_screening_circle_is_the_fits_circle() {
        let pts: Vec<[f64; 2]> = (0..9)
            .map(|k| {
                let a = 2.0 + 0.1 * k as f64;
                [0.4 + 0.12 * a.cos(), -0.3 + 0.12 * a.sin()]
            })
            .collect();
        let mut m = [0.0; 9];
        for p in &pts {
            let (x, y) = (p[0], p[1]);
            let t = [x, y, x * x, y * y, x * y, x * x * x, y * y * y, x * x * y, x * y * y];
            (0..9).for_each(|j| m[j] += t[j]);
        }
        let (c, r) = kasa_from_moments(&m, pts.len() as f64).unwrap();
        let (c2, r2, rms) = fit_circle(pts.iter().copied()).unwrap();
        assert!((r - 0.12).abs() < 1e-9 && (r - r2).abs() < 1e-9 && rms < 1e-9, "{r} {r2} {rms}");
        assert!((c[0] - c2[0]).abs() < 1e-9 && (c[1] + 0.3).abs() < 1e-9, "{c:?}");
    }

    #[test]
    fn a_room_and_an_empty_scan_give_nothing() {
        let c = ObservationContract::default();
        let mut tr = Tracker::new(TrackerConfig::default(), &c);
        for k in 0..5 {
            tr.update(k as f64 * 0.1, (0.0, 0.0, 0.0), &vec![0.5; c.n_beams], None);
            assert!(tr.moving().is_empty());
            assert_eq!(tr.static_points().len(), c.n_beams);
            tr.update(k as f64 * 0.1, (0.0, 0.0, 0.0), &vec![c.lidar_range; c.n_beams], None);
            assert!(tr.moving().is_empty() && tr.static_points().is_empty());
        }
    }

    /// A turned base: the obstacle comes out in the base frame.
    #[test]
    fn the_robots_heading_is_taken_out() {
        let c = ObservationContract::default();
        let world_at = |t: f32| {
            let mut w = empty(2.0);
            w.dynamic.push(DynamicDisc { disc: Disc { x: 0.6 - 0.4 * t, y: 0.0, r: 0.1 }, vx: -0.4, vy: 0.0 });
            w
        };
        let lidar = Lidar::new(c.n_beams, c.lidar_range);
        let mut tr = Tracker::new(TrackerConfig::default(), &c);
        let mut ranges = vec![0.0; c.n_beams];
        let yaw = std::f64::consts::FRAC_PI_2;
        for k in 0..6 {
            // The base faces +y, so the world's +x is the base's −y: rotate the scan by a quarter turn.
            lidar.scan(&world_at(k as f32 * 0.1), 0.0, 0.0, &mut ranges);
            let turned: Vec<f32> = (0..c.n_beams).map(|i| ranges[(i + c.n_beams / 4) % c.n_beams]).collect();
            tr.update(k as f64 * 0.1, (0.0, 0.0, yaw), &turned, None);
        }
        let m = tr.moving()[0];
        assert!(m.pos[1] < -0.3 && m.pos[0].abs() < 0.05, "{m:?}");
        assert!((m.vel[1] - 0.4).abs() < 0.1 && m.vel[0].abs() < 0.1, "{m:?}");
    }
}
