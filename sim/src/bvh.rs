//! A bounding volume hierarchy over one triangle mesh: build once, answer closest-hit queries.
//!
//! Wraps obvhs' compressed wide BVH (CWBVH, 8-wide). The BVH owns a copy of the triangles in its own
//! leaf order (so a leaf's triangles sit next to each other in memory) plus the map back to the caller's
//! triangle indices; the caller keeps per-triangle attributes (material, body part) in its own order.

use std::time::Duration;

use glam::{Vec3, Vec3A};
use obvhs::{
    cwbvh::{builder::build_cwbvh_from_tris, CwBvh},
    ray::RayHit,
    triangle::Triangle,
    BvhBuildParams,
};

use crate::geometry::{Aabb, Ray};

/// How much effort to put into building: better trees trace faster but build slower.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildQuality {
    /// For geometry rebuilt often (a person posed for each time window).
    Fast,
    /// For geometry built once (the static world).
    High,
}

/// The closest triangle a ray hits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshHit {
    /// Distance along the ray, metres (the ray direction is unit length).
    pub t: f32,
    /// Index of the triangle in the mesh the BVH was built from.
    pub triangle: u32,
    /// Unit geometric normal of that triangle (winding order: counter-clockwise = front).
    pub normal: Vec3,
}

/// A BVH over a triangle mesh.
pub struct MeshBvh {
    bvh: CwBvh,
    /// Triangles in BVH primitive order.
    triangles: Vec<Triangle>,
    /// `mesh_index[i]` = index in the original mesh of `triangles[i]`.
    mesh_index: Vec<u32>,
    bounds: Aabb,
}

impl MeshBvh {
    /// Builds over `triangles` indexing into `positions`. An empty mesh gives a BVH that never hits.
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]], quality: BuildQuality) -> MeshBvh {
        let tris: Vec<Triangle> = triangles
            .iter()
            .map(|t| {
                let [v0, v1, v2] = t.map(|i| Vec3A::from(positions[i as usize]));
                Triangle { v0, v1, v2 }
            })
            .collect();
        let bounds = Aabb::from_points(positions);
        if tris.is_empty() {
            return MeshBvh {
                bvh: CwBvh::default(),
                triangles: tris,
                mesh_index: Vec::new(),
                bounds,
            };
        }
        let params = match quality {
            BuildQuality::Fast => BvhBuildParams::very_fast_build(),
            BuildQuality::High => BvhBuildParams::medium_build(),
        };
        let bvh = build_cwbvh_from_tris(&tris, params, &mut Duration::default());
        let ordered = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let mesh_index = bvh.primitive_indices.clone();
        MeshBvh {
            bvh,
            triangles: ordered,
            mesh_index,
            bounds,
        }
    }

    /// Bounding box of the mesh, metres.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// The closest hit with `t` in `(0, ray.t_max]`, if any.
    #[inline]
    pub fn cast(&self, ray: &Ray) -> Option<MeshHit> {
        if self.triangles.is_empty() {
            return None;
        }
        let query = obvhs::ray::Ray::new(
            Vec3A::from(ray.origin),
            Vec3A::from(ray.direction),
            0.0,
            ray.t_max,
        );
        let mut hit = RayHit::none();
        let triangles = &self.triangles;
        if !self.bvh.ray_traverse(query, &mut hit, |r, id| {
            let t = triangles[id].intersect(r);
            // Zero-distance hits are the ray's own start surface, not a return.
            if t > 0.0 {
                t
            } else {
                f32::INFINITY
            }
        }) {
            return None;
        }
        let id = hit.primitive_id as usize;
        Some(MeshHit {
            t: hit.t,
            triangle: self.mesh_index[id],
            normal: Vec3::from(triangles[id].compute_normal()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::TriangleMesh;
    use glam::Affine3A;

    fn assert_close(a: f32, b: f32, tol: f32) {
        assert!((a - b).abs() <= tol, "{a} vs {b} (tolerance {tol})");
    }

    #[test]
    fn sphere_distances_match_closed_form() {
        // A ray from outside a convex polyhedron enters it once, through a face that faces the ray's origin:
        // aimed at such a face's centroid it hits at |centroid − origin|. (A subdivided icosphere is convex
        // only to ~0.1 mm — its edges are not all the hull's — so a neighbour may shadow a centroid by that.)
        let r = 1.5;
        let mesh = TriangleMesh::icosphere(r, 3);
        let centre = Vec3::new(4.0, -2.0, 1.0);
        let mut world = TriangleMesh::default();
        world.append(&mesh, &Affine3A::from_translation(centre));
        let bvh = MeshBvh::build(&world.positions, &world.triangles, BuildQuality::High);
        let origin = centre + Vec3::new(-3.0, 1.0, 0.5);
        let (mut front_faces, mut exact) = (0, 0);
        for (i, t) in world.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|v| world.positions[v as usize]);
            let centroid = (a + b + c) / 3.0;
            let normal = (b - a).cross(c - a);
            if normal.dot(centroid - origin) >= -1e-3 * normal.length() {
                continue;
            }
            front_faces += 1;
            let dir = (centroid - origin).normalize();
            let hit = bvh
                .cast(&Ray::new(origin, dir, 100.0))
                .expect("ray aimed at a front face");
            // The plane's closed form for this exact (f32) ray, evaluated in f64.
            let (a64, o64, d64) = (a.as_dvec3(), origin.as_dvec3(), dir.as_dvec3());
            let n64 = (b.as_dvec3() - a64).cross(c.as_dvec3() - a64);
            let expected = (n64.dot(a64 - o64) / n64.dot(d64)) as f32;
            assert!(
                hit.t <= expected + 1e-5 && hit.t >= expected - 2e-4,
                "{} vs {expected}",
                hit.t
            );
            exact += usize::from(
                hit.triangle as usize == i && (hit.t - expected).abs() <= 1e-5 * expected,
            );
            // Every hit lies between the inscribed polyhedron and the sphere.
            let d = (origin + dir * hit.t - centre).length();
            assert!(d <= r + 1e-5 && d >= r * 0.98, "hit radius {d}");
        }
        assert!(front_faces > 200, "{front_faces} front faces");
        assert!(
            exact * 10 >= front_faces * 9,
            "{exact} of {front_faces} exact"
        );
        // Straight at the centre: through a face, the distance is bounded by the closed forms for the
        // sphere and for its inscribed polyhedron.
        let dir = (centre - origin).normalize();
        let hit = bvh.cast(&Ray::new(origin, dir, 100.0)).expect("hit");
        let l = (centre - origin).length();
        assert!(hit.t >= l - r - 1e-5 && hit.t <= l - r * 0.98);
    }

    #[test]
    fn box_and_plane_distances_match_closed_form() {
        let mut world = TriangleMesh::default();
        world.append(
            &TriangleMesh::cuboid(Vec3::new(0.5, 1.0, 2.0)),
            &Affine3A::from_translation(Vec3::new(10.0, 0.0, 2.0)),
        );
        world.append(
            &TriangleMesh::floor_rectangle(100.0, 100.0),
            &Affine3A::IDENTITY,
        );
        let bvh = MeshBvh::build(&world.positions, &world.triangles, BuildQuality::High);
        let origin = Vec3::new(0.0, 0.0, 1.35);
        // Horizontal ray at the box's -x face (x = 9.5).
        for (y, z) in [(0.0, 1.35), (0.7, 0.2), (-0.9, 3.9)] {
            let target = Vec3::new(9.5, y, z);
            let dir = (target - origin).normalize();
            let hit = bvh.cast(&Ray::new(origin, dir, 100.0)).expect("box hit");
            assert_close(hit.t, (target - origin).length(), 1e-5);
            assert_close(hit.normal.x, -1.0, 1e-6);
        }
        // Downward rays hit the floor at h / sin(depression).
        for depression_deg in [5.0f32, 10.67, 30.67, 89.0] {
            let e = depression_deg.to_radians();
            let dir = Vec3::new(-e.cos(), 0.0, -e.sin());
            let hit = bvh.cast(&Ray::new(origin, dir, 100.0)).expect("floor hit");
            assert_close(hit.t, 1.35 / e.sin(), 1e-5 * hit.t.max(1.0));
            assert_close(hit.normal.z, 1.0, 1e-6);
        }
        // Upward ray: nothing above.
        assert!(bvh
            .cast(&Ray::new(origin, Vec3::new(-1.0, 0.0, 0.0), 100.0))
            .is_none());
        // t_max cuts off hits beyond it.
        let dir = Vec3::new(1.0, 0.0, 0.0);
        assert!(bvh.cast(&Ray::new(origin, dir, 9.0)).is_none());
        assert!(bvh.cast(&Ray::new(origin, dir, 9.6)).is_some());
    }

    #[test]
    fn every_ray_from_inside_a_closed_mesh_hits() {
        let mesh = TriangleMesh::icosphere(1.0, 2);
        let bvh = MeshBvh::build(&mesh.positions, &mesh.triangles, BuildQuality::Fast);
        let origin = Vec3::new(0.1, -0.05, 0.2);
        let mut misses = 0;
        for i in 0..2000 {
            // Fibonacci sphere directions.
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
            let a = i as f32 * 2.399_963;
            let s = (1.0 - z * z).sqrt();
            let dir = Vec3::new(s * a.cos(), s * a.sin(), z);
            if bvh.cast(&Ray::new(origin, dir, 10.0)).is_none() {
                misses += 1;
            }
        }
        assert_eq!(misses, 0);
    }

    #[test]
    fn empty_mesh_never_hits() {
        let bvh = MeshBvh::build(&[], &[], BuildQuality::Fast);
        assert!(bvh.cast(&Ray::new(Vec3::ZERO, Vec3::X, 10.0)).is_none());
    }
}
