//! Ground truth read off a posed skeleton: COCO-17 keypoints, seed 000's joint angles, foot contact and
//! segment headings. Everything here works on any [`BodyModel`] (it uses the skeleton and the head's rest
//! surface, not how the body was made).

use glam::Vec3;

use super::body::BodyModel;
use super::pose::PosedSkeleton;
use super::skeleton::{BodyPart, Joint};

/// COCO-17 keypoint names, in COCO order.
pub const COCO17_NAMES: [&str; 17] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
];

/// The skeleton joint standing for each COCO body keypoint (index 5 on).
const COCO17_JOINTS: [Joint; 12] = [
    Joint::LeftShoulder,
    Joint::RightShoulder,
    Joint::LeftElbow,
    Joint::RightElbow,
    Joint::LeftWrist,
    Joint::RightWrist,
    Joint::LeftHip,
    Joint::RightHip,
    Joint::LeftKnee,
    Joint::RightKnee,
    Joint::LeftAnkle,
    Joint::RightAnkle,
];

/// Seed 000's joint angles θ = arccos(BA·BC / |BA||BC|) at B: `(name, A, B, C)`.
pub const JOINT_ANGLES: [(&str, Joint, Joint, Joint); 8] = [
    (
        "left_shoulder",
        Joint::LeftHip,
        Joint::LeftShoulder,
        Joint::LeftElbow,
    ),
    (
        "right_shoulder",
        Joint::RightHip,
        Joint::RightShoulder,
        Joint::RightElbow,
    ),
    (
        "left_elbow",
        Joint::LeftShoulder,
        Joint::LeftElbow,
        Joint::LeftWrist,
    ),
    (
        "right_elbow",
        Joint::RightShoulder,
        Joint::RightElbow,
        Joint::RightWrist,
    ),
    (
        "left_hip",
        Joint::LeftShoulder,
        Joint::LeftHip,
        Joint::LeftKnee,
    ),
    (
        "right_hip",
        Joint::RightShoulder,
        Joint::RightHip,
        Joint::RightKnee,
    ),
    (
        "left_knee",
        Joint::LeftHip,
        Joint::LeftKnee,
        Joint::LeftAnkle,
    ),
    (
        "right_knee",
        Joint::RightHip,
        Joint::RightKnee,
        Joint::RightAnkle,
    ),
];

/// A foot is on the ground while its ankle or toe joint is within this height of where it is when standing,
/// metres (a walking swing foot clears the floor by several centimetres).
pub const FOOT_CONTACT_TOLERANCE_M: f32 = 0.02;

/// The face keypoints of a body at rest (nose, eyes, ears), body frame, metres. They ride on the head joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceLandmarks {
    rest: [Vec3; 5],
}

impl FaceLandmarks {
    /// Places the face keypoints on the rest head surface: the nose at the front of the head a little below
    /// its middle, the eyes 3.2 cm either side of the mid-plane just inside the front surface, the ears on
    /// its sides. (Anthropometric averages; the head is a smooth shape without features.)
    pub fn of(body: &BodyModel) -> FaceLandmarks {
        let head: Vec<Vec3> = body
            .positions
            .iter()
            .zip(&body.vertex_parts)
            .filter(|(_, &p)| p == BodyPart::Head)
            .map(|(&v, _)| v)
            .collect();
        let (lo, hi) = head.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        );
        let centre = (lo + hi) * 0.5;
        let height = hi.z - lo.z;
        let front = hi.x;
        let half_breadth = 0.5 * (hi.y - lo.y);
        let eye_z = centre.z + 0.05 * height;
        FaceLandmarks {
            rest: [
                Vec3::new(front, centre.y, centre.z - 0.08 * height),
                Vec3::new(front - 0.015, centre.y + 0.032, eye_z),
                Vec3::new(front - 0.015, centre.y - 0.032, eye_z),
                Vec3::new(centre.x, centre.y + half_breadth, centre.z),
                Vec3::new(centre.x, centre.y - half_breadth, centre.z),
            ],
        }
    }

    /// The 17 COCO keypoints of `skeleton`, body frame, metres, in [`COCO17_NAMES`] order.
    pub fn coco17(&self, skeleton: &PosedSkeleton) -> [Vec3; 17] {
        let head = skeleton.skinning[Joint::Head.index()];
        let mut k = [Vec3::ZERO; 17];
        for (out, rest) in k.iter_mut().zip(&self.rest) {
            *out = head.transform_point3(*rest);
        }
        for (out, joint) in k[5..].iter_mut().zip(COCO17_JOINTS) {
            *out = skeleton.joints[joint.index()];
        }
        k
    }
}

/// Seed 000's joint angles of [`JOINT_ANGLES`], degrees in [0, 180], from joint positions (any frame).
pub fn joint_angles_deg(joints: &[Vec3; Joint::COUNT]) -> [f32; 8] {
    JOINT_ANGLES.map(|(_, a, b, c)| {
        let ba = joints[a.index()] - joints[b.index()];
        let bc = joints[c.index()] - joints[b.index()];
        let cos = ba.dot(bc) / (ba.length() * bc.length()).max(1e-12);
        cos.clamp(-1.0, 1.0).acos().to_degrees()
    })
}

/// Whether each foot (left, right) is on the ground: its ankle or toe within
/// [`FOOT_CONTACT_TOLERANCE_M`] of its standing height. `posed` and `rest` are body-frame joints (the
/// body frame's origin is on the floor).
pub fn foot_contact(posed: &[Vec3; Joint::COUNT], rest: &[Vec3; Joint::COUNT]) -> [bool; 2] {
    [
        (Joint::LeftAnkle, Joint::LeftToe),
        (Joint::RightAnkle, Joint::RightToe),
    ]
    .map(|(ankle, toe)| {
        let lift = |j: Joint| posed[j.index()].z - rest[j.index()].z;
        lift(ankle).min(lift(toe)) <= FOOT_CONTACT_TOLERANCE_M
    })
}

/// Heading of a segment's forward (+x at rest) axis about +z in the body frame, radians in (−π, π]: how far
/// the chest or the head is turned from the body's facing.
pub fn segment_yaw_rad(skeleton: &PosedSkeleton, joint: Joint) -> f32 {
    let forward = skeleton.skinning[joint.index()].transform_vector3(Vec3::X);
    forward.y.atan2(forward.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{standing_pose, walking_pose, Phenotype, Pose, ProceduralBody, Sex};
    use glam::Quat;

    fn body() -> BodyModel {
        ProceduralBody::build(&Phenotype::average(Sex::Female)).unwrap()
    }

    #[test]
    fn elbow_angle_follows_the_commanded_flexion() {
        let b = body();
        for flex_deg in [0.0f32, 30.0, 90.0, 120.0] {
            let mut pose = Pose::rest();
            // Flexing turns the forearm forward about the elbow's lateral (y) axis.
            pose.set(
                Joint::LeftElbow,
                Quat::from_rotation_y(-flex_deg.to_radians()),
            );
            let s = b.pose_skeleton(&pose);
            let angles = joint_angles_deg(&s.joints);
            // θ at the elbow is 180° straight, 180° − flexion bent.
            let left_elbow = angles[2];
            assert!(
                (left_elbow - (180.0 - flex_deg)).abs() < 0.5,
                "{flex_deg}: {left_elbow}"
            );
        }
    }

    #[test]
    fn keypoints_sit_on_the_body_and_follow_the_head() {
        let b = body();
        let face = FaceLandmarks::of(&b);
        let rest = face.coco17(&b.pose_skeleton(&standing_pose()));
        let stature = b.phenotype.stature_m;
        // Face points are in the head's top seventh, the nose in front, eyes and ears paired left/right.
        for k in &rest[..5] {
            assert!(k.z > 0.8 * stature && k.z < stature, "{k}");
        }
        assert!(
            rest[0].x > rest[3].x && rest[1].y > 0.0 && rest[2].y < 0.0 && rest[3].y > rest[1].y
        );
        // Turning the head 90° left moves the nose to the left.
        let mut pose = standing_pose();
        pose.set(
            Joint::Head,
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let turned = face.coco17(&b.pose_skeleton(&pose));
        assert!(
            turned[0].y > rest[0].y + 0.05,
            "{} vs {}",
            turned[0],
            rest[0]
        );
        let s = b.pose_skeleton(&pose);
        assert!((segment_yaw_rad(&s, Joint::Head) - std::f32::consts::FRAC_PI_2).abs() < 1e-4);
        assert!(segment_yaw_rad(&s, Joint::Chest).abs() < 1e-5);
    }

    #[test]
    fn feet_touch_the_ground_standing_and_alternate_walking() {
        let b = body();
        let standing = b.pose_skeleton(&standing_pose());
        assert_eq!(foot_contact(&standing.joints, &b.rest_joints), [true, true]);
        // Over a gait cycle each foot is in the air for a while, and never both at once.
        let mut swings = [0, 0];
        for i in 0..40 {
            let s = b.pose_skeleton(&walking_pose(i as f32 / 40.0, 1.4, b.phenotype.stature_m));
            let c = foot_contact(&s.joints, &b.rest_joints);
            assert!(
                c[0] || c[1],
                "both feet in the air at phase {}",
                i as f32 / 40.0
            );
            for f in 0..2 {
                swings[f] += usize::from(!c[f]);
            }
        }
        assert!(swings.iter().all(|&n| (4..=24).contains(&n)), "{swings:?}");
    }
}
