//! Exact 2-D geometry of the world's shapes: ray casts (for the LiDAR) and surface distances (for the reward
//! and collision checks). Plain `f32` fields rather than a vector type keep the hot loops transparent to the
//! optimiser.

use serde::{Deserialize, Serialize};

/// A disc obstacle (static or dynamic).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Disc {
    /// Centre x (m).
    pub x: f32,
    /// Centre y (m).
    pub y: f32,
    /// Radius (m).
    pub r: f32,
}

impl Disc {
    /// Signed distance from the point to the disc's surface (negative inside).
    #[inline]
    pub fn surface_distance(&self, px: f32, py: f32) -> f32 {
        ((px - self.x).powi(2) + (py - self.y).powi(2)).sqrt() - self.r
    }

    /// Distance along the unit ray `(ox, oy) + t·(ux, uy)` to the disc's surface; `Some(0)` when the origin is
    /// inside, `None` on a miss (a tangent ray counts as a hit at the tangent point).
    #[inline]
    pub fn ray_cast(&self, ox: f32, oy: f32, ux: f32, uy: f32) -> Option<f32> {
        let fx = ox - self.x;
        let fy = oy - self.y;
        let c = fx * fx + fy * fy - self.r * self.r;
        if c <= 0.0 {
            return Some(0.0);
        }
        let b = fx * ux + fy * uy;
        if b > 0.0 {
            return None; // pointing away and outside
        }
        let disc = b * b - c;
        if disc < 0.0 {
            return None;
        }
        Some(-b - disc.sqrt())
    }
}

/// An oriented rectangle (one bar of an H-shaped trap).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    /// Centre x (m).
    pub cx: f32,
    /// Centre y (m).
    pub cy: f32,
    /// Half extent along the rectangle's own x axis (m).
    pub hx: f32,
    /// Half extent along the rectangle's own y axis (m).
    pub hy: f32,
    /// cos of the rectangle's rotation.
    pub cos: f32,
    /// sin of the rectangle's rotation.
    pub sin: f32,
}

impl Rect {
    /// A rectangle centred at `(cx, cy)` with half extents `(hx, hy)`, rotated by `angle` radians.
    pub fn new(cx: f32, cy: f32, hx: f32, hy: f32, angle: f32) -> Self {
        Self { cx, cy, hx, hy, cos: angle.cos(), sin: angle.sin() }
    }

    /// A world point in the rectangle's frame.
    #[inline]
    fn local(&self, px: f32, py: f32) -> (f32, f32) {
        let dx = px - self.cx;
        let dy = py - self.cy;
        (dx * self.cos + dy * self.sin, -dx * self.sin + dy * self.cos)
    }

    /// The four corners in world coordinates, counter-clockwise.
    pub fn corners(&self) -> [(f32, f32); 4] {
        let l = [(-self.hx, -self.hy), (self.hx, -self.hy), (self.hx, self.hy), (-self.hx, self.hy)];
        l.map(|(lx, ly)| (self.cx + lx * self.cos - ly * self.sin, self.cy + lx * self.sin + ly * self.cos))
    }

    /// Radius of the circumscribed circle.
    pub fn bounding_radius(&self) -> f32 {
        (self.hx * self.hx + self.hy * self.hy).sqrt()
    }

    /// Signed distance from the point to the rectangle's surface (negative inside).
    #[inline]
    pub fn surface_distance(&self, px: f32, py: f32) -> f32 {
        let (lx, ly) = self.local(px, py);
        let qx = lx.abs() - self.hx;
        let qy = ly.abs() - self.hy;
        let outside = (qx.max(0.0).powi(2) + qy.max(0.0).powi(2)).sqrt();
        outside + qx.max(qy).min(0.0)
    }

    /// Distance along the unit ray to the rectangle's surface (slab method in the rectangle's frame);
    /// `Some(0)` when the origin is inside, `None` on a miss. A ray grazing an edge counts as a hit.
    #[inline]
    pub fn ray_cast(&self, ox: f32, oy: f32, ux: f32, uy: f32) -> Option<f32> {
        let (lx, ly) = self.local(ox, oy);
        let dx = ux * self.cos + uy * self.sin;
        let dy = -ux * self.sin + uy * self.cos;
        let mut t_near = f32::NEG_INFINITY;
        let mut t_far = f32::INFINITY;
        for (o, d, h) in [(lx, dx, self.hx), (ly, dy, self.hy)] {
            if d.abs() < 1e-12 {
                if o.abs() > h {
                    return None;
                }
            } else {
                let inv = 1.0 / d;
                let mut t1 = (-h - o) * inv;
                let mut t2 = (h - o) * inv;
                if t1 > t2 {
                    std::mem::swap(&mut t1, &mut t2);
                }
                t_near = t_near.max(t1);
                t_far = t_far.min(t2);
                if t_near > t_far {
                    return None;
                }
            }
        }
        if t_far < 0.0 {
            None
        } else {
            Some(t_near.max(0.0))
        }
    }
}

/// Distance along the unit ray from a point inside the square `[-h, h]²` to its boundary.
#[inline]
pub fn boundary_ray_cast(h: f32, ox: f32, oy: f32, ux: f32, uy: f32) -> f32 {
    let tx = if ux > 0.0 {
        (h - ox) / ux
    } else if ux < 0.0 {
        (-h - ox) / ux
    } else {
        f32::INFINITY
    };
    let ty = if uy > 0.0 {
        (h - oy) / uy
    } else if uy < 0.0 {
        (-h - oy) / uy
    } else {
        f32::INFINITY
    };
    tx.min(ty).max(0.0)
}

/// Distance from a point to the square `[-h, h]²`'s walls (negative outside).
#[inline]
pub fn boundary_distance(h: f32, px: f32, py: f32) -> f32 {
    (h - px.abs()).min(h - py.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f32 = 1e-5;

    #[test]
    fn disc_head_on_hit() {
        let d = Disc { x: 1.0, y: 0.0, r: 0.25 };
        assert!((d.ray_cast(0.0, 0.0, 1.0, 0.0).unwrap() - 0.75).abs() < EPS);
        // Pointing away: miss.
        assert_eq!(d.ray_cast(0.0, 0.0, -1.0, 0.0), None);
    }

    #[test]
    fn disc_oblique_hit_hand_computed() {
        // Ray along +x from (0, 0.15) to a disc of radius 0.25 at (1, 0): the chord starts at
        // x = 1 - sqrt(0.25² - 0.15²) = 1 - 0.2 = 0.8.
        let d = Disc { x: 1.0, y: 0.0, r: 0.25 };
        assert!((d.ray_cast(0.0, 0.15, 1.0, 0.0).unwrap() - 0.8).abs() < EPS);
    }

    #[test]
    fn disc_tangent_ray_hits_at_tangent_point() {
        let d = Disc { x: 1.0, y: 0.0, r: 0.25 };
        let t = d.ray_cast(0.0, 0.25, 1.0, 0.0).unwrap();
        assert!((t - 1.0).abs() < 1e-3, "tangent distance {t}");
        assert_eq!(d.ray_cast(0.0, 0.2501, 1.0, 0.0), None);
    }

    #[test]
    fn disc_origin_inside_reads_zero() {
        let d = Disc { x: 0.0, y: 0.0, r: 0.3 };
        assert_eq!(d.ray_cast(0.1, 0.0, 1.0, 0.0), Some(0.0));
    }

    #[test]
    fn disc_surface_distance() {
        let d = Disc { x: 1.0, y: 1.0, r: 0.5 };
        assert!((d.surface_distance(1.0, 0.0) - 0.5).abs() < EPS);
        assert!((d.surface_distance(1.0, 1.0) + 0.5).abs() < EPS);
    }

    #[test]
    fn rect_axis_aligned_hits() {
        // Box centred (1, 0), half extents 0.2 × 0.1.
        let r = Rect::new(1.0, 0.0, 0.2, 0.1, 0.0);
        assert!((r.ray_cast(0.0, 0.0, 1.0, 0.0).unwrap() - 0.8).abs() < EPS);
        assert!((r.ray_cast(0.0, 0.05, 1.0, 0.0).unwrap() - 0.8).abs() < EPS);
        assert_eq!(r.ray_cast(0.0, 0.2, 1.0, 0.0), None);
        assert_eq!(r.ray_cast(0.0, 0.0, -1.0, 0.0), None);
        // Grazing the top edge exactly counts as a hit.
        assert!((r.ray_cast(0.0, 0.1, 1.0, 0.0).unwrap() - 0.8).abs() < EPS);
    }

    #[test]
    fn rect_rotated_45_hand_computed() {
        // A unit-half-extent square rotated 45° at (3, 0): its nearest corner on the x axis is at
        // x = 3 - sqrt(2) * 0.5 for half extent 0.5.
        let r = Rect::new(3.0, 0.0, 0.5, 0.5, std::f32::consts::FRAC_PI_4);
        let t = r.ray_cast(0.0, 0.0, 1.0, 0.0).unwrap();
        assert!((t - (3.0 - 0.5 * std::f32::consts::SQRT_2)).abs() < 1e-4, "{t}");
        // Diagonal ray from the origin at 45° meets the face x' = -0.5 in the box frame.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let r2 = Rect::new(1.0, 1.0, 0.1, 0.3, std::f32::consts::FRAC_PI_4);
        let t2 = r2.ray_cast(0.0, 0.0, s, s).unwrap();
        assert!((t2 - (std::f32::consts::SQRT_2 - 0.1)).abs() < 1e-4, "{t2}");
    }

    #[test]
    fn rect_origin_inside_and_surface_distance() {
        let r = Rect::new(0.0, 0.0, 0.2, 0.1, 0.3);
        assert_eq!(r.ray_cast(0.0, 0.0, 0.0, 1.0), Some(0.0));
        assert!((r.surface_distance(0.0, 0.0) + 0.1).abs() < EPS);
        let a = Rect::new(0.0, 0.0, 0.2, 0.1, 0.0);
        assert!((a.surface_distance(0.5, 0.0) - 0.3).abs() < EPS);
        // Corner region: distance to corner (0.2, 0.1) from (0.5, 0.5).
        let expect = (0.3f32 * 0.3 + 0.4 * 0.4).sqrt();
        assert!((a.surface_distance(0.5, 0.5) - expect).abs() < EPS);
    }

    #[test]
    fn boundary_casts() {
        assert!((boundary_ray_cast(1.0, 0.0, 0.0, 1.0, 0.0) - 1.0).abs() < EPS);
        assert!((boundary_ray_cast(1.0, 0.5, 0.0, -1.0, 0.0) - 1.5).abs() < EPS);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!((boundary_ray_cast(1.0, 0.0, 0.0, s, s) - std::f32::consts::SQRT_2).abs() < 1e-4);
        // Grazing along the wall from a point on it.
        assert!((boundary_ray_cast(1.0, 0.0, 1.0, 1.0, 0.0) - 1.0).abs() < EPS);
        assert!((boundary_distance(1.0, 0.9, 0.0) - 0.1).abs() < EPS);
    }
}
