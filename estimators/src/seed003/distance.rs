//! Seed 003's Eq. 1–3: the distance to a foot resting on the floor from the row (and column) of its box
//! in a calibrated camera at a known height and tilt.
//!
//! The paper writes β = atan((R − R_c)/f) and d = h·tan β, with β "the camera mounting angle with
//! respect to the ground": β is the angle between the vertical through the camera and its line of sight
//! to the foot, so the tilt enters it. For a camera whose optical axis points `tilt` below the horizontal
//! (no roll), a pixel on the principal column `R − R_c` rows below the principal point looks
//!
//! β = (π/2 − tilt) − atan((R − R_c) / f_y)
//!
//! from the vertical (rows grow downwards, so a lower row looks nearer). Off that column the line of
//! sight also leans sideways by Eq. 1's φ; taking β as the angle of the whole line of sight from the
//! vertical keeps d = h·tan β the horizontal distance to where it meets the floor, which on the
//! principal column is the paper's formula exactly.
//!
//! Which row: the paper takes the row R of the box's centre of gravity, and so does [`FootBox::contact_pixel`]
//! (the box's centre). The foot's visible pixels span the floor contact at the box's bottom edge and the
//! top of the foot at its top edge; the centre row's line of sight meets the floor beyond the contact by
//! about the foot's height seen at that angle, a bias that grows with the distance like d · h / (h − z)
//! for a point z above the floor: a gain error, which is what the paper's linear calibration (§5.2)
//! removes. The bottom row would give the nearest contact (the heel of a caregiver walking ahead), an
//! offset of half a foot instead; the paper's row is kept so its calibration sees the error it corrected.
//!
//! Pixels follow OpenCV's convention (pixel `u` spans `[u − 0.5, u + 0.5)`); boxes are given as the
//! labels and COCO give them, `[x, y, w, h]` from the image's top-left corner.

use glam::DVec2;

/// A calibrated pinhole camera with plumb-bob (Brown–Conrady) distortion, as a `CameraCalibration` /
/// ROS `CameraInfo` gives it: focal lengths and principal point in pixels (OpenCV's convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeIntrinsics {
    /// Focal length along the columns, pixels.
    pub fx_px: f64,
    /// Focal length along the rows, pixels (the paper's f in Eq. 2).
    pub fy_px: f64,
    /// Principal point's column, pixels (the paper's C_c).
    pub cx_px: f64,
    /// Principal point's row, pixels (the paper's R_c).
    pub cy_px: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
}

impl PinholeIntrinsics {
    /// From a row-major 3 × 3 `K` and a plumb-bob `D` (missing terms are 0); `None` if `K` is not a
    /// camera matrix (9 values, positive focal lengths) or `D` has more than 5 terms.
    pub fn from_k_d(k: &[f64], d: &[f64]) -> Option<PinholeIntrinsics> {
        if k.len() != 9 || d.len() > 5 || !(k[0] > 0.0 && k[4] > 0.0) {
            return None;
        }
        let mut distortion = [0.0; 5];
        distortion[..d.len()].copy_from_slice(d);
        let intrinsics = PinholeIntrinsics {
            fx_px: k[0],
            fy_px: k[4],
            cx_px: k[2],
            cy_px: k[5],
            distortion,
        };
        (k.iter().chain(d).all(|v| v.is_finite())).then_some(intrinsics)
    }

    /// The distorted normalised point of an undistorted one (OpenCV's plumb-bob model).
    fn distort(&self, p: DVec2) -> DVec2 {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = p.length_squared();
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        DVec2::new(
            p.x * radial + 2.0 * p1 * p.x * p.y + p2 * (r2 + 2.0 * p.x * p.x),
            p.y * radial + p1 * (r2 + 2.0 * p.y * p.y) + 2.0 * p2 * p.x * p.y,
        )
    }

    /// The undistorted normalised coordinates `(x/z, y/z)` of the line of sight through `pixel`, found
    /// as OpenCV's `undistortPoints` does (fixed-point iteration); `None` where it does not converge
    /// (far outside the calibrated field).
    pub fn normalised(&self, pixel: DVec2) -> Option<DVec2> {
        let distorted = DVec2::new(
            (pixel.x - self.cx_px) / self.fx_px,
            (pixel.y - self.cy_px) / self.fy_px,
        );
        if self.distortion == [0.0; 5] {
            return distorted.is_finite().then_some(distorted);
        }
        let [k1, k2, p1, p2, k3] = self.distortion;
        let mut p = distorted;
        for _ in 0..100 {
            let r2 = p.length_squared();
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let tangential = DVec2::new(
                2.0 * p1 * p.x * p.y + p2 * (r2 + 2.0 * p.x * p.x),
                p1 * (r2 + 2.0 * p.y * p.y) + 2.0 * p2 * p.x * p.y,
            );
            if radial <= 0.0 {
                return None;
            }
            p = (distorted - tangential) / radial;
        }
        // A thousandth of a pixel, in normalised units.
        let converged = (self.distort(p) - distorted).length() * self.fx_px.min(self.fy_px) < 1e-3;
        (converged && p.is_finite()).then_some(p)
    }
}

/// Where the camera is: its optical centre's height above the floor and how far its optical axis
/// points below the horizontal (no roll; the heading does not matter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMount {
    /// The paper's h, metres.
    pub height_m: f64,
    /// Optical axis below the horizontal, radians (seed 003's camera: 30°).
    pub tilt_rad: f64,
}

/// A foot's box in the image, `[x, y, w, h]` in pixels from the image's top-left corner (the labels',
/// COCO's and a detector's output), continuous so a detector's sub-pixel box fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootBox {
    /// Left edge, pixels.
    pub x_px: f64,
    /// Top edge, pixels.
    pub y_px: f64,
    /// Width, pixels.
    pub width_px: f64,
    /// Height, pixels.
    pub height_px: f64,
}

impl FootBox {
    /// From `[x, y, w, h]`.
    pub fn from_xywh([x, y, w, h]: [f32; 4]) -> FootBox {
        FootBox {
            x_px: f64::from(x),
            y_px: f64::from(y),
            width_px: f64::from(w),
            height_px: f64::from(h),
        }
    }

    /// The pixel whose line of sight the distance is measured along: the box's centre (the paper's
    /// centre of gravity, column C and row R), in OpenCV's convention.
    pub fn contact_pixel(&self) -> DVec2 {
        DVec2::new(
            self.x_px + 0.5 * self.width_px - 0.5,
            self.y_px + 0.5 * self.height_px - 0.5,
        )
    }
}

/// One foot's distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootDistance {
    /// The pixel measured along (column C, row R), OpenCV's convention.
    pub pixel: DVec2,
    /// Angle of the line of sight from the vertical, radians (the paper's β).
    pub beta_rad: f64,
    /// d = h·tan β: horizontal distance from the optical centre to where the line of sight meets the
    /// floor, metres.
    pub distance_m: f64,
    /// Its component along the camera's heading (the paper's d on the principal column), metres.
    pub forward_m: f64,
    /// Its component to the camera's right (Eq. 1's φ at work), metres.
    pub lateral_m: f64,
}

/// The distance to the foot in `foot` (a foot resting on the floor), seen by a camera with `intrinsics`
/// mounted as `mount`. `None` when the line of sight does not go down to the floor or the pixel lies
/// outside the calibrated field.
pub fn foot_distance(
    foot: &FootBox,
    intrinsics: &PinholeIntrinsics,
    mount: &CameraMount,
) -> Option<FootDistance> {
    let pixel = foot.contact_pixel();
    let n = intrinsics.normalised(pixel)?;
    // The line of sight (n.x, n.y, 1) of the optical frame in a level frame: forward, right, down.
    let (sin_t, cos_t) = mount.tilt_rad.sin_cos();
    let forward = cos_t - n.y * sin_t;
    let down = sin_t + n.y * cos_t;
    let right = n.x;
    if down <= 1e-9 {
        return None;
    }
    let horizontal = forward.hypot(right);
    let beta_rad = horizontal.atan2(down);
    Some(FootDistance {
        pixel,
        beta_rad,
        distance_m: mount.height_m * beta_rad.tan(),
        forward_m: mount.height_m * forward / down,
        lateral_m: mount.height_m * right / down,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEED003: PinholeIntrinsics = PinholeIntrinsics {
        fx_px: 860.3,
        fy_px: 792.2,
        cx_px: 369.5,
        cy_px: 239.4,
        distortion: [0.0; 5],
    };

    /// A box of height 2·half centred on `(u, v)` (OpenCV's convention).
    fn box_at(u: f64, v: f64, half: f64) -> FootBox {
        FootBox {
            x_px: u + 0.5 - half,
            y_px: v + 0.5 - half,
            width_px: 2.0 * half,
            height_px: 2.0 * half,
        }
    }

    #[test]
    fn a_row_at_a_known_beta_gives_h_tan_beta() {
        let mount = CameraMount {
            height_m: 0.6,
            tilt_rad: 30f64.to_radians(),
        };
        for beta_deg in [45.0f64, 52.4, 60.0, 66.8, 72.0] {
            // The row whose line of sight is β from the vertical: atan((R − R_c)/f) = (90° − tilt) − β.
            let below_axis = (90.0 - 30.0 - beta_deg).to_radians();
            let row = SEED003.cy_px + SEED003.fy_px * below_axis.tan();
            let d = foot_distance(&box_at(SEED003.cx_px, row, 20.0), &SEED003, &mount).unwrap();
            let want = 0.6 * beta_deg.to_radians().tan();
            assert!((d.beta_rad.to_degrees() - beta_deg).abs() < 1e-9, "{d:?}");
            assert!(
                (d.distance_m - want).abs() < 1e-12,
                "{} vs {want}",
                d.distance_m
            );
            assert!((d.forward_m - want).abs() < 1e-12 && d.lateral_m.abs() < 1e-12);
        }
        // On the principal row the line of sight is the optical axis: h·tan(90° − tilt).
        let d =
            foot_distance(&box_at(SEED003.cx_px, SEED003.cy_px, 5.0), &SEED003, &mount).unwrap();
        assert!((d.distance_m - 0.6 * 60f64.to_radians().tan()).abs() < 1e-12);
        // Above the horizon the line of sight never meets the floor.
        let sky = SEED003.cy_px - SEED003.fy_px * 31f64.to_radians().tan();
        assert!(foot_distance(&box_at(SEED003.cx_px, sky, 5.0), &SEED003, &mount).is_none());
    }

    #[test]
    fn off_the_principal_column_the_distance_is_to_the_floor_point() {
        // A floor point 1.1 m ahead and 0.3 m to the right of a camera 0.6 m up, tilted 30°.
        let (h, t) = (0.6f64, 30f64.to_radians());
        let (ahead, right) = (1.1f64, 0.3f64);
        // Its optical-frame coordinates: x right, y down, z along the axis.
        let z = ahead * t.cos() + h * t.sin();
        let y = -ahead * t.sin() + h * t.cos();
        let pixel = DVec2::new(
            SEED003.cx_px + SEED003.fx_px * right / z,
            SEED003.cy_px + SEED003.fy_px * y / z,
        );
        let mount = CameraMount {
            height_m: h,
            tilt_rad: t,
        };
        let d = foot_distance(&box_at(pixel.x, pixel.y, 10.0), &SEED003, &mount).unwrap();
        assert!((d.forward_m - ahead).abs() < 1e-12 && (d.lateral_m - right).abs() < 1e-12);
        assert!((d.distance_m - ahead.hypot(right)).abs() < 1e-12, "{d:?}");
    }

    #[test]
    fn distortion_is_undone_before_the_angle() {
        let distorted = PinholeIntrinsics {
            distortion: [0.1, -0.3, 0.001, -0.002, 0.0],
            ..SEED003
        };
        let undistorted = DVec2::new(-0.2, 0.15);
        let pixel = DVec2::new(
            distorted.cx_px + distorted.fx_px * distorted.distort(undistorted).x,
            distorted.cy_px + distorted.fy_px * distorted.distort(undistorted).y,
        );
        let n = distorted.normalised(pixel).unwrap();
        assert!((n - undistorted).length() < 1e-9, "{n}");
        assert!(PinholeIntrinsics::from_k_d(&[1.0; 8], &[]).is_none());
        let k = [860.3, 0.0, 369.5, 0.0, 792.2, 239.4, 0.0, 0.0, 1.0];
        assert_eq!(PinholeIntrinsics::from_k_d(&k, &[]), Some(SEED003));
    }
}
