//! Anthropometric measurements taken from a body's rest-pose skin, to compare with survey data.

use super::body::BodyModel;
use super::skeleton::{BodyPart, Joint};

/// Measurements of a body in its rest pose, metres, defined to be comparable with ANSUR II.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMeasurements {
    /// Highest point of the skin above the floor.
    pub stature_m: f32,
    /// Distance between the shoulder joints (ANSUR's acromion-to-acromion breadth).
    pub biacromial_breadth_m: f32,
    /// Left-right extent of the pelvis part.
    pub hip_breadth_m: f32,
    /// Left-right extent of the torso at chest height.
    pub chest_breadth_m: f32,
    /// Front-back extent of the torso at chest height.
    pub chest_depth_m: f32,
}

/// Measures `body`. Chest height is the chest joint's rest height; the chest extents are taken over the
/// torso vertices nearest that height (within 1 cm of the nearest one), a cross-section or two of a
/// lofted skin and a thin slab of a MakeHuman one.
pub fn measure(body: &BodyModel) -> BodyMeasurements {
    let stature_m = body
        .positions
        .iter()
        .map(|p| p.z)
        .fold(f32::NEG_INFINITY, f32::max);
    let joint = |j: Joint| body.rest_joints[j.index()];
    let biacromial_breadth_m = joint(Joint::LeftShoulder).distance(joint(Joint::RightShoulder));

    let part_vertices = |part: BodyPart| {
        body.positions
            .iter()
            .zip(&body.vertex_parts)
            .filter(move |(_, &p)| p == part)
            .map(|(&v, _)| v)
    };
    let extent = |values: &mut dyn Iterator<Item = f32>| {
        let (lo, hi) = values.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if hi >= lo {
            hi - lo
        } else {
            0.0
        }
    };
    let hip_breadth_m = extent(&mut part_vertices(BodyPart::Pelvis).map(|v| v.y));

    let chest_z = joint(Joint::Chest).z;
    let nearest = part_vertices(BodyPart::Torso)
        .map(|v| (v.z - chest_z).abs())
        .fold(f32::INFINITY, f32::min);
    let slab =
        || part_vertices(BodyPart::Torso).filter(|v| (v.z - chest_z).abs() <= nearest + 0.01);
    BodyMeasurements {
        stature_m,
        biacromial_breadth_m,
        hip_breadth_m,
        chest_breadth_m: extent(&mut slab().map(|v| v.y)),
        chest_depth_m: extent(&mut slab().map(|v| v.x)),
    }
}

/// Bideltoid breadth of `body` posed by `pose`: the left-right extent across the deltoids, taken over
/// the upper 40 % of both upper arms (shoulder joint down towards the elbow), body frame, metres. With the
/// `standing` pose (arms relaxed at the sides) this is ANSUR II's bideltoid breadth.
pub fn bideltoid_breadth_m(body: &BodyModel, pose: &super::pose::Pose) -> f32 {
    let skeleton = body.pose_skeleton(pose);
    let mut posed = Vec::with_capacity(body.positions.len());
    body.skin_into(&skeleton, &glam::Affine3A::IDENTITY, &mut posed);
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for (shoulder, elbow, part) in [
        (
            Joint::LeftShoulder,
            Joint::LeftElbow,
            BodyPart::LeftUpperArm,
        ),
        (
            Joint::RightShoulder,
            Joint::RightElbow,
            BodyPart::RightUpperArm,
        ),
    ] {
        let top = skeleton.joints[shoulder.index()].z;
        let bottom = top - 0.4 * (top - skeleton.joints[elbow.index()].z);
        for (p, &vp) in posed.iter().zip(&body.vertex_parts) {
            if vp == part && p.z >= bottom {
                lo = lo.min(p.y);
                hi = hi.max(p.y);
            }
        }
    }
    if hi >= lo {
        hi - lo
    } else {
        0.0
    }
}
