//! What a depth camera reports for a surface at true depth z: exact for a colour camera's ground truth,
//! range-proportional noise for a time-of-flight / LiDAR camera, and for a stereo pair the
//! `σz = z² · σd / (f · B)` of disparity noise plus the pixels the second imager cannot see (occlusion
//! edges), which stereo matching leaves invalid.

use glam::{Affine3A, Vec3};

use bodyscan_sim::geometry::Ray;
use bodyscan_sim::world::CastScene;

use crate::camera::intrinsics::Intrinsics;
use crate::camera::profile::{CameraProfile, DepthKind, StereoSpec, TofSpec};

/// Stereo depth noise: `σz = z² · σd / (f · B)`, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StereoNoise {
    /// Focal length, pixels.
    pub focal_px: f32,
    /// Baseline, metres.
    pub baseline_m: f32,
    /// Disparity noise, pixels.
    pub disparity_sigma_px: f32,
}

impl StereoNoise {
    /// 1σ depth noise at depth `z_m`, metres.
    pub fn sigma_m(&self, z_m: f32) -> f32 {
        z_m * z_m * self.disparity_sigma_px / (self.focal_px * self.baseline_m)
    }
}

/// Time-of-flight depth noise: `σ = a + b · z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TofNoise {
    /// The profile's figures.
    pub spec: TofSpec,
}

impl TofNoise {
    /// 1σ depth noise at depth `z_m`, metres.
    pub fn sigma_m(&self, z_m: f32) -> f32 {
        self.spec.sigma_m + self.spec.sigma_per_m * z_m
    }
}

/// How a camera turns a true depth into a reported one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthModel {
    /// Exact depth (colour camera ground truth), within the profile's depth limits.
    Exact {
        /// Closest depth, metres.
        min_m: f32,
        /// Farthest depth, metres.
        max_m: f32,
    },
    /// Time of flight / LiDAR camera.
    Tof {
        /// Noise.
        noise: TofNoise,
        /// Closest depth, metres.
        min_m: f32,
        /// Farthest depth, metres.
        max_m: f32,
    },
    /// Stereo camera: left imager is the reference; the right one sits `baseline_m` along optical +x.
    Stereo {
        /// Noise.
        noise: StereoNoise,
        /// Closest depth, metres.
        min_m: f32,
        /// Farthest depth, metres.
        max_m: f32,
    },
}

impl DepthModel {
    /// The model a profile describes.
    pub fn of(profile: &CameraProfile, intrinsics: &Intrinsics) -> DepthModel {
        let (min_m, max_m) = (profile.min_depth_m, profile.max_depth_m);
        match profile.depth_kind() {
            DepthKind::Exact => DepthModel::Exact { min_m, max_m },
            DepthKind::Tof(spec) => DepthModel::Tof {
                noise: TofNoise { spec },
                min_m,
                max_m,
            },
            DepthKind::Stereo(StereoSpec {
                baseline_m,
                disparity_sigma_px,
            }) => DepthModel::Stereo {
                noise: StereoNoise {
                    focal_px: intrinsics.fx as f32,
                    baseline_m,
                    disparity_sigma_px,
                },
                min_m,
                max_m,
            },
        }
    }

    /// The reported depth (metres, NaN = invalid) of a surface at true depth `z_m`, hit at `point`
    /// (world frame), given one standard-normal draw `normal` (None: no noise). `scene` answers the
    /// stereo pair's second line of sight.
    pub fn measure(
        &self,
        z_m: f32,
        point: Vec3,
        scene: &CastScene,
        world_from_optical: &Affine3A,
        normal: Option<f32>,
    ) -> f32 {
        let n = normal.unwrap_or(0.0);
        let (z, min_m, max_m) = match self {
            DepthModel::Exact { min_m, max_m } => (z_m, *min_m, *max_m),
            DepthModel::Tof {
                noise,
                min_m,
                max_m,
            } => (z_m + n * noise.sigma_m(z_m), *min_m, *max_m),
            DepthModel::Stereo {
                noise,
                min_m,
                max_m,
            } => {
                let right = world_from_optical.transform_point3(Vec3::X * noise.baseline_m);
                if !seen_from(scene, right, point) {
                    return f32::NAN;
                }
                (z_m + n * noise.sigma_m(z_m), *min_m, *max_m)
            }
        };
        if (min_m..=max_m).contains(&z_m) {
            z
        } else {
            f32::NAN
        }
    }
}

/// Whether `point` (on a surface) is in the line of sight from `eye`: nothing closer than a millimetre
/// short of it.
pub fn seen_from(scene: &CastScene, eye: Vec3, point: Vec3) -> bool {
    let to = point - eye;
    let distance = to.length();
    if distance < 1e-6 {
        return true;
    }
    let ray = Ray::new(eye, to / distance, distance - 1e-3 - 1e-4 * distance);
    scene.cast(&ray).is_none()
}
