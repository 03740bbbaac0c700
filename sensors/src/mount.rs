//! Where a sensor is: a fixed mount on a platform, and the platform's motion through the world.

use std::sync::Arc;

use glam::{Affine3A, EulerRot, Quat, Vec3};

use bodyscan_sim::crowd::Trajectory;
use bodyscan_sim::geometry::yaw_translation;
use bodyscan_sim::motion::PlanarPath;
use bodyscan_sim::time::SimTime;

/// How the platform (robot, stand, stage) moves.
#[derive(Clone, Debug, PartialEq)]
pub enum PlatformMotion {
    /// Never moves.
    Static {
        /// Pose of the platform frame in the world.
        world_from_platform: Affine3A,
    },
    /// Drives along a floor path, facing the direction of travel.
    Path(PlanarPath),
    /// Moves as a drive simulation recorded it (`bodyscan_sim::drive`): the platform origin's floor
    /// position and heading, interpolated between the physics steps. Shared: every sensor's track holds it.
    Simulated(Arc<Trajectory>),
}

impl PlatformMotion {
    /// Platform pose at `t_nanos`.
    pub fn world_from_platform(&self, t_nanos: SimTime) -> Affine3A {
        match self {
            PlatformMotion::Static {
                world_from_platform,
            } => *world_from_platform,
            PlatformMotion::Path(path) => {
                let s = path.state_at(t_nanos.as_secs_f64());
                yaw_translation(s.yaw_rad, s.position.extend(0.0))
            }
            PlatformMotion::Simulated(trajectory) => {
                let s = trajectory.state_at(t_nanos.as_secs_f64());
                yaw_translation(s.yaw_rad, s.position.extend(0.0))
            }
        }
    }
}

/// A sensor's fixed pose on its platform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    /// `platform_from_sensor`: the sensor frame expressed in the platform frame.
    pub platform_from_sensor: Affine3A,
}

impl Mount {
    /// A mount at `position_m` (platform frame) turned by roll, pitch, yaw in degrees (applied as
    /// yaw about z, then pitch about the new y, then roll about the new x — the ROS `rpy` convention).
    pub fn from_position_rpy_deg(position_m: Vec3, rpy_deg: Vec3) -> Mount {
        let q = Quat::from_euler(
            EulerRot::ZYX,
            rpy_deg.z.to_radians(),
            rpy_deg.y.to_radians(),
            rpy_deg.x.to_radians(),
        );
        Mount {
            platform_from_sensor: Affine3A::from_rotation_translation(q, position_m),
        }
    }
}

/// A sensor's pose through time: platform motion composed with the mount.
#[derive(Clone, Debug)]
pub struct SensorTrack {
    /// The platform's motion.
    pub platform: PlatformMotion,
    /// The sensor's mount on it.
    pub mount: Mount,
}

impl SensorTrack {
    /// The pose never changes (a static platform): rays repeat exactly from sweep to sweep.
    pub fn is_static(&self) -> bool {
        matches!(self.platform, PlatformMotion::Static { .. })
    }

    /// `world_from_sensor` at `t_nanos`.
    pub fn world_from_sensor(&self, t_nanos: SimTime) -> Affine3A {
        self.platform.world_from_platform(t_nanos) * self.mount.platform_from_sensor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    #[test]
    fn mount_on_a_moving_platform() {
        let path = PlanarPath::new(vec![Vec2::ZERO, Vec2::new(0.0, 10.0)], 1.0, false).unwrap();
        let track = SensorTrack {
            platform: PlatformMotion::Path(path),
            mount: Mount::from_position_rpy_deg(Vec3::new(0.2, 0.0, 1.35), Vec3::ZERO),
        };
        // After 2 s the platform is at (0, 2) facing +y; the sensor sits 0.2 m ahead of it.
        let p = track
            .world_from_sensor(SimTime::from_nanos(2_000_000_000))
            .transform_point3(Vec3::ZERO);
        assert!((p - Vec3::new(0.0, 2.2, 1.35)).length() < 1e-5, "{p}");
        // Sensor +x points along world +y.
        let x = track
            .world_from_sensor(SimTime::from_nanos(2_000_000_000))
            .transform_vector3(Vec3::X);
        assert!((x - Vec3::Y).length() < 1e-5);
    }

    #[test]
    fn rpy_pitch_tilts_forward_axis_down() {
        let m = Mount::from_position_rpy_deg(Vec3::ZERO, Vec3::new(0.0, 30.0, 0.0));
        let x = m.platform_from_sensor.transform_vector3(Vec3::X);
        // Positive pitch about +y turns +x towards −z.
        assert!((x.z + 0.5).abs() < 1e-5, "{x}");
    }
}
