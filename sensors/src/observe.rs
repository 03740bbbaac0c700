//! Ground truth about each person for one sweep: where they are relative to the sensor, which way they face,
//! how many points they got. Taken at the instant the head sweeps past them, so a label and its points agree
//! even for a person walking fast.

use glam::Vec3;

use bodyscan_human::PostureKind;
use bodyscan_human::{foot_contact, joint_angles_deg, segment_yaw_rad, Joint};
use bodyscan_sim::geometry::wrap_angle;
use bodyscan_sim::time::SimTime;
use bodyscan_sim::world::{PersonId, PersonState, Posture, World};

use crate::crossing::crossing_time;
use crate::mount::SensorTrack;
use crate::rotating::RotatingLidar;
use crate::sweep::Sweep;

/// One person as seen by one sweep.
#[derive(Clone, Debug)]
pub struct PersonObservation {
    /// Index into `World::people`.
    pub person: usize,
    /// Instance id of the person's points.
    pub id: PersonId,
    /// When the head points at the person during the sweep, ns.
    pub t_nanos: SimTime,
    /// The person's state then.
    pub state: PersonState,
    /// Joint centres then, world frame, metres.
    pub joints_world: [Vec3; Joint::COUNT],
    /// Body-frame origin (floor point between the feet), world frame, metres.
    pub position_world: Vec3,
    /// The same point in the sensor frame then, metres.
    pub position_sensor: Vec3,
    /// 3D distance from the sensor origin to the position point, metres.
    pub distance_m: f32,
    /// Distance in the world xy plane from the sensor origin to the position point, metres.
    pub ground_distance_m: f32,
    /// Facing relative to the line of sight from the person to the sensor, radians in (−π, π]; 0 = facing
    /// the sensor, positive when the person is turned counter-clockwise (seen from above) from it.
    pub body_angle_rad: f32,
    /// Points of this sweep on this person.
    pub num_points: u32,
    /// COCO-17 keypoints, world frame, metres, in `bodyscan_human::COCO17_NAMES` order.
    pub keypoints_coco17: [Vec3; 17],
    /// Seed 000's joint angles, degrees, in `bodyscan_human::JOINT_ANGLES` order.
    pub joint_angles_deg: [f32; 8],
    /// Left and right foot on the ground.
    pub foot_contact: [bool; 2],
    /// Heading of the chest's forward axis about world +Z, radians in (−π, π].
    pub torso_yaw_world_rad: f32,
    /// Heading of the head's forward axis about world +Z, radians in (−π, π].
    pub head_yaw_world_rad: f32,
    /// The exercise being performed and its commanded angle now, degrees.
    pub exercise: Option<(&'static str, f32)>,
}

/// Observations of every person in the world for `sweep`, in the world's person order.
pub fn observe_people(
    lidar: &RotatingLidar,
    track: &SensorTrack,
    world: &World,
    sweep: &Sweep,
) -> Vec<PersonObservation> {
    world
        .people
        .iter()
        .enumerate()
        .map(|(i, person)| {
            // From the sweep's middle: the instant the head's azimuth points at the person.
            let t = crossing_time(
                person,
                sweep.t_start + (sweep.t_end - sweep.t_start) / 2,
                |t| track.world_from_sensor(t),
                |p| lidar.time_facing(sweep.index, p.y.atan2(p.x)),
            );
            let state = person.state_at(t);
            let skeleton = person.skeleton(&state);
            let world_from_body = state.world_from_body();
            let joints_world = skeleton.joints.map(|j| world_from_body.transform_point3(j));
            let world_from_sensor = track.world_from_sensor(t);
            let sensor_origin: Vec3 = world_from_sensor.translation.into();
            let position_world = state.position;
            let position_sensor = world_from_sensor.inverse().transform_point3(position_world);
            let to_sensor: Vec3 = sensor_origin - position_world;
            let bearing_to_sensor = to_sensor.y.atan2(to_sensor.x);
            PersonObservation {
                person: i,
                id: person.id,
                t_nanos: t,
                joints_world,
                keypoints_coco17: person
                    .face
                    .coco17(&skeleton)
                    .map(|k| world_from_body.transform_point3(k)),
                joint_angles_deg: joint_angles_deg(&skeleton.joints),
                foot_contact: foot_contact(&skeleton.joints, &person.body.rest_joints),
                torso_yaw_world_rad: wrap_angle(
                    state.yaw_rad + segment_yaw_rad(&skeleton, Joint::Chest),
                ),
                head_yaw_world_rad: wrap_angle(
                    state.yaw_rad + segment_yaw_rad(&skeleton, Joint::Head),
                ),
                exercise: match state.posture {
                    Posture::Held(kind @ PostureKind::Exercise { movement, .. }, into_s) => kind
                        .exercise_angle_deg(into_s)
                        .map(|a| (movement.name(), a)),
                    _ => None,
                },
                position_world,
                position_sensor,
                distance_m: to_sensor.length(),
                ground_distance_m: to_sensor.truncate().length(),
                body_angle_rad: wrap_angle(state.yaw_rad - bearing_to_sensor),
                num_points: sweep.points_per_person[i],
                state,
            }
        })
        .collect()
}
