//! The pinhole camera model with OpenCV / Brown–Conrady distortion (ROS `plumb_bob`).
//!
//! Frames and units: points are in the camera's *optical* frame (metres; x right, y down, z forward).
//! Normalised image coordinates are `(x/z, y/z)`; pixel coordinates follow OpenCV and ROS `CameraInfo`:
//! the centre of pixel column `u`, row `v` is at `(u, v)`, so the image covers `[-0.5, w - 0.5) ×
//! [-0.5, h - 0.5)`. Everything here is computed in `f64`: undistortion by Newton's method needs it to
//! round-trip far below a pixel.

use glam::{DVec2, DVec3, Vec3};

/// Brown–Conrady distortion coefficients in OpenCV order `k1, k2, p1, p2, k3` (radial k, tangential p),
/// applied to normalised coordinates:
/// `x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
/// `y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion {
    /// Radial, r².
    pub k1: f64,
    /// Radial, r⁴.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial, r⁶.
    pub k3: f64,
}

impl Distortion {
    /// From `[k1, k2, p1, p2, k3]` (the ROS `D` vector of `plumb_bob`).
    pub fn from_array(d: [f64; 5]) -> Distortion {
        Distortion {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        }
    }

    /// `[k1, k2, p1, p2, k3]`.
    pub fn to_array(self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    fn radial(&self, r2: f64) -> f64 {
        1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
    }

    /// Distorts a normalised point.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = self.radial(r2);
        DVec2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The distortion and its Jacobian ∂(x_d, y_d)/∂(x, y) as columns.
    fn distort_with_jacobian(&self, p: DVec2) -> (DVec2, DVec2, DVec2) {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = self.radial(r2);
        let d_radial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let dxd_dx = radial + 2.0 * x * x * d_radial + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
        let dxd_dy = 2.0 * x * y * d_radial + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dyd_dx = 2.0 * x * y * d_radial + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dyd_dy = radial + 2.0 * y * y * d_radial + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
        (
            self.distort(p),
            DVec2::new(dxd_dx, dyd_dx),
            DVec2::new(dxd_dy, dyd_dy),
        )
    }

    /// The undistorted normalised point that distorts to `distorted`, found by Newton's method from the
    /// distorted point, with radius at most `max_radius`; `None` if there is none (the point lies beyond
    /// what the lens maps, or the model folds over before reaching it).
    pub fn undistort(&self, distorted: DVec2, max_radius: f64) -> Option<DVec2> {
        let mut p = distorted;
        for _ in 0..50 {
            let (f, jx, jy) = self.distort_with_jacobian(p);
            let residual = f - distorted;
            if residual.length() < 1e-13 {
                break;
            }
            let det = jx.x * jy.y - jy.x * jx.y;
            if det.abs() < 1e-15 {
                return None;
            }
            // Solve J · step = residual (2×2, columns jx, jy).
            let step = DVec2::new(
                (residual.x * jy.y - jy.x * residual.y) / det,
                (jx.x * residual.y - residual.x * jx.y) / det,
            );
            p -= step;
            // A runaway iterate would wander into the fold-over region; keep it bounded.
            if !p.is_finite() || p.length() > 4.0 * max_radius.min(1e3) + 1.0 {
                return None;
            }
        }
        let ok = (self.distort(p) - distorted).length() < 1e-9 && p.length() <= max_radius;
        ok.then_some(p)
    }

    /// The smallest undistorted radius at which the radial part stops growing (d(r·radial(r²))/dr ≤ 0):
    /// beyond it one image point would stand for two directions. Infinity if it never folds (up to r = 100).
    pub fn fold_radius(&self) -> f64 {
        let grows = |r: f64| {
            let r2 = r * r;
            // d/dr [r (1 + k1 r² + k2 r⁴ + k3 r⁶)] = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶
            1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + r2 * 7.0 * self.k3)) > 0.0
        };
        let mut r = 0.0;
        let step = 1e-3;
        while r < 100.0 {
            if !grows(r + step) {
                // Refine the crossing by bisection.
                let (mut lo, mut hi) = (r, r + step);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if grows(mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return lo;
            }
            r += step;
        }
        f64::INFINITY
    }
}

/// A calibrated pinhole camera: focal lengths and principal point in pixels, image size, distortion and
/// the half-angle of the field the calibration holds over.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (OpenCV convention: pixel centres at integers).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Lens distortion.
    pub distortion: Distortion,
    /// Largest undistorted normalised radius `tan(θ)` the model is used for; directions farther off axis
    /// are outside the lens's field (their pixels get no ray, their points do not project).
    pub max_radius: f64,
}

impl Intrinsics {
    /// The ROS `K` matrix, row-major: `[fx 0 cx; 0 fy cy; 0 0 1]`.
    pub fn k_matrix(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// The ROS `P` matrix of a monocular camera, row-major: `[fx 0 cx 0; 0 fy cy 0; 0 0 1 0]`.
    pub fn p_matrix(&self) -> [f64; 12] {
        [
            self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ]
    }

    /// Pixel coordinates of a normalised, distorted point.
    pub fn pixel_of_normalised(&self, distorted: DVec2) -> DVec2 {
        DVec2::new(
            self.fx * distorted.x + self.cx,
            self.fy * distorted.y + self.cy,
        )
    }

    /// Projects a point of the optical frame (metres) to pixel coordinates, or `None` when it is behind
    /// the camera or outside the lens's field. The pixel may lie outside the image; see
    /// [`Intrinsics::contains`].
    pub fn project(&self, p_optical: Vec3) -> Option<DVec2> {
        let p = p_optical.as_dvec3();
        if p.z <= 1e-9 {
            return None;
        }
        let n = DVec2::new(p.x / p.z, p.y / p.z);
        if n.length() > self.max_radius {
            return None;
        }
        Some(self.pixel_of_normalised(self.distortion.distort(n)))
    }

    /// Whether a pixel coordinate lies on the image.
    pub fn contains(&self, pixel: DVec2) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < self.width_px as f64 - 0.5
            && pixel.y < self.height_px as f64 - 0.5
    }

    /// The unit direction (optical frame) of the ray through a pixel coordinate, by undistorting it;
    /// `None` outside the lens's field.
    pub fn ray_direction(&self, pixel: DVec2) -> Option<DVec3> {
        let distorted = DVec2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        let n = self.distortion.undistort(distorted, self.max_radius)?;
        Some(DVec3::new(n.x, n.y, 1.0).normalize())
    }

    /// Horizontal and vertical field of view through the principal point, degrees (ignoring distortion).
    pub fn field_of_view_deg(&self) -> (f64, f64) {
        let w = self.width_px as f64;
        let h = self.height_px as f64;
        let horizontal =
            ((self.cx + 0.5) / self.fx).atan() + ((w - 0.5 - self.cx) / self.fx).atan();
        let vertical = ((self.cy + 0.5) / self.fy).atan() + ((h - 0.5 - self.cy) / self.fy).atan();
        (horizontal.to_degrees(), vertical.to_degrees())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seed003() -> Distortion {
        Distortion::from_array([0.1, -0.3, 0.0, 0.0, 0.0])
    }

    #[test]
    fn undistort_inverts_distort() {
        let d = Distortion::from_array([0.1, -0.3, 0.001, -0.002, 0.05]);
        let r_max = d.fold_radius() * 0.999;
        for i in 0..40 {
            for j in 0..40 {
                let p = DVec2::new(-0.8 + 0.04 * i as f64, -0.6 + 0.03 * j as f64);
                if p.length() > r_max {
                    continue;
                }
                let back = d.undistort(d.distort(p), r_max).unwrap();
                assert!((back - p).length() < 1e-10, "{p} -> {back}");
            }
        }
    }

    #[test]
    fn fold_radius_of_seed003_lens() {
        // 1 + 0.3 r² − 1.5 r⁴ = 0 ⇒ r² = (0.3 + √6.09) / 3.
        let expected = ((0.3 + 6.09f64.sqrt()) / 3.0).sqrt();
        assert!((seed003().fold_radius() - expected).abs() < 1e-6);
        assert_eq!(Distortion::default().fold_radius(), f64::INFINITY);
    }
}
