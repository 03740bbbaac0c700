//! Seed 001's body-angle and sex estimation from a person's LiDAR points: the cloud mapped to a small depth
//! image (§4.1), the input of the paper's CNNs, and the sequential Bayes filters (§4.3) that combine the
//! CNNs' per-scan outputs into a track's estimate. The CNNs themselves are not here.
//!
//! Frame: the sensor's (REP-103, x forward, y left, z up), metres, the sensor at the origin; angles in
//! radians.

mod depth_image;
mod filters;

pub use depth_image::{DepthImage, DepthImageSpec};
pub use filters::{AngleKalman, SexBayesFilter};
