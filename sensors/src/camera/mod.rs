//! Pinhole and depth cameras: a calibrated lens model, frames rendered by casting every pixel's ray, the
//! noise of time-of-flight and stereo depth, and exact 2D ground truth (keypoints, boxes, foot classes).
//!
//! Frames: a camera's *body* frame rides on its mount like any sensor (x forward, y left, z up); its
//! *optical* frame (x right, y down, z forward; [`body_from_optical`]) is the one images, depth and
//! calibration refer to. Depth is the distance along the optical axis (z), metres.

mod annotate;
mod depth;
mod intrinsics;
mod profile;
mod render;
mod sensor;

pub use annotate::{
    FootAnnotation, Keypoint2d, PersonAnnotation, PixelBox, Visibility, SELF_OCCLUSION_TOLERANCE_M,
};
pub use depth::{seen_from, DepthModel, StereoNoise, TofNoise};
pub use intrinsics::{Distortion, Intrinsics};
pub use profile::{CameraProfile, DepthKind, StereoSpec, TofSpec};
pub use render::{body_from_optical, CameraFrame, CameraRenderer, CameraSettings, PinholeCamera};
pub use sensor::{CameraSensor, FrameCapture};

/// A camera that cannot run with the settings asked for.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The rate is not one the profile offers.
    #[error("camera {camera}: rate_hz = {rate_hz} is not one of its rates {allowed:?}")]
    Rate {
        /// Profile name.
        camera: String,
        /// The rate asked for.
        rate_hz: f64,
        /// The profile's rates.
        allowed: Vec<f64>,
    },
    /// Supersampling out of range.
    #[error("supersampling = {0}: use 1 (one ray per pixel) to 4 (4 × 4 rays; the ray table of an HD frame grows with n²)")]
    Supersampling(u32),
}
