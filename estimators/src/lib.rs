//! bodyscan-estimators: the estimators the source papers ran on their sensors' data, so they can be run on
//! bodyscan's simulated data and scored against its ground truth. They see only what a real system sees
//! (ranges, points, image boxes), never labels; they depend on no other bodyscan crate.

pub mod hip_particle_filter;
pub mod hip_tracker;
pub mod seed000;
pub mod seed001;
pub mod seed002_posture;
pub mod seed003;
pub mod seed004;

pub use hip_particle_filter::{HipParticleFilter, HipParticleFilterSettings};
pub use hip_tracker::{HipTracker, HipTrackerSettings, ScanReturn};
pub use seed001::{AngleKalman, DepthImage, DepthImageSpec, SexBayesFilter};
pub use seed002_posture::{PostureClassifier, PostureFeature, ShapeContextSettings};
pub use seed004::{estimate_height, HeightEstimate};
