//! Props (chairs, tables, shelves…) loaded from glTF 2.0 files (.gltf or .glb) as static triangles.

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};

use crate::geometry::TriangleMesh;

/// Why a prop file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum PropError {
    /// The file could not be read or is not valid glTF.
    #[error("cannot load glTF prop {path}: {source}")]
    Load {
        /// The file.
        path: PathBuf,
        /// What the glTF reader said.
        source: gltf::Error,
    },
    /// The file is glTF but holds no triangles bodyscan can cast against.
    #[error("glTF prop {path} has no triangle meshes (only TRIANGLES primitives with POSITION are used)")]
    NoTriangles {
        /// The file.
        path: PathBuf,
    },
    /// A primitive indexes past its vertices.
    #[error("glTF prop {path}: mesh {mesh} primitive {primitive} has index {index} but only {count} vertices")]
    BadIndex {
        /// The file.
        path: PathBuf,
        /// Mesh index in the file.
        mesh: usize,
        /// Primitive index in the mesh.
        primitive: usize,
        /// The offending index.
        index: u32,
        /// Vertices in the primitive.
        count: usize,
    },
}

/// Loads every triangle of the default scene (or of all scenes, when none is marked default) of a glTF
/// file, with node transforms applied and glTF's +Y-up axes turned into bodyscan's +Z-up:
/// (x, y, z)_glTF → (x, −z, y). Units stay metres, as glTF defines them.
pub fn load_gltf(path: &Path) -> Result<TriangleMesh, PropError> {
    let (doc, buffers, _images) = gltf::import(path).map_err(|source| PropError::Load {
        path: path.to_path_buf(),
        source,
    })?;
    let y_up_to_z_up = Mat4::from_cols_array(&[
        1.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, 0.0, //
        0.0, -1.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    ]);
    let mut mesh = TriangleMesh::default();
    let scenes: Vec<gltf::Scene> = match doc.default_scene() {
        Some(s) => vec![s],
        None => doc.scenes().collect(),
    };
    let mut stack: Vec<(gltf::Node, Mat4)> = scenes
        .iter()
        .flat_map(|s| s.nodes())
        .map(|n| (n, y_up_to_z_up))
        .collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(m) = node.mesh() {
            for prim in m.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let Some(pos) = reader.read_positions() else {
                    continue;
                };
                let base = mesh.positions.len() as u32;
                let local: Vec<Vec3> = pos.map(Vec3::from).collect();
                let count = local.len();
                mesh.positions
                    .extend(local.iter().map(|&p| world.transform_point3(p)));
                let indices: Vec<u32> = match reader.read_indices() {
                    Some(ix) => ix.into_u32().collect(),
                    None => (0..count as u32).collect(),
                };
                if let Some(&bad) = indices.iter().find(|&&i| i as usize >= count) {
                    return Err(PropError::BadIndex {
                        path: path.to_path_buf(),
                        mesh: m.index(),
                        primitive: prim.index(),
                        index: bad,
                        count,
                    });
                }
                // A mirroring transform (negative determinant) flips the winding; keep faces outward.
                let flip = world.determinant() < 0.0;
                mesh.triangles.extend(indices.chunks_exact(3).map(|c| {
                    if flip {
                        [c[0] + base, c[2] + base, c[1] + base]
                    } else {
                        [c[0] + base, c[1] + base, c[2] + base]
                    }
                }));
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    if mesh.triangles.is_empty() {
        return Err(PropError::NoTriangles {
            path: path.to_path_buf(),
        });
    }
    Ok(mesh)
}
