//! MakeHuman's default rig (`rigs/standard/rig.default.json`, 163 bones), its skinning weights
//! (`weights.default.json`) and how both map onto bodyscan's 21-joint canonical skeleton.
//!
//! Each bone's head and tail is placed on the morphed mesh by a strategy (MPFB2 `entities/rig.py`): CUBE
//! (the mean of a `joint-*` cube group's vertices), VERTEX (one vertex) or MEAN (the mean of listed
//! vertices). Because joints are averages of vertices they follow every shape change.
//!
//! Every bone belongs to the canonical joint that turns the segment it lies in ([`Rig::canonical_joint`]):
//! a vertex's MakeHuman weights summed per canonical joint are its canonical skinning weights, and summed
//! per body part its part label.

use std::collections::BTreeMap;

use glam::Vec3;
use serde::Deserialize;

use super::cache::{le_u32s, Reader, Rejected, Writer};
use super::wheel::{BaseMesh, Wheel};
use super::MakeHumanError;
use crate::skeleton::{BodyPart, Joint};

/// Where a bone end sits, resolved to vertex indices.
#[derive(Clone, Debug, PartialEq)]
enum Placement {
    /// The mean of these vertices (a CUBE group or a MEAN list).
    Mean(Vec<u32>),
    /// One vertex.
    Vertex(u32),
}

impl Placement {
    fn at(&self, positions: &[Vec3]) -> Vec3 {
        match self {
            Placement::Vertex(v) => positions[*v as usize],
            Placement::Mean(vs) => {
                vs.iter().map(|&v| positions[v as usize]).sum::<Vec3>() / vs.len() as f32
            }
        }
    }
}

/// A bone of the MakeHuman rig.
#[derive(Clone, Debug, PartialEq)]
pub struct Bone {
    /// Its name in the rig file (`upperarm01.L`).
    pub name: String,
    /// Index of its parent bone; `None` for the root.
    pub parent: Option<usize>,
    /// The canonical joint whose segment it moves with.
    pub joint: Joint,
    head: Placement,
    tail: Placement,
}

/// The MakeHuman default rig, its weights mapped onto the canonical skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// Bones, parents before children.
    pub bones: Vec<Bone>,
    /// For each canonical joint, the bone whose head is its centre.
    joint_bones: [usize; Joint::COUNT],
}

/// The rig bone whose head is each canonical joint's centre.
const JOINT_CENTRES: [(Joint, &str); Joint::COUNT] = [
    (Joint::Pelvis, "spine05"),
    (Joint::Spine, "spine03"),
    (Joint::Chest, "spine01"),
    (Joint::Neck, "neck01"),
    (Joint::Head, "head"),
    (Joint::LeftShoulder, "upperarm01.L"),
    (Joint::LeftElbow, "lowerarm01.L"),
    (Joint::LeftWrist, "wrist.L"),
    (Joint::LeftHand, "finger3-1.L"),
    (Joint::RightShoulder, "upperarm01.R"),
    (Joint::RightElbow, "lowerarm01.R"),
    (Joint::RightWrist, "wrist.R"),
    (Joint::RightHand, "finger3-1.R"),
    (Joint::LeftHip, "upperleg01.L"),
    (Joint::LeftKnee, "lowerleg01.L"),
    (Joint::LeftAnkle, "foot.L"),
    (Joint::LeftToe, "toe3-1.L"),
    (Joint::RightHip, "upperleg01.R"),
    (Joint::RightKnee, "lowerleg01.R"),
    (Joint::RightAnkle, "foot.R"),
    (Joint::RightToe, "toe3-1.R"),
];

/// The canonical joint of a bone by name; bones not listed (face, fingers' children, toes' children…)
/// take their nearest listed ancestor's. Names without a side suffix stand for both sides.
///
/// A bone belongs to the joint at or above its head: `spine04` lies below the waist joint (`spine03`'s
/// head) so it moves with the pelvis; the clavicle and scapula (`shoulder01`) ride on the chest; the thumb
/// (`finger1-*`) and the metacarpals turn with the wrist, the other fingers at the knuckles.
fn listed_joint(name: &str) -> Option<Joint> {
    let (stem, side) = match name.rsplit_once('.') {
        Some((stem, "L")) => (stem, Some(true)),
        Some((stem, "R")) => (stem, Some(false)),
        _ => (name, None),
    };
    let sided = |left: Joint| match side {
        Some(true) => Some(left),
        Some(false) => Some(left.mirrored()),
        None => None,
    };
    match stem {
        "root" | "spine05" | "spine04" | "pelvis" => Some(Joint::Pelvis),
        "spine03" | "spine02" => Some(Joint::Spine),
        "spine01" | "breast" | "clavicle" | "shoulder01" => Some(Joint::Chest),
        "neck01" | "neck02" | "neck03" => Some(Joint::Neck),
        "head" => Some(Joint::Head),
        "upperarm01" | "upperarm02" => sided(Joint::LeftShoulder),
        "lowerarm01" | "lowerarm02" => sided(Joint::LeftElbow),
        "wrist" => sided(Joint::LeftWrist),
        "finger2-1" | "finger3-1" | "finger4-1" | "finger5-1" => sided(Joint::LeftHand),
        "upperleg01" | "upperleg02" => sided(Joint::LeftHip),
        "lowerleg01" | "lowerleg02" => sided(Joint::LeftKnee),
        "foot" => sided(Joint::LeftAnkle),
        s if s.starts_with("toe") && s.ends_with("-1") => sided(Joint::LeftToe),
        _ => None,
    }
}

/// The body part a canonical joint's segment is labelled with.
pub(crate) fn joint_part(joint: Joint) -> BodyPart {
    use Joint::*;
    match joint {
        Pelvis => BodyPart::Pelvis,
        Spine | Chest => BodyPart::Torso,
        Neck => BodyPart::Neck,
        Head => BodyPart::Head,
        LeftShoulder => BodyPart::LeftUpperArm,
        LeftElbow => BodyPart::LeftLowerArm,
        LeftWrist | LeftHand => BodyPart::LeftHand,
        RightShoulder => BodyPart::RightUpperArm,
        RightElbow => BodyPart::RightLowerArm,
        RightWrist | RightHand => BodyPart::RightHand,
        LeftHip => BodyPart::LeftUpperLeg,
        LeftKnee => BodyPart::LeftLowerLeg,
        LeftAnkle | LeftToe => BodyPart::LeftFoot,
        RightHip => BodyPart::RightUpperLeg,
        RightKnee => BodyPart::RightLowerLeg,
        RightAnkle | RightToe => BodyPart::RightFoot,
    }
}

#[derive(Deserialize)]
struct BoneFile {
    #[serde(default)]
    parent: String,
    head: PlacementFile,
    tail: PlacementFile,
}

#[derive(Deserialize)]
#[serde(tag = "strategy")]
enum PlacementFile {
    #[serde(rename = "CUBE")]
    Cube { cube_name: String },
    #[serde(rename = "VERTEX")]
    Vertex { vertex_index: u32 },
    #[serde(rename = "MEAN")]
    Mean { vertex_indices: Vec<u32> },
}

#[derive(Deserialize)]
struct WeightsFile {
    weights: BTreeMap<String, Vec<(u32, f32)>>,
}

/// Canonical skinning of every vertex of the base mesh: up to four joints, decreasing weights summing
/// to 1, and the part label. Independent of the body's shape.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct CanonicalSkin {
    pub joints: Vec<[u8; 4]>,
    pub weights: Vec<[f32; 4]>,
    pub parts: Vec<BodyPart>,
}

impl Rig {
    /// Reads the default rig, resolving cube names against `mesh`'s `joint-*` groups.
    pub(crate) fn load(wheel: &mut Wheel, mesh: &BaseMesh) -> Result<Rig, MakeHumanError> {
        const FILE: &str = "rigs/standard/rig.default.json";
        let text = wheel.read_text(FILE)?;
        let file: BTreeMap<String, BoneFile> =
            serde_json::from_str(&text).map_err(|e| wheel.error(FILE, e.to_string()))?;
        let count = mesh.positions.len() as u32;
        let resolve = |p: &PlacementFile| -> Result<Placement, String> {
            let placement = match p {
                PlacementFile::Cube { cube_name } => Placement::Mean(
                    mesh.group_vertices(cube_name)
                        .ok_or_else(|| format!("no joint cube `{cube_name}` in the base mesh"))?,
                ),
                PlacementFile::Vertex { vertex_index } => Placement::Vertex(*vertex_index),
                PlacementFile::Mean { vertex_indices } if !vertex_indices.is_empty() => {
                    Placement::Mean(vertex_indices.clone())
                }
                PlacementFile::Mean { .. } => return Err("an empty MEAN placement".into()),
            };
            let in_range = match &placement {
                Placement::Vertex(v) => *v < count,
                Placement::Mean(vs) => vs.iter().all(|&v| v < count),
            };
            in_range
                .then_some(placement)
                .ok_or_else(|| "a placement names a vertex the base mesh does not have".into())
        };
        // Parents before children: repeatedly take the bones whose parent is placed (sorted names keep
        // the order deterministic).
        let mut bones: Vec<Bone> = Vec::with_capacity(file.len());
        let mut index: BTreeMap<&str, usize> = BTreeMap::new();
        while bones.len() < file.len() {
            let before = bones.len();
            for (name, b) in &file {
                if index.contains_key(name.as_str()) {
                    continue;
                }
                let parent = if b.parent.is_empty() {
                    None
                } else {
                    match index.get(b.parent.as_str()) {
                        Some(&p) => Some(p),
                        None => continue,
                    }
                };
                let joint = listed_joint(name)
                    .or(parent.map(|p| bones[p].joint))
                    .unwrap_or(Joint::Pelvis);
                let err = |e: String| wheel.error(FILE, format!("bone `{name}`: {e}"));
                bones.push(Bone {
                    name: name.clone(),
                    parent,
                    joint,
                    head: resolve(&b.head).map_err(err)?,
                    tail: resolve(&b.tail).map_err(err)?,
                });
                index.insert(name, bones.len() - 1);
            }
            if bones.len() == before {
                return Err(wheel.error(
                    FILE,
                    "a bone's parent is missing or the parents form a loop",
                ));
            }
        }
        let mut joint_bones = [0; Joint::COUNT];
        for (joint, name) in JOINT_CENTRES {
            joint_bones[joint.index()] = *index.get(name).ok_or_else(|| {
                wheel.error(FILE, format!("no bone `{name}` for {}", joint.name()))
            })?;
        }
        Ok(Rig { bones, joint_bones })
    }

    /// Appends the rig to a cache payload: a bone count, then per bone its name (a count and UTF-8
    /// bytes), its parent (`u64::MAX` for none), its joint index (one byte) and its head and tail; then
    /// the bone of each canonical joint. A placement is a tag byte, then a vertex (`u32`, tag 0) or a
    /// counted list of them (tag 1).
    pub(crate) fn encode(&self, w: &mut Writer) {
        w.count(self.bones.len());
        for b in &self.bones {
            w.count(b.name.len());
            w.bytes(b.name.as_bytes());
            w.u64(b.parent.map_or(u64::MAX, |p| p as u64));
            w.u8(b.joint.index() as u8);
            for placement in [&b.head, &b.tail] {
                match placement {
                    Placement::Vertex(v) => {
                        w.u8(0);
                        w.u32s(&[*v]);
                    }
                    Placement::Mean(vs) => {
                        w.u8(1);
                        w.count(vs.len());
                        w.u32s(vs);
                    }
                }
            }
        }
        for &b in &self.joint_bones {
            w.count(b);
        }
    }

    /// The rig [`Rig::encode`] wrote, for a base mesh of `vertex_count` vertices (every index is checked
    /// against it, and every parent comes before its child).
    pub(crate) fn decode(r: &mut Reader, vertex_count: usize) -> Result<Rig, Rejected> {
        let count = r.count(8 + 8 + 1 + 2 * 5)?;
        let mut bones: Vec<Bone> = Vec::with_capacity(count);
        let placement = |r: &mut Reader| -> Result<Placement, Rejected> {
            let p = match r.u8()? {
                0 => Placement::Vertex(le_u32s::<1>(r.take(4)?)[0]),
                1 => Placement::Mean(r.array(4, |b| le_u32s::<1>(b)[0])?),
                _ => return Err(Rejected::Payload("a placement tag")),
            };
            let in_range = match &p {
                Placement::Vertex(v) => (*v as usize) < vertex_count,
                Placement::Mean(vs) => {
                    !vs.is_empty() && vs.iter().all(|&v| (v as usize) < vertex_count)
                }
            };
            in_range
                .then_some(p)
                .ok_or(Rejected::Payload("a placement out of range"))
        };
        for i in 0..count {
            let name = String::from_utf8(r.array(1, |b| b[0])?)
                .map_err(|_| Rejected::Payload("a bone name"))?;
            let parent = match r.u64()? {
                u64::MAX => None,
                p if p < i as u64 => Some(p as usize),
                _ => return Err(Rejected::Payload("a bone parent")),
            };
            let joint = *Joint::ALL
                .get(usize::from(r.u8()?))
                .ok_or(Rejected::Payload("a bone joint"))?;
            let head = placement(r)?;
            let tail = placement(r)?;
            bones.push(Bone {
                name,
                parent,
                joint,
                head,
                tail,
            });
        }
        let mut joint_bones = [0; Joint::COUNT];
        for b in &mut joint_bones {
            *b = r.count(0)?;
            if *b >= bones.len() {
                return Err(Rejected::Payload("a joint's bone"));
            }
        }
        Ok(Rig { bones, joint_bones })
    }

    /// Head and tail of every bone on a mesh with `positions` (body frame), in bone order.
    pub fn place(&self, positions: &[Vec3]) -> Vec<(Vec3, Vec3)> {
        self.bones
            .iter()
            .map(|b| (b.head.at(positions), b.tail.at(positions)))
            .collect()
    }

    /// The canonical joint centres on a mesh with `positions`.
    pub fn joint_centres(&self, positions: &[Vec3]) -> [Vec3; Joint::COUNT] {
        self.joint_bones.map(|b| self.bones[b].head.at(positions))
    }

    /// The canonical joint of bone `name`, `None` if the rig has no such bone.
    pub fn canonical_joint(&self, name: &str) -> Option<Joint> {
        self.bones.iter().find(|b| b.name == name).map(|b| b.joint)
    }

    /// Reads `weights.default.json` and folds it onto the canonical skeleton for `vertex_count` vertices:
    /// weights summed per canonical joint, the four largest kept and renormalised to sum 1, the part the
    /// largest share of weight belongs to. A vertex no bone weights follows the pelvis.
    pub(crate) fn canonical_skin(
        &self,
        wheel: &mut Wheel,
        vertex_count: usize,
    ) -> Result<CanonicalSkin, MakeHumanError> {
        const FILE: &str = "rigs/standard/weights.default.json";
        let text = wheel.read_text(FILE)?;
        let file: WeightsFile =
            serde_json::from_str(&text).map_err(|e| wheel.error(FILE, e.to_string()))?;
        let mut per_joint = vec![[0f32; Joint::COUNT]; vertex_count];
        for (bone, list) in &file.weights {
            let joint = self
                .canonical_joint(bone)
                .ok_or_else(|| wheel.error(FILE, format!("weights for unknown bone `{bone}`")))?;
            for &(v, w) in list {
                if let Some(slot) = per_joint.get_mut(v as usize) {
                    if w.is_finite() && w > 0.0 {
                        slot[joint.index()] += w;
                    }
                }
            }
        }
        let mut skin = CanonicalSkin::default();
        for w in &per_joint {
            let (joints, weights) = crate::body::strongest_four(w);
            let mut by_part = [0f32; BodyPart::COUNT + 1];
            for joint in Joint::ALL {
                by_part[usize::from(joint_part(joint).id())] += w[joint.index()];
            }
            let part = BodyPart::ALL
                .into_iter()
                .max_by(|a, b| {
                    by_part[usize::from(a.id())].total_cmp(&by_part[usize::from(b.id())])
                })
                .filter(|p| by_part[usize::from(p.id())] > 0.0)
                .unwrap_or(BodyPart::Pelvis);
            skin.joints.push(joints);
            skin.weights.push(weights);
            skin.parts.push(part);
        }
        Ok(skin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bones_map_by_side_and_segment() {
        assert_eq!(listed_joint("upperarm02.R"), Some(Joint::RightShoulder));
        assert_eq!(listed_joint("lowerleg01.L"), Some(Joint::LeftKnee));
        assert_eq!(listed_joint("toe3-1.R"), Some(Joint::RightToe));
        assert_eq!(listed_joint("spine04"), Some(Joint::Pelvis));
        assert_eq!(listed_joint("toe3-2.L"), None);
        assert_eq!(listed_joint("jaw"), None);
    }
}
