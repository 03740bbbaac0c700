//! bodyscan-sensors: sensor models — ray patterns, timing, mounts, noise and per-point labels. Pure
//! functions of time over a [`bodyscan_sim::world::World`]; this crate does no I/O.

pub mod mount;
pub mod profile;
pub mod rotating;

pub use mount::{Mount, PlatformMotion, SensorTrack};
pub use profile::{Laser, ProfileError, RotatingLidarProfile};
pub use rotating::{LidarSettings, RotatingLidar};
