//! `sensor_msgs/LaserScan` → the observation's beam grid in `base_link`.
//!
//! The policy was trained on a simulated LiDAR centred on the robot: beam `i` at `i·2π/n` CCW from the body
//! +x axis, ranges measured from the body origin and clipped to `R`. A real laser differs in every respect
//! — beam count, start angle, direction of rotation, and it is mounted off-centre and often rotated (yaw π
//! is common). So each valid reading is turned into a 2-D point in `base_link` through the mount transform,
//! then into bearing/range from the `base_link` origin, and binned into the nearest sim beam, keeping the
//! **minimum** per bin (an obstacle seen by any reading in the bin is kept: the conservative choice). A bin
//! that received no reading reads `R` ("nothing within range"), like a sim beam that hit nothing.
//!
//! Reading semantics follow REP-117:
//! - `+inf`, or a finite value above `range_max`: nothing within `range_max` → contributes nothing;
//! - `-inf`: an object too close to measure → treated as an obstacle at `range_min` (conservative);
//! - NaN, or a finite value below `range_min`: invalid → ignored.
//!
//! [`downsample_scan`] writes into a caller-provided slice and does not allocate; the per-reading sines and
//! cosines come from a rotation recurrence, so the cost is one `atan2` and one `sqrt` per reading
//! (see `docs/msg_bridge.md` for measured timings).

use crate::contract::ObservationContract;
use crate::msgs::{LaserScan, Time};
use crate::tf::{TfBuffer, TfError};
use nalgebra::Isometry3;

/// Why a scan could not be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScanError {
    /// The output slice does not have one entry per beam.
    #[error("output buffer has {got} entries but the beam grid has {expected}; size it with ScanConfig::n_beams")]
    OutputLength {
        /// Expected length (`n_beams`).
        expected: usize,
        /// Provided length.
        got: usize,
    },
    /// The scan's angular description is unusable.
    #[error(
        "LaserScan angle_min {angle_min} / angle_increment {angle_increment} are not usable (increment must be \
         finite and non-zero); check the driver's configuration"
    )]
    BadAngles {
        /// `angle_min` of the scan.
        angle_min: f32,
        /// `angle_increment` of the scan.
        angle_increment: f32,
    },
    /// `range_min` / `range_max` are not a valid interval.
    #[error("LaserScan range_min {range_min} / range_max {range_max} are not a valid interval (need 0 <= min < max, finite)")]
    BadRangeLimits {
        /// `range_min` of the scan.
        range_min: f32,
        /// `range_max` of the scan.
        range_max: f32,
    },
    /// The scan has no readings at all.
    #[error("LaserScan has no readings; the driver published an empty scan")]
    Empty,
    /// The bridge configuration itself is invalid.
    #[error("invalid scan configuration: {0}")]
    Config(&'static str),
}

/// Pose of the laser in `base_link`, reduced to what a planar scan needs.
///
/// A reading at angle `θ` and range `r` is the point `(r cos θ, r sin θ, 0)` in the laser frame; its
/// position in the `base_link` plane is `t + M·(r cos θ, r sin θ)` with `M` the top-left 2×2 block of the
/// laser's rotation. Keeping `M` (rather than only a yaw) makes an upside-down laser (roll π, whose
/// readings turn clockwise in `base_link`) come out right with no special case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaserMount {
    /// Laser origin in `base_link`, x (m).
    pub x: f64,
    /// Laser origin in `base_link`, y (m).
    pub y: f64,
    /// Row-major 2×2 projection of the laser's axes onto the `base_link` plane.
    pub m: [[f64; 2]; 2],
}

impl Default for LaserMount {
    /// Laser at the `base_link` origin, axes aligned.
    fn default() -> Self {
        Self::planar(0.0, 0.0, 0.0)
    }
}

impl LaserMount {
    /// Laser at `(x, y)` in `base_link`, rotated `yaw` about +z.
    pub fn planar(x: f64, y: f64, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        Self { x, y, m: [[c, -s], [s, c]] }
    }

    /// From the full 3-D pose of the laser in `base_link` (e.g. a TF lookup `base_link ← laser`). The
    /// height is dropped; a laser tilted out of the horizontal plane is projected onto it.
    pub fn from_isometry(t_base_laser: &Isometry3<f64>) -> Self {
        let r = t_base_laser.rotation.to_rotation_matrix();
        let r = r.matrix();
        let tr = t_base_laser.translation.vector;
        Self { x: tr.x, y: tr.y, m: [[r[(0, 0)], r[(0, 1)]], [r[(1, 0)], r[(1, 1)]]] }
    }

    /// The mount of the laser that produced `scan`: looks up `base_frame ← scan.header.frame_id` in `tf`
    /// (normally a static link, which never goes stale).
    pub fn lookup(
        tf: &TfBuffer,
        base_frame: &str,
        scan: &LaserScan,
        now: Time,
        max_age_s: f64,
    ) -> Result<Self, TfError> {
        Ok(Self::from_isometry(&tf.lookup(base_frame, &scan.header.frame_id, now, max_age_s)?))
    }

    fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.m.iter().flatten().all(|v| v.is_finite())
    }
}

/// How scans are mapped onto the policy's beam grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanConfig {
    /// Number of beams in the grid (`contract.n_beams`).
    pub n_beams: usize,
    /// The model's range `R` (`contract.lidar_range`): empty bins read `R`, everything is clipped to it.
    pub lidar_range: f32,
    /// Metres subtracted from every measured range (floored at 0) — see [`ScanConfig::with_robot_radius`].
    pub footprint_inflation: f32,
}

impl ScanConfig {
    /// The grid of `contract` with no footprint inflation.
    pub fn from_contract(contract: &ObservationContract) -> Self {
        Self { n_beams: contract.n_beams, lidar_range: contract.lidar_range, footprint_inflation: 0.0 }
    }

    /// Inflate by `robot_radius − model_radius` (never negative; `model_radius` is the model's
    /// `contract.agent_radius`, the disc it was trained as): ranges then measure the gap between the obstacle
    /// and a disc of the model's size, so a real robot larger than that keeps the clearance the policy
    /// learned. Measured ranges only are reduced: an empty bin still reads `R`, since shrinking it would
    /// invent an obstacle at `R − inflation`.
    pub fn with_robot_radius(mut self, robot_radius: f32, model_radius: f32) -> Self {
        self.footprint_inflation = (robot_radius - model_radius).max(0.0);
        self
    }

    fn validate(&self) -> Result<(), ScanError> {
        if self.n_beams == 0 {
            return Err(ScanError::Config("n_beams must be at least 1"));
        }
        if !(self.lidar_range.is_finite() && self.lidar_range > 0.0) {
            return Err(ScanError::Config("lidar_range must be finite and positive"));
        }
        if !(self.footprint_inflation.is_finite() && self.footprint_inflation >= 0.0) {
            return Err(ScanError::Config("footprint_inflation must be finite and non-negative"));
        }
        Ok(())
    }
}

/// Convert `scan` into `out` (one range per beam of `cfg`'s grid, beam `i` at `i·2π/n` CCW from
/// `base_link` +x, values in `[0, lidar_range]`), given the laser's pose in `base_link`.
///
/// Returns the number of readings that landed in a bin (valid readings), so callers can detect a blind
/// laser (e.g. all NaN) instead of driving on an all-clear observation.
pub fn downsample_scan(
    scan: &LaserScan,
    mount: &LaserMount,
    cfg: &ScanConfig,
    out: &mut [f32],
) -> Result<usize, ScanError> {
    downsample(scan, mount, cfg, out, None)
}

/// [`downsample_scan`], also writing the exact bearing (rad, CCW from `base_link` +x, in `[−π, π]`) of the
/// reading each bin kept into `bearings` (the bin's own centre for an empty bin). Range and bearing together
/// are the point the laser saw, not moved onto the bin's centre line: what a shape fit needs (the planner's
/// LiDAR tracker fits circles through them).
pub fn downsample_scan_with_bearings(
    scan: &LaserScan,
    mount: &LaserMount,
    cfg: &ScanConfig,
    out: &mut [f32],
    bearings: &mut [f32],
) -> Result<usize, ScanError> {
    if bearings.len() != cfg.n_beams {
        return Err(ScanError::OutputLength { expected: cfg.n_beams, got: bearings.len() });
    }
    downsample(scan, mount, cfg, out, Some(bearings))
}

fn downsample(
    scan: &LaserScan,
    mount: &LaserMount,
    cfg: &ScanConfig,
    out: &mut [f32],
    mut bearings: Option<&mut [f32]>,
) -> Result<usize, ScanError> {
    cfg.validate()?;
    if out.len() != cfg.n_beams {
        return Err(ScanError::OutputLength { expected: cfg.n_beams, got: out.len() });
    }
    if !(scan.angle_min.is_finite() && scan.angle_increment.is_finite() && scan.angle_increment != 0.0) {
        return Err(ScanError::BadAngles { angle_min: scan.angle_min, angle_increment: scan.angle_increment });
    }
    let (rmin, rmax) = (scan.range_min, scan.range_max);
    if !(rmin.is_finite() && rmax.is_finite() && rmin >= 0.0 && rmin < rmax) {
        return Err(ScanError::BadRangeLimits { range_min: rmin, range_max: rmax });
    }
    if scan.ranges.is_empty() {
        return Err(ScanError::Empty);
    }
    if !mount.is_finite() {
        return Err(ScanError::Config("laser mount transform is not finite"));
    }

    let n = cfg.n_beams;
    let r_clip = cfg.lidar_range;
    out.fill(f32::INFINITY);

    let bin_width = std::f64::consts::TAU / n as f64;
    if let Some(b) = bearings.as_deref_mut() {
        for (i, x) in b.iter_mut().enumerate() {
            let a = i as f64 * bin_width;
            *x = (if a > std::f64::consts::PI { a - std::f64::consts::TAU } else { a }) as f32;
        }
    }
    // cos/sin of the reading angle by recurrence: exact at k = 0, error ~k·1e-16 after k steps.
    let (mut s, mut c) = (scan.angle_min as f64).sin_cos();
    let (ds, dc) = (scan.angle_increment as f64).sin_cos();
    let [[m00, m01], [m10, m11]] = mount.m;
    let mut used = 0usize;
    for &r in &scan.ranges {
        let range = if r.is_nan() || r < rmin || r > rmax {
            // NaN, too short (invalid), too long or +inf (nothing within range_max).
            if r == f32::NEG_INFINITY {
                Some(rmin as f64)
            } else {
                None
            }
        } else {
            Some(r as f64)
        };
        if let Some(range) = range {
            let (lx, ly) = (range * c, range * s);
            let px = mount.x + m00 * lx + m01 * ly;
            let py = mount.y + m10 * lx + m11 * ly;
            // Plain sqrt, not hypot: coordinates are metres, far from overflow. The bearing only picks a
            // 2° bin, so f32 atan2 (~1e-7 rad error) is plenty.
            let dist = ((px * px + py * py).sqrt() as f32 - cfg.footprint_inflation).max(0.0);
            // Bearing in [-π, π]. Nearest beam: shift by n so the value is positive, then truncation is
            // floor(x + 0.5); this avoids f64::round and rem_euclid, library calls on baseline x86-64.
            let bearing = (py as f32).atan2(px as f32) as f64;
            let bin = ((bearing / bin_width + n as f64 + 0.5) as usize) % n;
            if dist < out[bin] {
                out[bin] = dist;
                if let Some(b) = bearings.as_deref_mut() {
                    b[bin] = bearing as f32;
                }
            }
            used += 1;
        }
        let nc = c * dc - s * ds;
        s = s * dc + c * ds;
        c = nc;
    }
    for o in out.iter_mut() {
        *o = o.min(r_clip);
    }
    Ok(used)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::Header;

    fn cfg(range: f32) -> ScanConfig {
        ScanConfig { n_beams: 180, lidar_range: range, footprint_inflation: 0.0 }
    }

    fn scan(ranges: Vec<f32>, angle_min: f32, inc: f32) -> LaserScan {
        LaserScan {
            header: Header::new(Time::default(), "laser"),
            angle_min,
            angle_max: angle_min + inc * (ranges.len() as f32 - 1.0),
            angle_increment: inc,
            range_min: 0.1,
            range_max: 10.0,
            ranges,
            ..Default::default()
        }
    }

    #[test]
    fn rep117_special_values() {
        let inc = std::f32::consts::TAU / 4.0;
        // readings at 0, 90, 180, 270 degrees
        let s = scan(vec![f32::INFINITY, f32::NAN, f32::NEG_INFINITY, 0.05], 0.0, inc);
        let mut out = vec![0.0; 180];
        let used = downsample_scan(&s, &LaserMount::default(), &cfg(2.0), &mut out).unwrap();
        assert_eq!(used, 1, "+inf, NaN and below-range_min carry no reading; -inf does");
        assert_eq!(out[0], 2.0); // +inf: nothing within range
        assert_eq!(out[45], 2.0); // NaN: ignored, bin empty
        assert!((out[90] - 0.1).abs() < 1e-6); // -inf: obstacle at range_min
        assert_eq!(out[135], 2.0); // 0.05 < range_min: ignored
                                   // Above range_max counts as nothing.
        let s = scan(vec![10.5, 3.0, 3.0, 3.0], 0.0, inc);
        downsample_scan(&s, &LaserMount::default(), &cfg(5.0), &mut out).unwrap();
        assert_eq!(out[0], 5.0);
        assert_eq!(out[45], 3.0);
    }

    #[test]
    fn bearings_are_the_kept_readings_own() {
        // 1° readings, two per 2° bin: the bin keeps the nearer one, and its bearing is that reading's.
        let mut ranges = vec![3.0; 360];
        ranges[181] = 0.5; // +1°
        let sc = scan(ranges, -std::f32::consts::PI, std::f32::consts::TAU / 360.0);
        let (c, m) = (cfg(2.0), LaserMount::default());
        let (mut out, mut b) = (vec![0.0; 180], vec![0.0; 180]);
        downsample_scan_with_bearings(&sc, &m, &c, &mut out, &mut b).unwrap();
        let i = out.iter().position(|&r| r == 0.5).unwrap();
        assert!((b[i] - 1f32.to_radians()).abs() < 1e-5, "bin {i}: bearing {}", b[i]);
        let mut plain = vec![0.0; 180];
        assert_eq!(downsample_scan(&sc, &m, &c, &mut plain).unwrap(), 360);
        assert_eq!(plain, out, "the bins are downsample_scan's");
        assert!(downsample_scan_with_bearings(&sc, &m, &c, &mut out, &mut [0.0; 3]).is_err());
    }

    #[test]
    fn minimum_wins_within_a_bin_and_clip_to_range() {
        // 0.5° readings: four land in each 2° bin.
        let n = 720;
        let mut r = vec![3.0f32; n];
        r[1] = 0.4; // 0.5°, bin 0
        r[4] = 0.7; // 2°, bin 1
        let s = scan(r, 0.0, std::f32::consts::TAU / n as f32);
        let mut out = vec![0.0; 180];
        downsample_scan(&s, &LaserMount::default(), &cfg(1.0), &mut out).unwrap();
        assert!((out[0] - 0.4).abs() < 1e-6);
        assert!((out[1] - 0.7).abs() < 1e-6);
        assert!(out[2..].iter().all(|&v| v == 1.0), "3 m clipped to R = 1");
    }

    #[test]
    fn offset_mount_measures_from_base_origin() {
        // Laser 0.3 m ahead of base_link, looking backwards (yaw π); a reading straight "ahead" of the laser
        // (θ = 0) at 1 m lands 0.7 m *behind* base_link.
        let s = scan(vec![1.0], 0.0, 0.1);
        let mut out = vec![0.0; 180];
        downsample_scan(&s, &LaserMount::planar(0.3, 0.0, std::f64::consts::PI), &cfg(2.0), &mut out).unwrap();
        assert!((out[90] - 0.7).abs() < 1e-5, "{}", out[90]);
        assert_eq!(out.iter().filter(|&&v| v < 2.0).count(), 1);
    }

    #[test]
    fn inflation_subtracts_radius_difference_from_measured_only() {
        let s = scan(vec![0.5, 0.1, 5.0], 0.0, std::f32::consts::FRAC_PI_2);
        let c = cfg(8.0).with_robot_radius(0.25, 0.05);
        assert!((c.footprint_inflation - 0.2).abs() < 1e-6);
        // The model's own radius, not the paper's: a model trained as a 0.1 m disc needs 0.15 m less.
        assert!((cfg(8.0).with_robot_radius(0.25, 0.1).footprint_inflation - 0.15).abs() < 1e-6);
        let mut out = vec![0.0; 180];
        downsample_scan(&s, &LaserMount::default(), &c, &mut out).unwrap();
        assert!((out[0] - 0.3).abs() < 1e-6);
        assert_eq!(out[45], 0.0); // 0.1 − 0.2 floored at 0
        assert!((out[90] - 4.8).abs() < 1e-5);
        assert_eq!(out[135], 8.0); // empty bin stays R, not R − 0.2
        assert_eq!(cfg(1.0).with_robot_radius(0.01, 0.05).footprint_inflation, 0.0);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let mut out = vec![0.0; 180];
        let m = LaserMount::default();
        let ok = scan(vec![1.0; 10], 0.0, 0.1);
        assert!(matches!(
            downsample_scan(&ok, &m, &cfg(1.0), &mut out[..10]),
            Err(ScanError::OutputLength { expected: 180, got: 10 })
        ));
        for inc in [0.0, f32::NAN, f32::INFINITY] {
            let s = scan(vec![1.0; 10], 0.0, inc);
            assert!(matches!(downsample_scan(&s, &m, &cfg(1.0), &mut out), Err(ScanError::BadAngles { .. })));
        }
        let mut s = ok.clone();
        s.range_max = f32::NAN;
        assert!(matches!(downsample_scan(&s, &m, &cfg(1.0), &mut out), Err(ScanError::BadRangeLimits { .. })));
        let s = scan(vec![], 0.0, 0.1);
        assert_eq!(downsample_scan(&s, &m, &cfg(1.0), &mut out), Err(ScanError::Empty));
        let bad = ScanConfig { n_beams: 0, ..cfg(1.0) };
        assert!(matches!(downsample_scan(&ok, &m, &bad, &mut out[..0]), Err(ScanError::Config(_))));
        let nan_mount = LaserMount::planar(f64::NAN, 0.0, 0.0);
        assert!(matches!(downsample_scan(&ok, &nan_mount, &cfg(1.0), &mut out), Err(ScanError::Config(_))));
    }
}
