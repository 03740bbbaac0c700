//! Seed 001's body-angle and sex estimation from a person's LiDAR points: the cloud mapped to a small depth
//! image (§4.1), the CNNs that read it (§4.2), and the sequential Bayes filters (§4.3) that combine the
//! CNNs' per-scan outputs into a track's estimate.
//!
//! Frame: the sensor's (REP-103, x forward, y left, z up), metres, the sensor at the origin; angles in
//! radians.

mod cnn;
mod conv_block;
mod depth_image;
mod filters;

pub use cnn::{
    angle_error_rad, CnnError, Examples, LayerSizes, ModelCard, Seed001Cnn, Seed001Target,
    TrainingEpoch, TrainingOptions, TrainingProgress, DROPOUT, MODEL_CARD_KEY,
};
pub use depth_image::{DepthImage, DepthImageSpec};
pub use filters::{AngleKalman, SexBayesFilter};
