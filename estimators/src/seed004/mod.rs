//! Seed 004 (LiDAR + IMU human motion tracking): the height of a person from one sweep (§3.2), and the
//! pelvis tracked by the IMUs alone and corrected by the LiDAR (§3.3, §4.4).

pub mod height;
pub mod tracking;

pub use height::{estimate_height, HeightEstimate, FLOOR_BAND_M, FLOOR_RADIUS_M};
pub use tracking::{
    pelvis_fix, GyroOrientation, LegOdometry, LegSegments, LowerBody, PelvisFilter,
    PelvisFilterSettings,
};
