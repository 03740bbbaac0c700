//! Skinned binary glTF (`.glb`): a body's mesh, skeleton, skinning weights and per-vertex part labels,
//! for Blender and any glTF viewer.
//!
//! Axes: the input is bodyscan's body frame (+Z up, facing +X, left +Y, metres); the file uses glTF's
//! (+Y up, a character facing +Z with its left at +X, metres): (x, y, z) → (y, z, x), and rotations
//! q → C q C⁻¹ with C that same rotation. Blender's importer then shows the body facing its front view.
//!
//! Layout: node 0 holds the mesh and skin 0; nodes 1… are the joints, in the order given (parents
//! first), each translated from its parent by the rest offset and turned by its pose rotation, so a
//! viewer shows the pose and Blender imports an armature that can be re-posed. Vertex positions are the
//! bind (rest) pose; inverse bind matrices undo each joint's rest translation. Attributes: `POSITION`,
//! `NORMAL`, `JOINTS_0` (u8), `WEIGHTS_0`, `COLOR_0` (the part's colour) and `_PART` (the part id as
//! a float, 0 = none).

use glam::{Quat, Vec3};
use serde_json::{json, Value};

use crate::glb::write_glb_bytes;
use crate::ExportError;

/// bodyscan body frame (+Z up, facing +X) → glTF character frame (+Y up, facing +Z).
pub fn body_to_gltf(p: Vec3) -> Vec3 {
    Vec3::new(p.y, p.z, p.x)
}

const COMPONENT_FLOAT: u32 = 5126;
const COMPONENT_UNSIGNED_BYTE: u32 = 5121;
const COMPONENT_UNSIGNED_INT: u32 = 5125;
const TARGET_ARRAY_BUFFER: u32 = 34962;
const TARGET_ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// A joint of a [`SkinnedMesh`].
#[derive(Clone, Debug, PartialEq)]
pub struct SkinJoint {
    /// Node name (`left_elbow`).
    pub name: String,
    /// Index of the parent joint (earlier in the list); `None` for the root.
    pub parent: Option<usize>,
    /// Rest (bind) position, body frame, metres.
    pub rest_position: Vec3,
    /// Pose rotation relative to the parent, body-frame axes (identity = rest).
    pub rotation: Quat,
    /// Extra translation of the joint in its parent's frame, metres (the root's offset of a pose).
    pub offset: Vec3,
}

/// Everything [`write_skinned_glb`] writes, body frame (+Z up, metres).
#[derive(Clone, Copy, Debug)]
pub struct SkinnedMesh<'a> {
    /// Rest-pose vertex positions.
    pub positions: &'a [Vec3],
    /// Unit vertex normals.
    pub normals: &'a [Vec3],
    /// Counter-clockwise triangles.
    pub triangles: &'a [[u32; 3]],
    /// The skeleton.
    pub joints: &'a [SkinJoint],
    /// Up to four joint indices per vertex.
    pub skin_joints: &'a [[u8; 4]],
    /// Their weights, summing to 1.
    pub skin_weights: &'a [[f32; 4]],
    /// Part id per vertex.
    pub parts: &'a [u16],
    /// Linear RGB colour of each part id (index = id).
    pub part_colors: &'a [[f32; 3]],
}

struct Buffer {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Buffer {
    fn push(&mut self, bytes: Vec<u8>, target: u32, mut accessor: Value) -> usize {
        let offset = self.bin.len();
        self.views.push(json!({
            "buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target
        }));
        self.bin.extend_from_slice(&bytes);
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        accessor["bufferView"] = json!(self.views.len() - 1);
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }
}

fn floats(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// Writes `mesh` as a skinned binary glTF at `path` (via `<path>.partial`, renamed when complete).
/// Checks sizes, finiteness, joint order and indices first and writes nothing if they are wrong.
pub fn write_skinned_glb(path: &std::path::Path, mesh: &SkinnedMesh) -> Result<(), ExportError> {
    let n = mesh.positions.len();
    let bad = |why: String| Err(ExportError::invalid(path, why));
    if n == 0 || mesh.triangles.is_empty() || mesh.joints.is_empty() {
        return bad("a skinned glTF needs vertices, triangles and joints".into());
    }
    if [
        mesh.normals.len(),
        mesh.skin_joints.len(),
        mesh.skin_weights.len(),
        mesh.parts.len(),
    ]
    .iter()
    .any(|&len| len != n)
    {
        return bad("every per-vertex array must have one entry per position".into());
    }
    if mesh
        .positions
        .iter()
        .chain(mesh.normals)
        .any(|p| !p.is_finite())
    {
        return bad("a position or normal is not finite".into());
    }
    if mesh.triangles.iter().flatten().any(|&v| v as usize >= n) {
        return bad("a triangle indexes past the positions".into());
    }
    let joint_count = mesh.joints.len();
    if mesh
        .skin_joints
        .iter()
        .flatten()
        .any(|&j| usize::from(j) >= joint_count)
    {
        return bad("a vertex names a joint past the skeleton".into());
    }
    for (i, j) in mesh.joints.iter().enumerate() {
        if j.parent.is_some_and(|p| p >= i) {
            return bad(format!("joint {} comes before its parent", j.name));
        }
    }

    let converted: Vec<Vec3> = mesh.positions.iter().copied().map(body_to_gltf).collect();
    let (min, max) = converted.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let to_f64 = |v: Vec3| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
    let mut buffer = Buffer {
        bin: Vec::new(),
        views: Vec::new(),
        accessors: Vec::new(),
    };
    let position = buffer.push(
        floats(converted.iter().flat_map(|p| p.to_array())),
        TARGET_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_FLOAT, "count": n, "type": "VEC3",
                "min": to_f64(min), "max": to_f64(max) }),
    );
    let normal = buffer.push(
        floats(
            mesh.normals
                .iter()
                .flat_map(|&v| body_to_gltf(v.normalize_or(Vec3::Z)).to_array()),
        ),
        TARGET_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_FLOAT, "count": n, "type": "VEC3" }),
    );
    let joints = buffer.push(
        mesh.skin_joints.iter().flatten().copied().collect(),
        TARGET_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_UNSIGNED_BYTE, "count": n, "type": "VEC4" }),
    );
    let weights = buffer.push(
        floats(mesh.skin_weights.iter().flatten().copied()),
        TARGET_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_FLOAT, "count": n, "type": "VEC4" }),
    );
    let color_of = |part: u16| {
        mesh.part_colors
            .get(usize::from(part))
            .copied()
            .unwrap_or([0.5; 3])
    };
    let color = buffer.push(
        floats(mesh.parts.iter().flat_map(|&p| color_of(p))),
        TARGET_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_FLOAT, "count": n, "type": "VEC3" }),
    );
    let part = buffer.push(
        floats(mesh.parts.iter().map(|&p| f32::from(p))),
        TARGET_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_FLOAT, "count": n, "type": "SCALAR" }),
    );
    let indices = buffer.push(
        mesh.triangles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect(),
        TARGET_ELEMENT_ARRAY_BUFFER,
        json!({ "componentType": COMPONENT_UNSIGNED_INT, "count": mesh.triangles.len() * 3,
                "type": "SCALAR" }),
    );
    // Inverse bind matrices: each joint's bind transform is a pure translation to its rest position.
    let ibm = {
        let offset = buffer.bin.len();
        for j in mesh.joints {
            let m = glam::Mat4::from_translation(-body_to_gltf(j.rest_position));
            buffer.bin.extend(floats(m.to_cols_array()));
        }
        buffer.views.push(json!({
            "buffer": 0, "byteOffset": offset, "byteLength": joint_count * 64
        }));
        buffer.accessors.push(json!({
            "bufferView": buffer.views.len() - 1, "componentType": COMPONENT_FLOAT,
            "count": joint_count, "type": "MAT4"
        }));
        buffer.accessors.len() - 1
    };

    // C q C⁻¹, C the axis map of `body_to_gltf`.
    let axes = Quat::from_mat3(&glam::Mat3::from_cols(Vec3::Z, Vec3::X, Vec3::Y));
    let mut nodes = vec![json!({ "name": "body", "mesh": 0, "skin": 0 })];
    for (i, j) in mesh.joints.iter().enumerate() {
        let parent_rest = j
            .parent
            .map_or(Vec3::ZERO, |p| mesh.joints[p].rest_position);
        let translation = body_to_gltf(j.rest_position - parent_rest + j.offset);
        let q = (axes * j.rotation * axes.inverse()).normalize();
        let children: Vec<usize> = mesh
            .joints
            .iter()
            .enumerate()
            .filter(|(_, c)| c.parent == Some(i))
            .map(|(k, _)| k + 1)
            .collect();
        let mut node = json!({
            "name": j.name,
            "translation": translation.to_array(),
            "rotation": q.to_array(),
        });
        if !children.is_empty() {
            node["children"] = json!(children);
        }
        nodes.push(node);
    }
    let roots: Vec<usize> = mesh
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.parent.is_none())
        .map(|(k, _)| k + 1)
        .collect();
    let mut scene_nodes = vec![0];
    scene_nodes.extend(&roots);
    let document = json!({
        "asset": { "version": "2.0", "generator": concat!("bodyscan-export ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "nodes": scene_nodes }],
        "nodes": nodes,
        "skins": [{
            "joints": (1..=joint_count).collect::<Vec<_>>(),
            "inverseBindMatrices": ibm,
            "skeleton": roots[0],
        }],
        "meshes": [{ "name": "body", "primitives": [{
            "attributes": {
                "POSITION": position, "NORMAL": normal, "JOINTS_0": joints, "WEIGHTS_0": weights,
                "COLOR_0": color, "_PART": part
            },
            "indices": indices,
            "mode": 4
        }] }],
        "accessors": buffer.accessors,
        "bufferViews": buffer.views,
        "buffers": [{ "byteLength": buffer.bin.len() }]
    });
    write_glb_bytes(path, &document, buffer.bin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_two_joint_mesh_reads_back_with_its_skin_and_pose() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("skinned.glb");
        let positions = [Vec3::ZERO, Vec3::X, Vec3::Z];
        let joints = [
            SkinJoint {
                name: "root".into(),
                parent: None,
                rest_position: Vec3::ZERO,
                rotation: Quat::IDENTITY,
                offset: Vec3::ZERO,
            },
            SkinJoint {
                name: "tip".into(),
                parent: Some(0),
                rest_position: Vec3::Z,
                rotation: Quat::from_rotation_z(0.5),
                offset: Vec3::ZERO,
            },
        ];
        let mesh = SkinnedMesh {
            positions: &positions,
            normals: &[Vec3::Y; 3],
            triangles: &[[0, 1, 2]],
            joints: &joints,
            skin_joints: &[[0, 0, 0, 0], [0, 1, 0, 0], [1, 0, 0, 0]],
            skin_weights: &[
                [1.0, 0.0, 0.0, 0.0],
                [0.5, 0.5, 0.0, 0.0],
                [1.0, 0.0, 0.0, 0.0],
            ],
            parts: &[1, 2, 2],
            part_colors: &[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        };
        write_skinned_glb(&path, &mesh).unwrap();
        let (doc, buffers, _) = gltf::import(&path).unwrap();
        let skin = doc.skins().next().unwrap();
        assert_eq!(skin.joints().count(), 2);
        let tip = skin.joints().nth(1).unwrap();
        assert_eq!(tip.name(), Some("tip"));
        let (t, r, _) = tip.transform().decomposed();
        // One metre up in glTF is +Y; a turn about bodyscan's +Z is a turn about glTF's +Y.
        assert!((Vec3::from(t) - Vec3::Y).length() < 1e-6);
        let r = Quat::from_array(r);
        assert!((r.to_axis_angle().0 - Vec3::Y).length() < 1e-5);
        // Forward (+x) is glTF's +Z, left (+y) its +X.
        assert_eq!(body_to_gltf(Vec3::X), Vec3::Z);
        assert_eq!(body_to_gltf(Vec3::Y), Vec3::X);
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let weights: Vec<[f32; 4]> = reader.read_weights(0).unwrap().into_f32().collect();
        assert_eq!(weights[1], [0.5, 0.5, 0.0, 0.0]);
        let p: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        assert_eq!(p[2], [0.0, 1.0, 0.0]);
        assert_eq!(p[1], [0.0, 0.0, 1.0]);
        let bad = SkinnedMesh {
            skin_joints: &[[0, 0, 0, 0], [0, 7, 0, 0], [1, 0, 0, 0]],
            ..mesh
        };
        assert!(write_skinned_glb(&dir.path().join("bad.glb"), &bad).is_err());
    }
}
