//! Rays, triangle meshes and the simple solids scenes are made of. World frame: metres, +Z up.

use glam::{Affine3A, Quat, Vec3};

/// A ray in some frame (the caller says which; the world caster takes world-frame rays).
///
/// `direction` is unit length, so a hit's `t` is a distance in metres from `origin`. Only hits with
/// `t` in `(0, t_max]` count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point, metres.
    pub origin: Vec3,
    /// Unit direction.
    pub direction: Vec3,
    /// Farthest distance that counts as a hit, metres.
    pub t_max: f32,
}

impl Ray {
    /// A ray from `origin` along the unit vector `direction`, up to `t_max` metres.
    pub fn new(origin: Vec3, direction: Vec3, t_max: f32) -> Ray {
        debug_assert!(
            (direction.length() - 1.0).abs() < 1e-4,
            "ray direction must be unit length"
        );
        Ray {
            origin,
            direction,
            t_max,
        }
    }

    /// The point `t` metres along the ray.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.direction * t
    }
}

/// An axis-aligned box, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box: extending it by a point gives that point.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The smallest box around `points` (EMPTY for none).
    pub fn from_points(points: &[Vec3]) -> Aabb {
        points.iter().fold(Aabb::EMPTY, |b, &p| b.extended(p))
    }

    /// This box grown to contain `p`.
    pub fn extended(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The smallest box containing both.
    pub fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Centre point.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Edge lengths.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// Distance along `ray` at which it enters the box, or `None` if it misses the box within
    /// `[0, t_max]`. A ray starting inside returns `Some(0.0)`.
    #[inline]
    pub fn ray_entry(&self, ray: &Ray, inv_direction: Vec3) -> Option<f32> {
        let t1 = (self.min - ray.origin) * inv_direction;
        let t2 = (self.max - ray.origin) * inv_direction;
        let t_near = t1.min(t2).max_element().max(0.0);
        let t_far = t1.max(t2).min_element().min(ray.t_max);
        (t_near <= t_far).then_some(t_near)
    }
}

/// An indexed triangle mesh. Triangles wind counter-clockwise seen from outside (normals point out).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertex positions, metres.
    pub positions: Vec<Vec3>,
    /// Vertex indices, three per triangle.
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Appends `other` moved by `transform` (`self_from_other`).
    pub fn append(&mut self, other: &TriangleMesh, transform: &Affine3A) {
        let base = self.positions.len() as u32;
        self.positions.extend(
            other
                .positions
                .iter()
                .map(|&p| transform.transform_point3(p)),
        );
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }

    /// Bounding box of all vertices.
    pub fn bounds(&self) -> Aabb {
        Aabb::from_points(&self.positions)
    }

    /// An axis-aligned box centred on the origin with the given half extents, faces pointing out.
    pub fn cuboid(half_extents: Vec3) -> TriangleMesh {
        let h = half_extents;
        let positions = (0..8)
            .map(|i| {
                Vec3::new(
                    if i & 1 == 0 { -h.x } else { h.x },
                    if i & 2 == 0 { -h.y } else { h.y },
                    if i & 4 == 0 { -h.z } else { h.z },
                )
            })
            .collect();
        // Corner index bit 0 = +x, bit 1 = +y, bit 2 = +z.
        let quads = [
            [0, 2, 3, 1], // -z
            [4, 5, 7, 6], // +z
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        TriangleMesh {
            positions,
            triangles,
        }
    }

    /// A horizontal rectangle at z = 0 centred on the origin, normal +Z.
    pub fn floor_rectangle(size_x: f32, size_y: f32) -> TriangleMesh {
        let (hx, hy) = (size_x * 0.5, size_y * 0.5);
        TriangleMesh {
            positions: vec![
                Vec3::new(-hx, -hy, 0.0),
                Vec3::new(hx, -hy, 0.0),
                Vec3::new(hx, hy, 0.0),
                Vec3::new(-hx, hy, 0.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    /// A sphere of `radius` centred on the origin: an icosahedron subdivided `subdivisions` times with its
    /// vertices pushed onto the sphere (20·4ⁿ triangles).
    pub fn icosphere(radius: f32, subdivisions: u32) -> TriangleMesh {
        let phi = (1.0 + 5f32.sqrt()) * 0.5;
        let mut positions: Vec<Vec3> = [
            (-1.0, phi, 0.0),
            (1.0, phi, 0.0),
            (-1.0, -phi, 0.0),
            (1.0, -phi, 0.0),
            (0.0, -1.0, phi),
            (0.0, 1.0, phi),
            (0.0, -1.0, -phi),
            (0.0, 1.0, -phi),
            (phi, 0.0, -1.0),
            (phi, 0.0, 1.0),
            (-phi, 0.0, -1.0),
            (-phi, 0.0, 1.0),
        ]
        .iter()
        .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
        .collect();
        let mut triangles: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..subdivisions {
            let mut midpoints = std::collections::HashMap::new();
            let mut midpoint = |a: u32, b: u32, positions: &mut Vec<Vec3>| -> u32 {
                *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let p = ((positions[a as usize] + positions[b as usize]) * 0.5).normalize();
                    positions.push(p);
                    positions.len() as u32 - 1
                })
            };
            triangles = triangles
                .iter()
                .flat_map(|&[a, b, c]| {
                    let ab = midpoint(a, b, &mut positions);
                    let bc = midpoint(b, c, &mut positions);
                    let ca = midpoint(c, a, &mut positions);
                    [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
                })
                .collect();
        }
        for p in &mut positions {
            *p *= radius;
        }
        TriangleMesh {
            positions,
            triangles,
        }
    }
}

/// A rigid transform from yaw about +Z (radians) and a translation.
pub fn yaw_translation(yaw_rad: f32, translation: Vec3) -> Affine3A {
    Affine3A::from_rotation_translation(Quat::from_rotation_z(yaw_rad), translation)
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(angle_rad: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI {
        a + TAU
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive when faces wind outward.
    fn signed_volume(mesh: &TriangleMesh) -> f32 {
        mesh.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn cuboid_is_closed_and_outward() {
        let m = TriangleMesh::cuboid(Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(m.triangle_count(), 12);
        assert!((signed_volume(&m) - 48.0).abs() < 1e-4);
    }

    #[test]
    fn icosphere_volume_approaches_sphere() {
        let m = TriangleMesh::icosphere(2.0, 4);
        assert_eq!(m.triangle_count(), 20 * 256);
        let exact = 4.0 / 3.0 * std::f32::consts::PI * 8.0;
        let v = signed_volume(&m);
        assert!(v > 0.0 && (v - exact).abs() / exact < 0.01, "volume {v}");
    }

    #[test]
    fn wrap_angle_range() {
        use std::f32::consts::PI;
        assert!((wrap_angle(PI) - PI).abs() < 1e-6);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-6);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-5);
        assert!((wrap_angle(0.25) - 0.25).abs() < 1e-7);
    }
}
