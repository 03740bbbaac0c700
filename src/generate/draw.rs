//! What one sample shows, drawn from its own stream: sample `i` depends only on the spec, the seed and
//! `i`, so any sharding of a dataset gives the same samples.
//!
//! Frame of the draw: the sample's world, which moves with the person (see
//! `bodyscan_sensors::person_sample`): floor at z = 0, the sensor `mount_height_m` above the origin facing
//! +x, the person's floor point at `ground_distance_m` along the bearing.

use glam::{Vec2, Vec3};
use rand::Rng;

use bodyscan_sim::geometry::wrap_angle;
use bodyscan_sim::rng::SimRng;

use super::pool::{draw_span, BodyPool, Identity};
use super::spec::{DatasetPlan, SamplePosture};

/// One sample's person and where they stand.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleDraw {
    /// Identity index.
    pub identity: u32,
    /// Posture.
    pub posture: SamplePosture,
    /// Gait phase in [0, 1) when walking.
    pub gait_phase: Option<f32>,
    /// Walking speed, m/s (0 otherwise).
    pub speed_mps: f32,
}

/// Where everything stands in one attempt at a sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement {
    /// Horizontal distance from the sensor to the person's floor point, m.
    pub ground_distance_m: f32,
    /// Bearing of the floor point from the sensor, radians counter-clockwise from +x.
    pub bearing_rad: f32,
    /// Facing relative to the line of sight to the sensor, radians; 0 = facing the sensor.
    pub body_angle_rad: f32,
    /// Index into the plan's LiDARs.
    pub lidar: usize,
    /// Sensor height above the floor, m.
    pub mount_height_m: f32,
    /// Platform velocity in the sensor's frame (horizontal), m/s.
    pub platform_velocity: Vec2,
    /// What stands in front of the person.
    pub occluders: Vec<Occluder>,
    /// A wall behind the person.
    pub wall: Option<Wall>,
}

impl Placement {
    /// The person's floor point, sample world frame.
    pub fn position(&self) -> Vec3 {
        let (s, c) = self.bearing_rad.sin_cos();
        Vec3::new(c, s, 0.0) * self.ground_distance_m
    }

    /// The person's heading: the body angle from the direction back to the sensor.
    pub fn yaw_rad(&self) -> f32 {
        wrap_angle(self.body_angle_rad + self.bearing_rad + std::f32::consts::PI)
    }
}

/// Something standing between the sensor and the person.
#[derive(Clone, Debug, PartialEq)]
pub enum Occluder {
    /// Another person of the same split, standing or mid-stride.
    Person {
        /// Identity index.
        identity: u32,
        /// Floor point, m.
        position: Vec2,
        /// Heading, radians.
        yaw_rad: f32,
        /// Gait phase and speed if walking.
        walking: Option<(f32, f32)>,
    },
    /// A box on the floor.
    Box {
        /// Floor point under its centre, m.
        position: Vec2,
        /// Heading, radians.
        yaw_rad: f32,
        /// Edge lengths x, y, z, m.
        size: Vec3,
        /// Diffuse reflectance.
        reflectance: f32,
    },
}

/// A wall across the line of sight behind the person.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    /// Gap between the person's floor point and the wall's face, m.
    pub gap_m: f32,
    /// Diffuse reflectance.
    pub reflectance: f32,
}

/// Draws sample `i`'s identity and posture from `rng` (the sample's stream); its placement follows
/// ([`draw_placement`], drawn again from the same stream while the person gets too few points).
pub fn draw_sample(plan: &DatasetPlan, identities: &[Identity], rng: &mut SimRng) -> SampleDraw {
    let identity = rng.random_range(0..identities.len()) as u32;
    let u: f32 = rng.random();
    let posture = plan
        .postures
        .iter()
        .find(|(_, cumulative)| u < *cumulative)
        .or(plan.postures.last())
        .map_or(SamplePosture::Walking, |(p, _)| *p);
    let (gait_phase, speed_mps) = match posture {
        SamplePosture::Walking => (
            Some(rng.random::<f32>()),
            draw_span(plan.spec.walking_speed_mps, rng),
        ),
        SamplePosture::Held(_) => (None, 0.0),
    };
    SampleDraw {
        identity,
        posture,
        gait_phase,
        speed_mps,
    }
}

/// Closest an occluder's floor point may come to the sensor or to the person, m: a person or box there
/// would stand in the sensor or in the person.
const OCCLUDER_CLEARANCE_M: f32 = 0.6;

/// Draws a placement for a sample of `identity`'s split from `rng`.
pub fn draw_placement(
    plan: &DatasetPlan,
    identities: &[Identity],
    pool_splits: &BodyPool,
    identity: u32,
    rng: &mut SimRng,
) -> Placement {
    let s = &plan.spec;
    let ground_distance_m = draw_span(s.placement.distance_m, rng);
    let bearing_rad = wrap_angle(draw_span(s.placement.bearing_deg, rng).to_radians());
    let body_angle_rad = wrap_angle(draw_span(s.placement.body_angle_deg, rng).to_radians());
    let lidar = rng.random_range(0..plan.lidars.len());
    let mount_height_m = draw_span(s.sensor.mount_height_m, rng);
    let speed = draw_span(s.sensor.platform_speed_mps, rng);
    let heading: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
    let platform_velocity = Vec2::from_angle(heading) * speed;

    let target = Vec2::from_angle(bearing_rad) * ground_distance_m;
    let across = target.perp().normalize_or_zero();
    let mut occluders = Vec::new();
    if rng.random::<f32>() < s.occluders.probability {
        let count = rng.random_range(1..=s.occluders.max_count);
        let same_split = &pool_splits.by_split[identities[identity as usize].split as usize];
        for _ in 0..count {
            let along = draw_span(s.occluders.along_fraction, rng);
            let sideways = draw_span(s.occluders.sideways_m, rng);
            let yaw_rad = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            let position = target * along + across * sideways;
            let is_person = rng.random::<f32>() < s.occluders.person_share;
            // Every draw is made whether or not the occluder is kept, so the stream stays in step.
            let other = same_split[rng.random_range(0..same_split.len())];
            let walking = rng.random::<f32>() < 0.5;
            let phase: f32 = rng.random();
            let walk_speed = draw_span(s.walking_speed_mps, rng);
            let width = draw_span(s.occluders.box_width_m, rng);
            let depth = draw_span(s.occluders.box_width_m, rng);
            let height = draw_span(s.occluders.box_height_m, rng);
            let reflectance = draw_span(s.occluders.box_reflectance, rng);
            let clear = position.length() >= OCCLUDER_CLEARANCE_M
                && position.distance(target) >= OCCLUDER_CLEARANCE_M;
            if !clear || (is_person && other == identity) {
                continue;
            }
            occluders.push(if is_person {
                Occluder::Person {
                    identity: other,
                    position,
                    yaw_rad,
                    walking: walking.then_some((phase, walk_speed)),
                }
            } else {
                Occluder::Box {
                    position,
                    yaw_rad,
                    size: Vec3::new(width, depth, height),
                    reflectance,
                }
            });
        }
    }
    let wall_here = rng.random::<f32>() < s.background.wall_probability;
    let gap_m = draw_span(s.background.wall_gap_m, rng);
    let reflectance = draw_span(s.background.wall_reflectance, rng);
    Placement {
        ground_distance_m,
        bearing_rad,
        body_angle_rad,
        lidar,
        mount_height_m,
        platform_velocity,
        occluders,
        wall: wall_here.then_some(Wall { gap_m, reflectance }),
    }
}
