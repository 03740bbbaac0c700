//! bodyscan-sensors: sensor models — ray patterns, timing, mounts, noise and per-point labels, and
//! cameras with exact 2D ground truth ([`camera`]). Pure functions of time over a
//! [`bodyscan_sim::world::World`]; this crate does no I/O.

pub mod camera;
mod crossing;
pub mod imu;
pub mod imu_sensor;
pub mod lidar_sensor;
pub mod mirror;
pub mod mount;
pub mod observe;
pub mod pan;
pub mod pan_scanner;
pub mod pan_sensor;
pub mod person_sample;
pub mod pose_windows;
pub mod profile;
pub mod range;
pub mod rotating;
pub mod schedule;
pub mod sensor;
pub mod sweep;

pub use camera::{
    CameraError, CameraFrame, CameraProfile, CameraRenderer, CameraSettings, PersonAnnotation,
    PinholeCamera,
};
pub use camera::{CameraSensor, FrameCapture};
pub use imu::{frame_motion, segment_motion, Imu, ImuMount, ImuProfile, ImuSample, GRAVITY_MPS2};
pub use imu_sensor::{ImuCapture, ImuSensor};
pub use lidar_sensor::{LidarSensor, SweepCapture, TrackerUpdate};
pub use mirror::{trace_beam, BeamExit, DevicePart, Mirror};
pub use mount::{Mount, PlatformMotion, SensorTrack};
pub use observe::{observe_people, PersonObservation};
pub use pan::{PanControl, PanLimits, PanTarget, PanTrajectory, PAN_STEP_NANOS};
pub use pan_scanner::{
    PanPoint, PanScan, PanScanCaster, PanScanner, PanScannerProfile, PanScannerSettings,
};
pub use pan_sensor::{PanAim, PanCapture, PanOutput, PanSensor, ScanLineObservation, SwingCapture};
pub use person_sample::{cast_person_sample, PersonSample, SampleView, TargetCast};
pub use pose_windows::{PoseWindows, WindowCut};
pub use profile::{BuiltInProfile, Laser, ProfileError, RotatingLidarProfile};
pub use range::{RangeDraw, RangeMeasurement};
pub use rotating::{LidarSettings, RotatingLidar};
pub use schedule::Scheduler;
pub use sensor::{Capture, CaptureTally, Sensor};
pub use sweep::{
    scan_sweep, LidarCaster, ScanSettings, Sweep, SweepPoint, SweepStats, SweepTimings,
    DEFAULT_MAX_POSE_ERROR_NANOS,
};
