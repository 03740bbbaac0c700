//! Joint rotations and the forward kinematics that turn them into a posed skeleton.

use glam::{Affine3A, Quat, Vec3};

use super::skeleton::Joint;

/// A pose: how far each joint is turned from rest.
///
/// Rest frames are axis-aligned with the body frame, so `local_rotations[j]` is simply applied about
/// joint `j`'s posed position in its parent's posed frame: the bone from `j` to each child turns by it,
/// and so does everything further down the chain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation of each joint relative to its rest orientation, indexed by [`Joint::index`]; unit
    /// quaternions.
    pub local_rotations: [Quat; Joint::COUNT],
    /// Translation of the pelvis from its rest position, body frame, metres (e.g. the vertical bob of
    /// gait).
    pub root_offset: Vec3,
}

impl Pose {
    /// The rest (standing, arms hanging straight) pose: no rotations, no offset.
    pub const fn rest() -> Pose {
        Pose {
            local_rotations: [Quat::IDENTITY; Joint::COUNT],
            root_offset: Vec3::ZERO,
        }
    }

    /// The rotation of `joint`.
    #[inline]
    pub fn rotation(&self, joint: Joint) -> Quat {
        self.local_rotations[joint.index()]
    }

    /// Sets the rotation of `joint`.
    #[inline]
    pub fn set(&mut self, joint: Joint, rotation: Quat) {
        self.local_rotations[joint.index()] = rotation;
    }
}

impl Default for Pose {
    fn default() -> Pose {
        Pose::rest()
    }
}

/// A skeleton in a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosedSkeleton {
    /// Posed joint positions, body frame, metres, indexed by [`Joint::index`].
    pub joints: [Vec3; Joint::COUNT],
    /// Skinning transform of each joint, `posed · rest⁻¹`: takes a rest-pose body-frame point that moves
    /// rigidly with the joint to its posed body-frame position.
    pub skinning: [Affine3A; Joint::COUNT],
}

/// Forward kinematics from rest joint positions (body frame) and a pose.
pub(crate) fn forward_kinematics(rest_joints: &[Vec3; Joint::COUNT], pose: &Pose) -> PosedSkeleton {
    let mut rotations = [Quat::IDENTITY; Joint::COUNT];
    let mut joints = [Vec3::ZERO; Joint::COUNT];
    let mut skinning = [Affine3A::IDENTITY; Joint::COUNT];
    // `Joint::ALL` lists parents before children, so each parent is posed before it is needed.
    for joint in Joint::ALL {
        let i = joint.index();
        let local = pose.local_rotations[i];
        let (rotation, position) = match joint.parent() {
            None => (local, rest_joints[i] + pose.root_offset),
            Some(parent) => {
                let p = parent.index();
                (
                    rotations[p] * local,
                    joints[p] + rotations[p] * (rest_joints[i] - rest_joints[p]),
                )
            }
        };
        // Renormalise so long chains of products do not drift off unit length.
        let rotation = rotation.normalize();
        rotations[i] = rotation;
        joints[i] = position;
        // posed · rest⁻¹ with rest = translation(rest_joint): x ↦ position + R·(x − rest_joint).
        skinning[i] =
            Affine3A::from_rotation_translation(rotation, position - rotation * rest_joints[i]);
    }
    PosedSkeleton { joints, skinning }
}
