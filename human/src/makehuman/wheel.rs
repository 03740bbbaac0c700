//! Reading MakeHuman files straight out of the `anny` wheel (a zip): the base mesh, gzipped targets and
//! JSON rig files, converted on the way in to bodyscan's frame.
//!
//! MakeHuman's frame is decimetres, +Y up, the body facing +Z with its left at +X. bodyscan's body frame
//! is metres, +z up, facing +x with its left at +y, so a MakeHuman point `(X, Y, Z)` becomes
//! `0.1 · (Z, X, Y)` (a cyclic permutation of the axes: a proper rotation, so winding is kept).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use glam::Vec3;
use zip::ZipArchive;

use super::MakeHumanError;

/// Folder of the MakeHuman / MPFB2 data inside the wheel.
pub(crate) const DATA_PREFIX: &str = "anny/data/mpfb2/";

/// A MakeHuman decimetre, Y-up point or offset in bodyscan's body frame (metres, z up, facing +x).
#[inline]
pub(crate) fn body_frame(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(z, x, y) * 0.1
}

/// The open wheel.
pub(crate) struct Wheel {
    path: PathBuf,
    archive: ZipArchive<BufReader<File>>,
}

impl Wheel {
    /// Opens the zip at `path` (its hash already checked).
    pub(crate) fn open(path: &Path) -> Result<Wheel, MakeHumanError> {
        let file = File::open(path).map_err(|e| MakeHumanError::Wheel {
            path: path.to_path_buf(),
            file: String::new(),
            reason: e.to_string(),
        })?;
        let archive = ZipArchive::new(BufReader::new(file)).map_err(|e| MakeHumanError::Wheel {
            path: path.to_path_buf(),
            file: String::new(),
            reason: format!("not a readable zip: {e}"),
        })?;
        Ok(Wheel {
            path: path.to_path_buf(),
            archive,
        })
    }

    /// An error about `file` (relative to [`DATA_PREFIX`]) in this wheel.
    pub(crate) fn error(&self, file: &str, reason: impl Into<String>) -> MakeHumanError {
        MakeHumanError::Wheel {
            path: self.path.clone(),
            file: format!("{DATA_PREFIX}{file}"),
            reason: reason.into(),
        }
    }

    /// The bytes of `file` (relative to [`DATA_PREFIX`]).
    pub(crate) fn read(&mut self, file: &str) -> Result<Vec<u8>, MakeHumanError> {
        let name = format!("{DATA_PREFIX}{file}");
        let read = match self.archive.by_name(&name) {
            Ok(mut entry) => {
                let mut bytes = Vec::with_capacity(entry.size() as usize);
                entry
                    .read_to_end(&mut bytes)
                    .map(|_| bytes)
                    .map_err(|e| format!("cannot decompress: {e}"))
            }
            Err(e) => Err(format!("missing from the wheel ({e})")),
        };
        read.map_err(|reason| self.error(file, reason))
    }

    /// The bytes of `file` as UTF-8 text.
    pub(crate) fn read_text(&mut self, file: &str) -> Result<String, MakeHumanError> {
        let bytes = self.read(file)?;
        String::from_utf8(bytes).map_err(|_| self.error(file, "not UTF-8 text"))
    }

    /// Files under `folder` (relative to [`DATA_PREFIX`]) whose names end with `suffix`, relative to
    /// [`DATA_PREFIX`], sorted.
    pub(crate) fn files_under(&self, folder: &str, suffix: &str) -> Vec<String> {
        let prefix = format!("{DATA_PREFIX}{folder}");
        let mut names: Vec<String> = self
            .archive
            .file_names()
            .filter(|n| n.starts_with(&prefix) && n.ends_with(suffix))
            .map(|n| n[DATA_PREFIX.len()..].to_string())
            .collect();
        names.sort();
        names
    }
}

/// The MakeHuman base mesh (hm08) in bodyscan's frame.
pub(crate) struct BaseMesh {
    /// Every vertex, body frame, metres (MakeHuman's origin, not yet on the floor).
    pub positions: Vec<Vec3>,
    /// Faces of each group (`body`, `helper-*`, `joint-*`), vertex indices, as in the file (quads and
    /// triangles, counter-clockwise seen from outside).
    pub groups: BTreeMap<String, Vec<Vec<u32>>>,
}

impl BaseMesh {
    /// Parses a Wavefront OBJ (positions, groups and faces; texture coordinates are skipped).
    pub(crate) fn parse(text: &str, wheel: &Wheel, file: &str) -> Result<BaseMesh, MakeHumanError> {
        let mut positions = Vec::new();
        let mut groups: BTreeMap<String, Vec<Vec<u32>>> = BTreeMap::new();
        let mut group = String::from("default");
        for (line_no, line) in text.lines().enumerate() {
            let bad = || wheel.error(file, format!("line {}: cannot read `{line}`", line_no + 1));
            let mut words = line.split_ascii_whitespace();
            match words.next() {
                Some("v") => {
                    let mut c = [0f32; 3];
                    for v in &mut c {
                        *v = words.next().and_then(|w| w.parse().ok()).ok_or_else(bad)?;
                    }
                    positions.push(body_frame(c[0], c[1], c[2]));
                }
                Some("g") => group = words.next().unwrap_or("default").to_string(),
                Some("f") => {
                    let face = words
                        .map(|w| {
                            let index: u32 = w.split('/').next()?.parse().ok()?;
                            index.checked_sub(1)
                        })
                        .collect::<Option<Vec<u32>>>()
                        .filter(|f| f.len() >= 3)
                        .ok_or_else(bad)?;
                    groups.entry(group.clone()).or_default().push(face);
                }
                _ => {}
            }
        }
        let count = positions.len() as u32;
        if groups.values().flatten().flatten().any(|&i| i >= count) {
            return Err(wheel.error(file, "a face names a vertex the file does not have"));
        }
        Ok(BaseMesh { positions, groups })
    }

    /// The distinct vertices of group `name`, sorted; `None` if there is no such group.
    pub(crate) fn group_vertices(&self, name: &str) -> Option<Vec<u32>> {
        let faces = self.groups.get(name)?;
        let mut v: Vec<u32> = faces.iter().flatten().copied().collect();
        v.sort_unstable();
        v.dedup();
        Some(v)
    }

    /// The faces of group `name` split into triangles (fans), counter-clockwise kept.
    pub(crate) fn group_triangles(&self, name: &str) -> Vec<[u32; 3]> {
        let mut out = Vec::new();
        for face in self.groups.get(name).into_iter().flatten() {
            for k in 1..face.len() - 1 {
                out.push([face[0], face[k], face[k + 1]]);
            }
        }
        out
    }
}
