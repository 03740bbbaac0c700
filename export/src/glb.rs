//! Binary glTF 2.0 (`.glb`) dumps of triangle soups, for looking at posed bodies and scenes in
//! any glTF viewer.
//!
//! Written by hand rather than with `gltf-json`: a GLB is a 12-byte header, one JSON chunk and
//! one binary chunk, and the JSON here has a fixed shape, so a dependency would add build time
//! and no safety.
//!
//! Axes: bodyscan's world is +Z up, metres; glTF is +Y up, metres. A point (x, y, z) is written
//! as (x, z, −y), a rotation of −90° about +X, so triangle winding (front faces) is kept.

use std::io::Write;
use std::path::Path;

use serde_json::json;

use crate::ExportError;

const GLB_MAGIC: &[u8; 4] = b"glTF";
const GLB_VERSION: u32 = 2;
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;
const COMPONENT_FLOAT: u32 = 5126;
const COMPONENT_UNSIGNED_INT: u32 = 5125;
const TARGET_ARRAY_BUFFER: u32 = 34962;
const TARGET_ELEMENT_ARRAY_BUFFER: u32 = 34963;
const MODE_TRIANGLES: u32 = 4;

/// bodyscan world (+Z up) → glTF (+Y up).
pub fn world_to_gltf(p: glam::Vec3) -> glam::Vec3 {
    glam::Vec3::new(p.x, p.z, -p.y)
}

/// Rounds `n` up to a multiple of 4 (GLB chunks and buffer views are 4-byte aligned).
fn padded(n: usize) -> usize {
    n.div_ceil(4) * 4
}

/// Writes a binary glTF (.glb) of a triangle soup given in bodyscan's world frame (+Z up,
/// metres); the glTF gets glTF's own axes (+Y up): (x, y, z) → (x, z, −y). One mesh, one
/// primitive, `POSITION` (with the min/max glTF requires) and `u32` indices, counter-clockwise
/// front faces as given.
///
/// Writes `<path>.partial` and renames it, so `path` is never half-written. Fails without
/// writing for an empty mesh, a non-finite position or an index past the positions.
pub fn write_glb(
    path: &Path,
    positions: &[glam::Vec3],
    triangles: &[[u32; 3]],
) -> Result<(), ExportError> {
    if positions.is_empty() || triangles.is_empty() {
        // glTF accessors must have count ≥ 1.
        return Err(ExportError::invalid(
            path,
            "a glTF mesh needs at least one triangle",
        ));
    }
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(ExportError::invalid(
            path,
            format!("position {i} is not finite"),
        ));
    }
    let n = positions.len();
    if let Some(t) = triangles
        .iter()
        .position(|t| t.iter().any(|&v| v as usize >= n))
    {
        return Err(ExportError::invalid(
            path,
            format!(
                "triangle {t} {:?} indexes past the {n} positions",
                triangles[t]
            ),
        ));
    }

    let converted: Vec<glam::Vec3> = positions.iter().copied().map(world_to_gltf).collect();
    let (min, max) = converted.iter().fold(
        (
            glam::Vec3::splat(f32::INFINITY),
            glam::Vec3::splat(f32::NEG_INFINITY),
        ),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );

    let positions_len = n * 12;
    let indices_len = triangles.len() * 12;
    let bin_len = positions_len + indices_len; // both multiples of 4
    if u32::try_from(bin_len).is_err() {
        return Err(ExportError::invalid(
            path,
            "mesh too large for one GLB (4 GiB)",
        ));
    }

    // f32 → f64 is exact, so min/max match the stored floats bit for bit, as glTF requires.
    let to_f64 = |v: glam::Vec3| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
    let document = json!({
        "asset": { "version": "2.0", "generator": concat!("bodyscan-export ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{
            "attributes": { "POSITION": 0 },
            "indices": 1,
            "mode": MODE_TRIANGLES
        }] }],
        "accessors": [
            {
                "bufferView": 0, "componentType": COMPONENT_FLOAT, "count": n, "type": "VEC3",
                "min": to_f64(min), "max": to_f64(max)
            },
            {
                "bufferView": 1, "componentType": COMPONENT_UNSIGNED_INT,
                "count": triangles.len() * 3, "type": "SCALAR"
            }
        ],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": positions_len, "target": TARGET_ARRAY_BUFFER },
            { "buffer": 0, "byteOffset": positions_len, "byteLength": indices_len,
              "target": TARGET_ELEMENT_ARRAY_BUFFER }
        ],
        "buffers": [{ "byteLength": bin_len }]
    });
    let mut bin = Vec::with_capacity(bin_len);
    for p in &converted {
        for c in p.to_array() {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in triangles {
        for v in t {
            bin.extend_from_slice(&v.to_le_bytes());
        }
    }
    debug_assert_eq!(bin.len(), bin_len);
    write_glb_bytes(path, &document, bin)
}

/// Writes a GLB of `document` (JSON chunk) and `bin` (binary chunk, already 4-byte padded where its
/// views need it) to `<path>.partial`, then renames it to `path`.
pub(crate) fn write_glb_bytes(
    path: &Path,
    document: &serde_json::Value,
    mut bin: Vec<u8>,
) -> Result<(), ExportError> {
    let mut json_bytes = serde_json::to_vec(document).map_err(|source| ExportError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    // The JSON chunk is padded with spaces, the binary chunk with zeros (glTF 2.0 §4.4.3).
    json_bytes.resize(padded(json_bytes.len()), b' ');
    bin.resize(padded(bin.len()), 0);
    let too_big = || ExportError::invalid(path, "mesh too large for one GLB (4 GiB)");
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let total_u32 = u32::try_from(total).map_err(|_| too_big())?;
    let json_len_u32 = u32::try_from(json_bytes.len()).map_err(|_| too_big())?;
    let bin_len_u32 = u32::try_from(bin.len()).map_err(|_| too_big())?;

    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(GLB_MAGIC);
    out.extend_from_slice(&GLB_VERSION.to_le_bytes());
    out.extend_from_slice(&total_u32.to_le_bytes());
    out.extend_from_slice(&json_len_u32.to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&bin_len_u32.to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin);
    debug_assert_eq!(out.len(), total);

    let mut partial = path.as_os_str().to_os_string();
    partial.push(".partial");
    let partial = std::path::PathBuf::from(partial);
    let write = || -> std::io::Result<()> {
        let mut file = std::fs::File::create(&partial)?;
        file.write_all(&out)?;
        file.sync_all()
    };
    write().map_err(|e| ExportError::io(&partial, "write", e))?;
    std::fs::rename(&partial, path).map_err(|e| ExportError::io(path, "rename", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_conversion_maps_up_to_up() {
        assert_eq!(world_to_gltf(glam::Vec3::Z), glam::Vec3::Y);
        assert_eq!(world_to_gltf(glam::Vec3::X), glam::Vec3::X);
        assert_eq!(world_to_gltf(glam::Vec3::Y), -glam::Vec3::Z);
    }

    #[test]
    fn conversion_is_a_proper_rotation() {
        // det = +1 keeps counter-clockwise front faces counter-clockwise.
        let m = glam::Mat3::from_cols(
            world_to_gltf(glam::Vec3::X),
            world_to_gltf(glam::Vec3::Y),
            world_to_gltf(glam::Vec3::Z),
        );
        assert_eq!(m.determinant(), 1.0);
    }

    #[test]
    fn bad_meshes_are_rejected_before_writing() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("bad.glb");
        let p = [glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y];
        assert!(matches!(
            write_glb(&path, &p, &[[0, 1, 3]]),
            Err(ExportError::InvalidInput { .. })
        ));
        assert!(matches!(
            write_glb(&path, &p, &[]),
            Err(ExportError::InvalidInput { .. })
        ));
        let nan = [glam::Vec3::NAN, glam::Vec3::X, glam::Vec3::Y];
        assert!(matches!(
            write_glb(&path, &nan, &[[0, 1, 2]]),
            Err(ExportError::InvalidInput { .. })
        ));
        assert!(!path.exists());
    }
}
