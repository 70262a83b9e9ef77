//! The paper's evaluation metrics (Section IV-A): SR, CR, SPL, SCT, with 95% Wilson intervals for the rates.

use crate::sim::{EpisodeRecord, Outcome, World};
use serde::{Deserialize, Serialize};

/// Aggregate metrics over a set of episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Success rate.
    pub sr: f64,
    /// Collision rate (walls included).
    pub cr: f64,
    /// Timeout rate.
    pub timeout: f64,
    /// Success weighted by path length: `(1/N) Σ S_i · L_i / max(P_i, L_i)`.
    pub spl: f64,
    /// Success weighted by completion time: `(1/N) Σ S_i · T_opt,i / max(T_act,i, T_opt,i)`, `T_opt = L/v_max`.
    pub sct: f64,
    /// 95% Wilson interval of SR.
    pub sr_ci: [f64; 2],
    /// 95% Wilson interval of CR.
    pub cr_ci: [f64; 2],
    /// Number of episodes N.
    pub episodes: usize,
    /// Mean travelled path length P over all episodes (m).
    pub mean_path_length: f64,
    /// Mean episode time over all episodes (s).
    pub mean_time_s: f64,
}

/// 95% Wilson score interval for `k` successes in `n` trials.
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Metrics of `records`; `v_max` gives T_opt.
pub fn compute(records: &[EpisodeRecord], v_max: f32) -> Metrics {
    let n = records.len();
    let count = |o: Outcome| records.iter().filter(|r| r.outcome == o).count();
    let (ks, kc, kt) = (count(Outcome::Success), count(Outcome::Collision), count(Outcome::Timeout));
    let nf = n.max(1) as f64;
    let mut spl = 0.0;
    let mut sct = 0.0;
    for r in records.iter().filter(|r| r.outcome == Outcome::Success) {
        let l = r.start_goal_distance as f64;
        spl += l / (r.path_length as f64).max(l);
        let t_opt = l / v_max as f64;
        sct += t_opt / (r.time_s as f64).max(t_opt);
    }
    Metrics {
        sr: ks as f64 / nf,
        cr: kc as f64 / nf,
        timeout: kt as f64 / nf,
        spl: spl / nf,
        sct: sct / nf,
        sr_ci: wilson_interval(ks, n),
        cr_ci: wilson_interval(kc, n),
        episodes: n,
        mean_path_length: records.iter().map(|r| r.path_length as f64).sum::<f64>() / nf,
        mean_time_s: records.iter().map(|r| r.time_s as f64).sum::<f64>() / nf,
    }
}

/// How a timed-out episode ended, from the agent's last positions. It tells a policy that parks short of the
/// goal (a fixed point of the deterministic policy: the same observation gives the same near-zero action, and
/// with no memory it never leaves) from one that circles or dithers in place, and from one that roams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeoutKind {
    /// Within [`PARKED_RADIUS`] of its final position for the last [`PARKED_WINDOW`] steps.
    Parked,
    /// Not parked, but within [`CONFINED_RADIUS`] of its final position for the last [`CONFINED_WINDOW`] steps.
    Confined,
    /// Anything else.
    Wandering,
}

/// Steps (10 s at 10 Hz) a parked agent has not moved for.
pub const PARKED_WINDOW: usize = 100;
/// Metres a parked agent stays within.
pub const PARKED_RADIUS: f32 = 0.01;
/// Steps (30 s) a confined agent has stayed near its final position for.
pub const CONFINED_WINDOW: usize = 300;
/// Metres a confined agent stays within.
pub const CONFINED_RADIUS: f32 = 0.25;

/// Classify a timed-out episode from its agent positions (start first, final position last).
pub fn classify_timeout(path: &[[f32; 2]]) -> TimeoutKind {
    let Some(&end) = path.last() else { return TimeoutKind::Wandering };
    let within = |window: usize, radius: f32| {
        path[path.len().saturating_sub(window + 1)..].iter().all(|p| (p[0] - end[0]).hypot(p[1] - end[1]) <= radius)
    };
    if within(PARKED_WINDOW, PARKED_RADIUS) {
        TimeoutKind::Parked
    } else if within(CONFINED_WINDOW, CONFINED_RADIUS) {
        TimeoutKind::Confined
    } else {
        TimeoutKind::Wandering
    }
}

/// The timeouts of an evaluation split by [`TimeoutKind`], as fractions of all episodes (they sum to
/// [`Metrics::timeout`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TimeoutBreakdown {
    /// Timed out parked.
    pub parked: f64,
    /// Timed out circling or dithering in place.
    pub confined: f64,
    /// Timed out roaming.
    pub wandering: f64,
    /// Median distance from the goal (m) at which the parked episodes stopped; `None` when none parked.
    pub parked_goal_distance_median: Option<f64>,
}

/// Split `timeouts` (each episode's kind and final distance to the goal) over `episodes` episodes.
pub fn timeout_breakdown(timeouts: &[(TimeoutKind, f32)], episodes: usize) -> TimeoutBreakdown {
    let nf = episodes.max(1) as f64;
    let rate = |k: TimeoutKind| timeouts.iter().filter(|t| t.0 == k).count() as f64 / nf;
    let mut parked: Vec<f32> = timeouts.iter().filter(|t| t.0 == TimeoutKind::Parked).map(|t| t.1).collect();
    parked.sort_by(f32::total_cmp);
    let median = (!parked.is_empty()).then(|| {
        let m = parked.len() / 2;
        if parked.len() % 2 == 1 {
            parked[m] as f64
        } else {
            0.5 * (parked[m - 1] as f64 + parked[m] as f64)
        }
    });
    TimeoutBreakdown {
        parked: rate(TimeoutKind::Parked),
        confined: rate(TimeoutKind::Confined),
        wandering: rate(TimeoutKind::Wandering),
        parked_goal_distance_median: median,
    }
}

/// What a collision was with: the nearest surface to the agent when the episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CollisionKind {
    /// The map's boundary wall.
    Wall,
    /// A static disc.
    Disc,
    /// A bar of an H-shaped trap.
    Trap,
    /// A moving disc the agent was driving towards.
    Dynamic,
    /// A moving disc that ran into an agent that was not closing on it (still, or moving away): a collision a
    /// policy can only avoid by seeing where the disc is going, which one LiDAR frame does not show.
    DynamicRunDown,
}

/// Speed (m/s) towards a moving disc below which the agent is taken as not closing on it.
pub const RUN_DOWN_CLOSING_SPEED: f32 = 0.02;

/// Classify a collision from the world at its end (dynamic discs where they were), the agent's position and
/// its velocity.
pub fn classify_collision(world: &World, pos: [f32; 2], vel: [f32; 2]) -> CollisionKind {
    let [px, py] = pos;
    let mut best = (crate::sim::geometry::boundary_distance(world.half_size, px, py), CollisionKind::Wall);
    let mut consider = |d: f32, k: CollisionKind| {
        if d < best.0 {
            best = (d, k);
        }
    };
    for disc in &world.discs {
        consider(disc.surface_distance(px, py), CollisionKind::Disc);
    }
    for r in &world.rects {
        consider(r.surface_distance(px, py), CollisionKind::Trap);
    }
    let mut nearest_dynamic = None;
    for dd in &world.dynamic {
        let d = dd.disc.surface_distance(px, py);
        if d < best.0 {
            best = (d, CollisionKind::Dynamic);
            nearest_dynamic = Some(dd.disc);
        }
    }
    match (best.1, nearest_dynamic) {
        (CollisionKind::Dynamic, Some(disc)) => {
            let (nx, ny) = (disc.x - px, disc.y - py);
            let n = nx.hypot(ny).max(1e-6);
            let closing = (vel[0] * nx + vel[1] * ny) / n;
            if closing < RUN_DOWN_CLOSING_SPEED {
                CollisionKind::DynamicRunDown
            } else {
                CollisionKind::Dynamic
            }
        }
        (k, _) => k,
    }
}

/// The collisions of an evaluation split by what was hit, as fractions of all episodes (they sum to
/// [`Metrics::cr`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CollisionBreakdown {
    /// Into the boundary wall.
    pub wall: f64,
    /// Into a static disc.
    pub disc: f64,
    /// Into an H-trap bar.
    pub trap: f64,
    /// Into a moving disc the agent was driving towards.
    pub dynamic: f64,
    /// Run down by a moving disc while still or moving away from it ([`CollisionKind::DynamicRunDown`]).
    pub dynamic_run_down: f64,
}

/// Split `collisions` (each collided episode's kind) over `episodes` episodes.
pub fn collision_breakdown(collisions: &[CollisionKind], episodes: usize) -> CollisionBreakdown {
    let nf = episodes.max(1) as f64;
    let rate = |k: CollisionKind| collisions.iter().filter(|&&c| c == k).count() as f64 / nf;
    CollisionBreakdown {
        wall: rate(CollisionKind::Wall),
        disc: rate(CollisionKind::Disc),
        trap: rate(CollisionKind::Trap),
        dynamic: rate(CollisionKind::Dynamic),
        dynamic_run_down: rate(CollisionKind::DynamicRunDown),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeouts_are_told_apart_by_how_they_end() {
        // Drives 1 m, then stands still for 10 s: parked.
        let mut path: Vec<[f32; 2]> = (0..=100).map(|k| [0.01 * k as f32, 0.0]).collect();
        path.extend(std::iter::repeat_n([1.0, 0.0], 100));
        assert_eq!(classify_timeout(&path), TimeoutKind::Parked);
        // One last 2 cm step breaks "parked".
        path.push([1.02, 0.0]);
        assert_ne!(classify_timeout(&path), TimeoutKind::Parked);
        // Circling a 0.1 m radius for 30 s: confined.
        let orbit: Vec<[f32; 2]> =
            (0..=400).map(|k| [0.1 * (k as f32 * 0.3).cos(), 0.1 * (k as f32 * 0.3).sin()]).collect();
        assert_eq!(classify_timeout(&orbit), TimeoutKind::Confined);
        // A 1 m back-and-forth: wandering.
        let roam: Vec<[f32; 2]> = (0..=400).map(|k| [(k as f32 * 0.05).sin(), 0.0]).collect();
        assert_eq!(classify_timeout(&roam), TimeoutKind::Wandering);

        let b = timeout_breakdown(
            &[(TimeoutKind::Parked, 0.3), (TimeoutKind::Parked, 0.1), (TimeoutKind::Confined, 0.5)],
            10,
        );
        assert_eq!((b.parked, b.confined, b.wandering), (0.2, 0.1, 0.0));
        assert!((b.parked_goal_distance_median.unwrap() - 0.2).abs() < 1e-6);
        assert_eq!(timeout_breakdown(&[], 10).parked_goal_distance_median, None);
    }

    fn rec(outcome: Outcome, l: f32, p: f32, t: f32) -> EpisodeRecord {
        EpisodeRecord {
            env: 0,
            episode: 0,
            outcome,
            steps: (t / 0.1).round() as u32,
            path_length: p,
            start_goal_distance: l,
            time_s: t,
            episode_return: 0.0,
        }
    }

    #[test]
    fn spl_sct_sr_cr_on_hand_made_episodes() {
        let records = [
            // Straight at full speed: L = P = 1 m, T = 2 s = T_opt → 1 and 1.
            rec(Outcome::Success, 1.0, 1.0, 2.0),
            // A detour twice the straight line, at half speed: L/P = 0.5, T_opt/T = 4/16 = 0.25.
            rec(Outcome::Success, 2.0, 4.0, 16.0),
            // A failure counts zero in SPL and SCT.
            rec(Outcome::Collision, 1.5, 0.7, 1.4),
            rec(Outcome::Timeout, 1.2, 9.0, 100.0),
        ];
        let m = compute(&records, 0.5);
        assert_eq!(m.episodes, 4);
        assert!((m.sr - 0.5).abs() < 1e-12);
        assert!((m.cr - 0.25).abs() < 1e-12);
        assert!((m.timeout - 0.25).abs() < 1e-12);
        assert!((m.spl - (1.0 + 0.5) / 4.0).abs() < 1e-9, "spl {}", m.spl);
        assert!((m.sct - (1.0 + 0.25) / 4.0).abs() < 1e-9, "sct {}", m.sct);
        // A path shorter than L (cannot happen physically, but max() guards it) caps at 1.
        let m2 = compute(&[rec(Outcome::Success, 1.0, 0.9, 1.0)], 0.5);
        assert!((m2.spl - 1.0).abs() < 1e-12 && (m2.sct - 1.0).abs() < 1e-12);
    }

    #[test]
    fn wilson_interval_matches_reference_values() {
        // 92 of 100: the textbook Wilson 95% interval is [0.850, 0.959].
        let [lo, hi] = wilson_interval(92, 100);
        assert!((lo - 0.8498).abs() < 1e-3 && (hi - 0.9588).abs() < 1e-3, "{lo} {hi}");
        // 0 of 200 is not a zero-width interval.
        let [lo, hi] = wilson_interval(0, 200);
        assert!(lo.abs() < 1e-12, "{lo}");
        assert!(hi > 0.015 && hi < 0.02, "{hi}");
    }

    #[test]
    fn collisions_are_told_apart_by_what_was_hit() {
        use crate::sim::geometry::{Disc, Rect};
        use crate::sim::world::DynamicDisc;
        let world = World {
            half_size: 1.0,
            discs: vec![Disc { x: 0.5, y: 0.5, r: 0.2 }],
            rects: vec![Rect::new(-0.5, 0.5, 0.2, 0.04, 0.0)],
            dynamic: vec![DynamicDisc { disc: Disc { x: 0.0, y: -0.5, r: 0.1 }, vx: 0.0, vy: 0.5 }],
            start: [0.0; 2],
            goal: [0.0; 2],
        };
        let still = [0.0, 0.0];
        assert_eq!(classify_collision(&world, [0.97, -0.9], still), CollisionKind::Wall);
        assert_eq!(classify_collision(&world, [0.5, 0.27], still), CollisionKind::Disc);
        assert_eq!(classify_collision(&world, [-0.5, 0.45], still), CollisionKind::Trap);
        // Just below the moving disc: driving up into it, standing, or backing away from it as it comes.
        let p = [0.0, -0.63];
        assert_eq!(classify_collision(&world, p, [0.0, 0.3]), CollisionKind::Dynamic);
        assert_eq!(classify_collision(&world, p, still), CollisionKind::DynamicRunDown);
        assert_eq!(classify_collision(&world, p, [0.0, -0.3]), CollisionKind::DynamicRunDown);
        // Sideways past it: not closing.
        assert_eq!(classify_collision(&world, p, [0.4, 0.0]), CollisionKind::DynamicRunDown);

        let b = collision_breakdown(&[CollisionKind::Trap, CollisionKind::DynamicRunDown, CollisionKind::Trap], 10);
        assert_eq!((b.trap, b.dynamic_run_down, b.dynamic, b.wall, b.disc), (0.2, 0.1, 0.0, 0.0, 0.0));
    }
}
