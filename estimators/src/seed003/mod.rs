//! Seed 003's caregiver distance from a monocular camera on a powered wheelchair (§3, §5, §6): the
//! on-ground foot's box turned into a distance by d = h·tan β (Eq. 1–3), the linear calibration that
//! corrects the curve's gain and offset (§5.2), and the metrological figures the paper characterises
//! its instrument with (Eq. 14–17: the uniform-distribution uncertainty, RMSE, largest error and the
//! instrument class). A seeded model of the detector's box scatter (`detector`) stands in for YOLOv5's
//! shot-to-shot jitter, which a simulated static scene does not have.
//!
//! Frames and units: pixels in OpenCV's convention (pixel `u` spans `[u − 0.5, u + 0.5)`), the optical
//! frame x right, y down, z forward; distances in metres on the floor, angles in radians.

mod calibration;
mod detector;
mod distance;

pub use calibration::{
    characterise, instrument_class, Characterisation, LinearCalibration, PointFigures, Shot,
    CALIBRATION_POINTS_M, REFERENCE_UNCERTAINTY_M,
};
pub use detector::{DetectorNoise, FootKey, DEFAULT_EDGE_SIGMA_PX};
pub use distance::{foot_distance, CameraMount, FootBox, FootDistance, PinholeIntrinsics};
