//! Camera profiles: what a camera is (image size, calibration, shutter, depth technology and its noise),
//! read from the TOML files in `assets/sensors/` (or a user's file). Run settings (rate, noise on/off,
//! antialiasing) live in [`crate::camera::CameraSettings`].

use serde::Deserialize;

use crate::camera::intrinsics::{Distortion, Intrinsics};
use crate::profile::{parse_toml, BuiltInProfile, ProfileError};

/// A camera as the hardware is. Angles in degrees, times in milliseconds here (as datasheets give
/// them); [`CameraProfile::intrinsics`] gives the calibrated model.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraProfile {
    /// Key used in scenarios, e.g. `realsense_d415_color`.
    pub name: String,
    /// Maker and model.
    pub model: String,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels (pixel centres at integers, as OpenCV and ROS).
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// Brown–Conrady distortion `[k1, k2, p1, p2, k3]` (ROS `plumb_bob`); default none.
    #[serde(default)]
    pub distortion: [f64; 5],
    /// Half-angle off the optical axis that the calibration holds over, degrees; default: as far as the
    /// distortion keeps growing. Pixels beyond it get no ray (a calibration fitted on a smaller image).
    #[serde(default)]
    pub field_limit_deg: Option<f64>,
    /// Frame rates the camera offers, Hz.
    pub rates_hz: Vec<f64>,
    /// Rolling shutter: time from the first row's exposure to the last row's, ms; 0 = global shutter.
    #[serde(default)]
    pub readout_ms: f64,
    /// Colour noise, 1σ as a fraction of full scale (per channel, per pixel).
    #[serde(default)]
    pub color_noise_sigma: f32,
    /// Closest depth reported, metres (nearer pixels are invalid).
    #[serde(default)]
    pub min_depth_m: f32,
    /// Farthest depth reported, metres.
    #[serde(default = "default_max_depth")]
    pub max_depth_m: f32,
    /// A time-of-flight / LiDAR depth camera's noise (L515-like).
    #[serde(default)]
    pub tof: Option<TofSpec>,
    /// A stereo depth camera's geometry and matching noise (D455-like).
    #[serde(default)]
    pub stereo: Option<StereoSpec>,
}

fn default_max_depth() -> f32 {
    100.0
}

/// Time-of-flight depth noise: `σ(z) = sigma_m + sigma_per_m · z`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TofSpec {
    /// Range-independent part, metres.
    pub sigma_m: f32,
    /// Range-proportional part, metres per metre.
    pub sigma_per_m: f32,
}

/// Stereo matching: the depth imager is the left camera; the right one sits `baseline_m` along +x.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StereoSpec {
    /// Distance between the two imagers, metres.
    pub baseline_m: f32,
    /// 1σ disparity (matching) noise, pixels: depth noise is `σz = z² · σd / (f · B)`.
    pub disparity_sigma_px: f32,
}

/// What kind of depth a camera measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthKind {
    /// A colour camera: depth is exact ground truth.
    Exact,
    /// Time of flight / LiDAR camera.
    Tof(TofSpec),
    /// Stereo pair.
    Stereo(StereoSpec),
}

const BUILT_IN: [(&str, &str); 4] = [
    (
        "seed003_camera",
        include_str!("../../../assets/sensors/seed003_camera.toml"),
    ),
    (
        "realsense_d415_color",
        include_str!("../../../assets/sensors/realsense_d415_color.toml"),
    ),
    (
        "realsense_l515_depth",
        include_str!("../../../assets/sensors/realsense_l515_depth.toml"),
    ),
    (
        "realsense_d455_depth",
        include_str!("../../../assets/sensors/realsense_d455_depth.toml"),
    ),
];

impl BuiltInProfile for CameraProfile {
    const BUILT_IN: &'static [(&'static str, &'static str)] = &BUILT_IN;

    /// Parses and validates a profile; `origin` names it in errors (a file path or `built-in <name>`).
    fn from_toml(text: &str, origin: &str) -> Result<CameraProfile, ProfileError> {
        let p: CameraProfile = parse_toml(text, origin)?;
        let invalid = |message: String| ProfileError::Invalid {
            origin: origin.to_string(),
            message,
        };
        if !(1..=16384).contains(&p.width_px) || !(1..=16384).contains(&p.height_px) {
            return Err(invalid(format!(
                "width_px = {} and height_px = {} must be 1 to 16384",
                p.width_px, p.height_px
            )));
        }
        for (key, v) in [("fx_px", p.fx_px), ("fy_px", p.fy_px)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!(
                    "{key} = {v}: a focal length must be > 0 pixels (about width / (2·tan(HFoV/2)))"
                )));
            }
        }
        for (key, v, size) in [
            ("cx_px", p.cx_px, p.width_px),
            ("cy_px", p.cy_px, p.height_px),
        ] {
            if !(v.is_finite() && (-0.5..=size as f64 - 0.5).contains(&v)) {
                return Err(invalid(format!(
                    "{key} = {v}: the principal point must lie on the image (-0.5 to {})",
                    size as f64 - 0.5
                )));
            }
        }
        if p.distortion
            .iter()
            .any(|d| !d.is_finite() || d.abs() > 100.0)
        {
            return Err(invalid(format!(
                "distortion = {:?} must be finite (|k|, |p| ≤ 100)",
                p.distortion
            )));
        }
        if let Some(limit) = p.field_limit_deg {
            if !(limit > 0.0 && limit < 89.0) {
                return Err(invalid(format!(
                    "field_limit_deg = {limit} must be between 0 and 89°"
                )));
            }
        }
        if p.rates_hz.is_empty() || p.rates_hz.iter().any(|&r| !(r > 0.0 && r <= 1000.0)) {
            return Err(invalid("rates_hz must list rates in (0, 1000] Hz".into()));
        }
        let slowest = p.rates_hz.iter().cloned().fold(f64::INFINITY, f64::min);
        if !(p.readout_ms >= 0.0 && p.readout_ms < 1000.0 / slowest) {
            return Err(invalid(format!(
                "readout_ms = {} must be ≥ 0 and shorter than a frame at {slowest} Hz",
                p.readout_ms
            )));
        }
        if !(0.0..=1.0).contains(&p.color_noise_sigma) {
            return Err(invalid(format!(
                "color_noise_sigma = {} must be in [0, 1] (a fraction of full scale)",
                p.color_noise_sigma
            )));
        }
        if !(p.min_depth_m >= 0.0 && p.max_depth_m > p.min_depth_m) {
            return Err(invalid(format!(
                "need 0 ≤ min_depth_m ({}) < max_depth_m ({})",
                p.min_depth_m, p.max_depth_m
            )));
        }
        if p.tof.is_some() && p.stereo.is_some() {
            return Err(invalid(
                "give at most one of [tof] and [stereo]: a camera measures depth one way".into(),
            ));
        }
        if let Some(t) = p.tof {
            if !(t.sigma_m >= 0.0 && t.sigma_per_m >= 0.0) {
                return Err(invalid("[tof] sigma_m and sigma_per_m must be ≥ 0".into()));
            }
        }
        if let Some(s) = p.stereo {
            if !(s.baseline_m > 0.0 && s.baseline_m < 10.0 && s.disparity_sigma_px >= 0.0) {
                return Err(invalid(
                    "[stereo] needs 0 < baseline_m < 10 and disparity_sigma_px ≥ 0".into(),
                ));
            }
        }
        p.check_distortion(origin)?;
        Ok(p)
    }
}

impl CameraProfile {
    /// The kind of depth this camera measures.
    pub fn depth_kind(&self) -> DepthKind {
        match (self.tof, self.stereo) {
            (Some(t), _) => DepthKind::Tof(t),
            (None, Some(s)) => DepthKind::Stereo(s),
            (None, None) => DepthKind::Exact,
        }
    }

    /// The calibrated camera model (checked when the profile was read).
    pub fn intrinsics(&self) -> Intrinsics {
        let distortion = Distortion::from_array(self.distortion);
        let fold = distortion.fold_radius();
        let limit = self
            .field_limit_deg
            .map_or(f64::INFINITY, |d| d.to_radians().tan());
        Intrinsics {
            width_px: self.width_px,
            height_px: self.height_px,
            fx: self.fx_px,
            fy: self.fy_px,
            cx: self.cx_px,
            cy: self.cy_px,
            distortion,
            // Just inside the fold, where Newton's method still has a unique answer.
            max_radius: limit.min(fold * (1.0 - 1e-6)),
        }
    }

    /// Every border pixel must map to one direction: a distortion that folds over inside the image would
    /// give pixels two directions and project far-off points back into the picture.
    fn check_distortion(&self, origin: &str) -> Result<(), ProfileError> {
        let model = self.intrinsics();
        let fold = model.distortion.fold_radius();
        if let Some(limit) = self.field_limit_deg {
            let limit_r = limit.to_radians().tan();
            if limit_r >= fold {
                return Err(ProfileError::Invalid {
                    origin: origin.to_string(),
                    message: format!(
                        "distortion {:?} folds over {:.1}° off axis, inside field_limit_deg = {limit}: lower field_limit_deg below {:.1} or fix the k's",
                        self.distortion,
                        fold.atan().to_degrees(),
                        fold.atan().to_degrees()
                    ),
                });
            }
            return Ok(());
        }
        let (w, h) = (self.width_px as f64, self.height_px as f64);
        let border = border_pixels(w, h);
        if let Some(bad) = border
            .into_iter()
            .find(|&p| model.ray_direction(p).is_none())
        {
            return Err(ProfileError::Invalid {
                origin: origin.to_string(),
                message: format!(
                    "distortion {:?} is not monotonic inside the image: it folds over {:.1}° off axis, before pixel ({:.0}, {:.0}) is reached. Fix k1..k3, or set field_limit_deg below {:.1} to mark the pixels beyond as outside the calibrated field",
                    self.distortion,
                    fold.atan().to_degrees(),
                    bad.x,
                    bad.y,
                    fold.atan().to_degrees()
                ),
            });
        }
        Ok(())
    }
}

/// Pixel centres along the image border, every few pixels and the corners.
fn border_pixels(w: f64, h: f64) -> Vec<glam::DVec2> {
    let mut out = Vec::new();
    let steps = 64;
    for i in 0..=steps {
        let u = (w - 1.0) * i as f64 / steps as f64;
        let v = (h - 1.0) * i as f64 / steps as f64;
        out.push(glam::DVec2::new(u, 0.0));
        out.push(glam::DVec2::new(u, h - 1.0));
        out.push(glam::DVec2::new(0.0, v));
        out.push(glam::DVec2::new(w - 1.0, v));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_ins_load() {
        for name in CameraProfile::built_in_names() {
            let p = CameraProfile::built_in(name).unwrap();
            assert_eq!(p.name, name);
        }
    }

    const GOOD: &str = r#"
name = "x"
model = "x"
width_px = 640
height_px = 480
fx_px = 500.0
fy_px = 500.0
cx_px = 319.5
cy_px = 239.5
rates_hz = [30.0]
"#;

    #[test]
    fn bad_values_are_named() {
        assert!(CameraProfile::from_toml(GOOD, "t").is_ok());
        let e = CameraProfile::from_toml(&GOOD.replace("fx_px = 500.0", "fx_px = 0.0"), "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.toml") && e.contains("fx_px"), "{e}");
        let e = CameraProfile::from_toml(&format!("{GOOD}\nzoom = 2\n"), "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("zoom"), "{e}");
        // Strong barrel distortion folds over before the image corners.
        let folded = format!("{GOOD}distortion = [0.0, -2.0, 0.0, 0.0, 0.0]\n");
        let e = CameraProfile::from_toml(&folded, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("not monotonic") && e.contains("field_limit_deg"),
            "{e}"
        );
        // Limiting the field to where the model holds makes it usable.
        let limited = format!("{folded}field_limit_deg = 25.0\n");
        assert!(CameraProfile::from_toml(&limited, "f.toml").is_ok());
    }
}
