//! The skinned body every body source produces, and its skinning.

use glam::{Affine3A, Vec3, Vec3A};

use super::phenotype::Phenotype;
use super::pose::{forward_kinematics, Pose, PosedSkeleton};
use super::skeleton::{BodyPart, Joint};

/// A rigged, labelled human skin in its rest pose.
///
/// This is the one body type: every body source (the procedural [`super::ProceduralBody`], the
/// MakeHuman [`super::makehuman::MakeHumanBody`], a glTF import, and [`super::Looks::dress`] on any of
/// them) produces it, so nothing in it is specific to how it was built.
///
/// Frame: the body frame — metres, origin on the floor midway between the feet, +x forward (the way the
/// person faces), +y the person's left, +z up. The rest pose is standing upright with the arms hanging
/// straight down and every joint's rest frame axis-aligned with the body frame.
///
/// The skin is closed and wound counter-clockwise seen from outside (`(b − a) × (c − a)` points out).
/// It may be made of several closed pieces that overlap.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyModel {
    /// Who the body is.
    pub phenotype: Phenotype,
    /// Joint centres in the rest pose, body frame, indexed by [`Joint::index`].
    pub rest_joints: [Vec3; Joint::COUNT],
    /// Vertex positions in the rest pose, body frame.
    pub positions: Vec<Vec3>,
    /// Unit outward vertex normals in the rest pose, body frame.
    pub normals: Vec<Vec3>,
    /// Vertex indices, three per triangle, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Up to four joints ([`Joint::index`]) moving each vertex, in decreasing weight.
    pub skin_joints: Vec<[u8; 4]>,
    /// The matching weights: non-negative, decreasing, summing to 1; unused slots are 0.
    pub skin_weights: Vec<[f32; 4]>,
    /// Body part of each vertex.
    pub vertex_parts: Vec<BodyPart>,
    /// Body part of each triangle (that of its first vertex).
    pub triangle_parts: Vec<BodyPart>,
}

impl BodyModel {
    /// Poses the skeleton: joint positions and skinning transforms, body frame.
    pub fn pose_skeleton(&self, pose: &Pose) -> PosedSkeleton {
        forward_kinematics(&self.rest_joints, pose)
    }

    /// Skins the rest vertices by `skeleton` (linear blend skinning) and places them in the world with
    /// `world_from_body`: clears `out`, then pushes one world-frame position per vertex, in vertex order.
    ///
    /// This runs for every person every few milliseconds of simulated time, so it allocates nothing but
    /// `out`'s growth: the world transform is folded into the 21 skinning transforms once, and a vertex
    /// moved by a single joint (most of them) costs one affine transform.
    pub fn skin_into(
        &self,
        skeleton: &PosedSkeleton,
        world_from_body: &Affine3A,
        out: &mut Vec<Vec3>,
    ) {
        self.skin_points(skeleton, world_from_body, out)
    }

    /// [`BodyModel::skin_into`] as 16-byte aligned vertices, the form a ray-casting tree reads.
    pub fn skin_into_aligned(
        &self,
        skeleton: &PosedSkeleton,
        world_from_body: &Affine3A,
        out: &mut Vec<Vec3A>,
    ) {
        self.skin_points(skeleton, world_from_body, out)
    }

    fn skin_points<P: From<Vec3A>>(
        &self,
        skeleton: &PosedSkeleton,
        world_from_body: &Affine3A,
        out: &mut Vec<P>,
    ) {
        let world_from_rest = skeleton.skinning.map(|m| *world_from_body * m);
        out.clear();
        out.reserve(self.positions.len());
        out.extend(
            self.positions
                .iter()
                .zip(&self.skin_joints)
                .zip(&self.skin_weights)
                .map(|((&p, joints), weights)| {
                    let p = Vec3A::from(p);
                    let first = world_from_rest[usize::from(joints[0])].transform_point3a(p);
                    if weights[1] == 0.0 {
                        return P::from(first);
                    }
                    let mut blended = first * weights[0];
                    for (&j, &w) in joints.iter().zip(weights).skip(1) {
                        // Weights are sorted decreasing, so the first zero ends the list.
                        if w == 0.0 {
                            break;
                        }
                        blended += world_from_rest[usize::from(j)].transform_point3a(p) * w;
                    }
                    P::from(blended)
                }),
        );
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Volume enclosed by the rest-pose skin, m³ (divergence theorem over the outward-wound triangles):
    /// exact for one closed skin such as MakeHuman's; the procedural body's overlapping pieces count
    /// their overlaps twice.
    pub fn volume_m3(&self) -> f32 {
        volume_m3(&self.positions, &self.triangles)
    }

    /// Smallest and largest corner of the rest-pose skin's bounding box, body frame.
    pub fn bounds_rest(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
    }
}

/// Volume enclosed by a closed, outward-wound triangle mesh, m³.
pub(crate) fn volume_m3(positions: &[Vec3], triangles: &[[u32; 3]]) -> f32 {
    // Indexed one by one: inlined into the MakeHuman mass fit (a dozen volumes a body), `[u32; 3]::map`
    // was left a call per triangle there and made the fit take twice as long.
    let sum: f64 = triangles
        .iter()
        .map(|t| {
            let (a, b, c) = (
                positions[t[0] as usize],
                positions[t[1] as usize],
                positions[t[2] as usize],
            );
            f64::from(a.dot(b.cross(c)))
        })
        .sum();
    (sum / 6.0) as f32
}

/// The four strongest of a vertex's per-joint skinning weights (indexed by [`Joint::index`]), renormalised
/// to sum to 1, strongest first; ties keep joint order, so the result is deterministic. A vertex with no
/// weight at all follows the pelvis.
pub(crate) fn strongest_four(weights: &[f32; Joint::COUNT]) -> ([u8; 4], [f32; 4]) {
    let mut order: Vec<usize> = (0..Joint::COUNT).filter(|&j| weights[j] > 0.0).collect();
    order.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]));
    order.truncate(4);
    let total: f32 = order.iter().map(|&j| weights[j]).sum();
    let mut joints = [Joint::Pelvis.index() as u8; 4];
    let mut out = [0.0; 4];
    if total > 0.0 {
        for (k, &j) in order.iter().enumerate() {
            joints[k] = j as u8;
            out[k] = weights[j] / total;
        }
    } else {
        out[0] = 1.0;
    }
    (joints, out)
}
