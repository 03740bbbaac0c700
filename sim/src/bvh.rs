//! Bounding volume hierarchies over triangle meshes, answering closest-hit queries.
//!
//! - [`MeshBvh`]: obvhs' compressed wide BVH (CWBVH, 8-wide), built once for geometry that never moves.
//! - [`RefitBvh`] + [`PosedBvh`]: for a mesh whose vertices move but whose triangles stay the same (a
//!   skinned body). The tree (also a CWBVH) is built once on a reference shape; each new shape only
//!   recomputes the boxes bottom-up (a refit), far cheaper than a rebuild, and the tree stays tight
//!   because posing moves neighbouring triangles together.
//!
//! Each BVH owns a copy of the triangles in its own leaf order (so a leaf's triangles sit next to each other
//! in memory) plus the map back to the caller's triangle indices; the caller keeps per-triangle attributes
//! (material, body part) in its own order.

use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use glam::{Vec3, Vec3A, Vec4};
use obvhs::{
    aabb::Aabb as ObAabb,
    cwbvh::{builder::build_cwbvh_from_tris, node::CwBvhNode, CwBvh},
    ray::RayHit,
    triangle::Triangle,
    BvhBuildParams,
};

use crate::fan::FanCaster;
use crate::geometry::{Aabb, Ray};
use crate::packet::{self, Packet, Primitives, LANES};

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
    /// `normals[i]`: the unit normal of `triangles[i]` (the mesh does not move, so each hit need not
    /// compute it anew).
    normals: Vec<Vec3>,
    bounds: Aabb,
}

impl MeshBvh {
    /// Builds over `triangles` indexing into `positions`. An empty mesh gives a BVH that never hits.
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]], quality: BuildQuality) -> MeshBvh {
        let tris = obvhs_triangles(positions, triangles);
        let bounds = Aabb::from_points(positions);
        if tris.is_empty() {
            return MeshBvh {
                bvh: CwBvh::default(),
                triangles: tris,
                mesh_index: Vec::new(),
                normals: Vec::new(),
                bounds,
            };
        }
        let params = match quality {
            BuildQuality::Fast => BvhBuildParams::very_fast_build(),
            BuildQuality::High => BvhBuildParams::medium_build(),
        };
        let bvh = build_cwbvh_from_tris(&tris, params, &mut Duration::default());
        let ordered: Vec<Triangle> = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let normals = ordered
            .iter()
            .map(|t| Vec3::from(t.compute_normal()))
            .collect();
        let mesh_index = bvh.primitive_indices.clone();
        MeshBvh {
            bvh,
            triangles: ordered,
            mesh_index,
            normals,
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
        let mut hit = RayHit::none();
        if !self
            .bvh
            .ray_traverse(query(ray), &mut hit, intersector(&self.triangles))
        {
            return None;
        }
        let (id, t) = (hit.primitive_id as usize, hit.t);
        Some(MeshHit {
            t,
            triangle: self.mesh_index[id],
            normal: self.normals[id],
        })
    }

    /// [`MeshBvh::cast`] of many rays at once, in packets (bit for bit the same hits, see
    /// [`crate::packet`]): `found(i, hit)` for each ray `rays[i]` that hits, in no set order. Rays next to
    /// each other in `rays` should be close in direction; that is what makes packets pay.
    pub fn cast_each(&self, rays: &[Ray], mut found: impl FnMut(usize, MeshHit)) {
        if self.triangles.is_empty() {
            return;
        }
        cast_packets(
            &self.bvh,
            rays,
            &SoupTriangles(&self.triangles),
            |key, slot, t| {
                let id = slot as usize;
                found(
                    key,
                    MeshHit {
                        t,
                        triangle: self.mesh_index[id],
                        normal: self.normals[id],
                    },
                )
            },
        );
    }
}

/// Cuts `rays` into packets of consecutive rays of one direction octant (a new packet after [`LANES`] rays
/// or where the octant changes), traverses each, and hands each ray's closest hit to `found(i, slot, t)`
/// (`i` indexes `rays`).
#[inline]
fn cast_packets(
    bvh: &CwBvh,
    rays: &[Ray],
    primitives: &impl Primitives,
    mut found: impl FnMut(usize, u32, f32),
) {
    let mut packet = Packet::new();
    let mut flush = |packet: &mut Packet, first: usize| {
        packet::traverse(bvh, packet, primitives);
        for lane in 0..LANES {
            if packet.lanes & (1 << lane) != 0 && packet.hits[lane] != u32::MAX {
                found(first + lane, packet.hits[lane], packet.rays[lane].tmax);
            }
        }
        packet.lanes = 0;
    };
    let (mut first, mut octant) = (0, 0);
    for (i, ray) in rays.iter().enumerate() {
        let query = query(ray);
        let o = packet::octant(query.direction);
        if packet.lanes != 0 && (o != octant || i - first == LANES) {
            flush(&mut packet, first);
        }
        if packet.lanes == 0 {
            (first, octant) = (i, o);
        }
        packet.set(i - first, query);
    }
    if packet.lanes != 0 {
        flush(&mut packet, first);
    }
}

/// A static mesh's triangles, stored whole in BVH order.
struct SoupTriangles<'a>(&'a [Triangle]);

impl Primitives for SoupTriangles<'_> {
    #[inline(always)]
    fn triangle(&self, slot: usize) -> Triangle {
        self.0[slot]
    }
}

/// A posed mesh's triangles: corner indices in BVH order into the skinned vertices.
struct IndexedTriangles<'a> {
    vertices: &'a [Vec3A],
    ordered: &'a [[u32; 3]],
}

impl Primitives for IndexedTriangles<'_> {
    #[inline(always)]
    fn triangle(&self, slot: usize) -> Triangle {
        let (v0, v1, v2) = corners(self.vertices, &self.ordered[slot]);
        Triangle { v0, v1, v2 }
    }

    #[inline(always)]
    fn prefetch(&self, slots: std::ops::Range<usize>) {
        if slots.end <= self.ordered.len() && !slots.is_empty() {
            prefetch_lines(&self.ordered[slots]);
        }
    }
}

/// Asks the processor to fetch every cache line of `data`.
#[inline(always)]
fn prefetch_lines<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let start = data.as_ptr().cast::<i8>();
        let bytes = std::mem::size_of_val(data);
        // The first line, then the start of each later line the data reaches.
        let mut offset = 0;
        while offset < bytes {
            // SAFETY: a prefetch never faults and changes nothing a program can see; the address is
            // within `data`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(offset)) };
            offset += 64 - (start.wrapping_add(offset) as usize & 63);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// The triangles of an indexed mesh as obvhs takes them.
fn obvhs_triangles(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Triangle> {
    triangles
        .iter()
        .map(|t| {
            let [v0, v1, v2] = t.map(|i| Vec3A::from(positions[i as usize]));
            Triangle { v0, v1, v2 }
        })
        .collect()
}

/// `ray` as obvhs takes it.
#[inline(always)]
pub(crate) fn query(ray: &Ray) -> obvhs::ray::Ray {
    obvhs::ray::Ray::new(
        Vec3A::from(ray.origin),
        Vec3A::from(ray.direction),
        0.0,
        ray.t_max,
    )
}

/// The per-triangle test of a traversal. Zero-distance hits are skipped: a ray's own start surface is not
/// a return.
#[inline(always)]
fn intersector(triangles: &[Triangle]) -> impl Fn(&obvhs::ray::Ray, usize) -> f32 + '_ {
    move |r, id| surface_hit(&triangles[id], r)
}

/// [`intersect`] with the casts' rule that a zero distance is no hit: a ray's own start surface is not a
/// return.
#[inline(always)]
pub(crate) fn surface_hit(triangle: &Triangle, ray: &obvhs::ray::Ray) -> f32 {
    let t = intersect(triangle, ray);
    if t > 0.0 {
        t
    } else {
        f32::INFINITY
    }
}

/// Distance along `ray` to `triangle`, `f32::INFINITY` for a miss: obvhs' `Triangle::intersect` (Möller
/// and Trumbore's test), the same operations in the same order and so the same bits, except that a ray
/// that passes on the far side of one of the first two edges is told apart before the division. That is
/// most triangles a traversal tests, and the division's latency had been a quarter of a triangle test.
///
/// The barycentric `u = r·e2 / det` has the sign of `r·e2` times the sign of `det` (so has `1 / det`,
/// zeros and infinities included); a negative one is a miss there too. Only a NaN `r·e2` could differ,
/// which finite vertices and rays never make.
#[inline(always)]
fn intersect(triangle: &Triangle, ray: &obvhs::ray::Ray) -> f32 {
    let e1 = triangle.v0 - triangle.v1;
    let e2 = triangle.v2 - triangle.v0;
    let n = e1.cross(e2);
    let c = triangle.v0 - ray.origin;
    let r = ray.direction.cross(c);
    let det = n.dot(ray.direction);
    let (r_e2, r_e1) = (r.dot(e2), r.dot(e1));
    let sign = det.to_bits() & 0x8000_0000;
    if ((r_e2.to_bits() ^ sign) | (r_e1.to_bits() ^ sign)) & 0x8000_0000 != 0 {
        return f32::INFINITY;
    }
    let inv_det = 1.0 / det;
    let u = r_e2 * inv_det;
    let v = r_e1 * inv_det;
    let w = 1.0 - u - v;
    // A negative zero counts as outside, as obvhs has it.
    let outside = (u.to_bits() | v.to_bits() | w.to_bits()) & 0x8000_0000 != 0;
    if inv_det != 0.0 && !outside {
        let t = n.dot(c) * inv_det;
        if t >= ray.tmin && t <= ray.tmax {
            return t;
        }
    }
    f32::INFINITY
}

/// The tree of a deformable mesh, built once on a reference shape (e.g. a body at rest). Cheap to share:
/// every pose of the mesh refits a copy of its boxes with [`RefitBvh::fit`].
///
/// The tree is obvhs' CWBVH; a refit keeps its topology and recomputes, children first, each node's exact
/// box and the 8-bit quantised boxes of its children, the way obvhs quantises them when it builds.
#[derive(Clone)]
pub struct RefitBvh {
    bvh: CwBvh,
    /// Vertex indices of each primitive slot's triangle (BVH order).
    ordered: Vec<[u32; 3]>,
    /// `mesh_index[slot]` = index in the caller's triangle list.
    mesh_index: Vec<u32>,
    vertex_count: usize,
    /// Whether every vertex is a corner of some triangle (then a shape's bounds are its vertices' box).
    every_vertex_a_corner: bool,
}

impl RefitBvh {
    /// Builds the tree over `triangles` (indices into `positions`, the reference shape).
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> RefitBvh {
        let tris = obvhs_triangles(positions, triangles);
        if tris.is_empty() {
            return RefitBvh {
                bvh: CwBvh::default(),
                ordered: Vec::new(),
                mesh_index: Vec::new(),
                vertex_count: positions.len(),
                every_vertex_a_corner: false,
            };
        }
        // No spatial splits: a refit needs each triangle in exactly one leaf.
        let params = BvhBuildParams {
            pre_split: false,
            ..BvhBuildParams::medium_build()
        };
        let bvh = build_cwbvh_from_tris(&tris, params, &mut Duration::default());
        let mesh_index = bvh.primitive_indices.clone();
        let ordered = mesh_index.iter().map(|&i| triangles[i as usize]).collect();
        let mut corner = vec![false; positions.len()];
        for t in triangles {
            for &i in t {
                corner[i as usize] = true;
            }
        }
        RefitBvh {
            bvh,
            ordered,
            mesh_index,
            vertex_count: positions.len(),
            every_vertex_a_corner: corner.iter().all(|&c| c),
        }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.ordered.len()
    }

    /// The tree refitted to a new shape: `positions` holds every vertex of the mesh, same order and count
    /// as the reference shape.
    pub fn fit(self: &Arc<Self>, positions: &[Vec3]) -> PosedBvh {
        self.fit_with(None, |vertices| {
            vertices.extend(positions.iter().map(|&p| Vec3A::from(p)))
        })
    }

    /// The tree refitted to the shape `shape` writes into the (empty) vertex buffer it is handed: every
    /// vertex of the mesh, same order and count as the reference shape. The buffers are those of `spare`
    /// (an earlier fit of any mesh) when given, to spare the allocations: a posed body is a megabyte, and
    /// fresh memory costs page faults.
    pub fn fit_with(
        self: &Arc<Self>,
        spare: Option<PosedBvh>,
        shape: impl FnOnce(&mut Vec<Vec3A>),
    ) -> PosedBvh {
        let posed = self.shape_with(spare, shape);
        posed.refit();
        posed
    }

    /// [`RefitBvh::fit_with`] without the refit: the shape and its bounds only, for casting fans
    /// ([`PosedBvh::cast_fan`]). [`PosedBvh::refit`] makes it a tree to walk.
    pub fn shape_with(
        self: &Arc<Self>,
        spare: Option<PosedBvh>,
        shape: impl FnOnce(&mut Vec<Vec3A>),
    ) -> PosedBvh {
        let (mut vertices, buffers) = match spare {
            Some(s) => {
                let mut buffers = s.spare.into_inner().unwrap_or_else(|e| e.into_inner());
                if let Some(tree) = s.tree.into_inner() {
                    buffers.nodes = tree.nodes;
                }
                (s.vertices, buffers)
            }
            None => (Vec::new(), FitBuffers::default()),
        };
        vertices.clear();
        shape(&mut vertices);
        assert_eq!(
            vertices.len(),
            self.vertex_count,
            "a refit needs the mesh's own vertices"
        );
        // The box of every triangle's corners, which a refit's root box is, bit for bit: min and max are
        // exact.
        let empty = (Vec3A::from(Aabb::EMPTY.min), Vec3A::from(Aabb::EMPTY.max));
        let (lo, hi) = if self.every_vertex_a_corner || self.ordered.is_empty() {
            vertices
                .iter()
                .fold(empty, |(lo, hi), &v| (lo.min(v), hi.max(v)))
        } else {
            self.ordered.iter().fold(empty, |(lo, hi), t| {
                let (a, b, c) = corners(&vertices, t);
                (lo.min(a).min(b).min(c), hi.max(a).max(b).max(c))
            })
        };
        let bounds = Aabb {
            min: lo.into(),
            max: hi.into(),
        };
        PosedBvh {
            tree: OnceLock::new(),
            spare: Mutex::new(buffers),
            vertices,
            template: Arc::clone(self),
            bounds,
        }
    }
}

/// A triangle's three corners, from the vertices of a shape of a [`RefitBvh`]'s mesh. Written out rather
/// than `[u32; 3]::map`, which the compiler leaves as a call in these loops (a tenth of a training sample's
/// time went to it), and without bounds checks, which were a third of a refit's instructions.
///
/// Only for `t` from a [`RefitBvh`]'s `ordered` and `vertices` of its `vertex_count`: its build indexed
/// the reference shape with every corner (so each is below `vertex_count`), and a fit refuses a shape of
/// another size.
#[inline(always)]
pub(crate) fn corners(vertices: &[Vec3A], t: &[u32; 3]) -> (Vec3A, Vec3A, Vec3A) {
    debug_assert!(t.iter().all(|&i| (i as usize) < vertices.len()));
    // SAFETY: every index is below `vertices.len()`, as the conditions above guarantee.
    unsafe {
        (
            *vertices.get_unchecked(t[0] as usize),
            *vertices.get_unchecked(t[1] as usize),
            *vertices.get_unchecked(t[2] as usize),
        )
    }
}

/// How many nodes ahead of the refit's backward pass a node's triangles are fetched.
const PREFETCH_NODES_AHEAD: usize = 4;

/// Most corner-index triples of one node's leaves fetched ahead (four cache lines; a node's leaves hold
/// at most 32 triangles, mostly fewer).
const PREFETCH_TRIANGLES: usize = 21;

/// Sets a CWBVH node's origin, exponents and 8-bit child boxes for its box `aabb` and its children's boxes
/// (empty slots are left as they are).
fn quantise_children(
    node: &mut obvhs::cwbvh::node::CwBvhNode,
    aabb: &ObAabb,
    children: &[ObAabb; 8],
    occupied: u64,
) {
    const STEPS: f32 = 255.0;
    let p = aabb.min;
    // Per axis the smallest power of two that spans the box in 255 steps (as obvhs builds it:
    // exp2(ceil(log2(extent / 255)))), read off the float's bits instead of two transcendental calls.
    let scaled = (aabb.max - aabb.min).max(Vec3A::splat(1e-20)) / STEPS;
    let exponent = |x: f32| {
        let bits = x.to_bits();
        let e = bits >> 23;
        if bits & 0x7F_FFFF == 0 {
            e
        } else {
            e + 1
        }
    };
    let e = [exponent(scaled.x), exponent(scaled.y), exponent(scaled.z)];
    // 2^(127 − (e − 127)) = 1 / 2^(e − 127), exactly.
    let rcp_e = Vec3A::from_array(e.map(|e| f32::from_bits((254 - e) << 23)));
    node.p = p.into();
    node.e = e.map(|e| e as u8);
    let [min_x, min_y, min_z, max_x, max_y, max_z] = grid_boxes(children, p, rcp_e);
    // Empty slots keep the bytes the tree was built with (`occupied`: see [`occupied_slots`]).
    let keep = |new: [u8; 8], old: [u8; 8]| {
        (u64::from_le_bytes(new) & occupied | u64::from_le_bytes(old) & !occupied).to_le_bytes()
    };
    node.child_min_x = keep(min_x, node.child_min_x);
    node.child_min_y = keep(min_y, node.child_min_y);
    node.child_min_z = keep(min_z, node.child_min_z);
    node.child_max_x = keep(max_x, node.child_max_x);
    node.child_max_y = keep(max_y, node.child_max_y);
    node.child_max_z = keep(max_z, node.child_max_z);
}

/// A node's occupied child slots (those whose meta byte is not 0), twice: a byte mask (0xFF per occupied
/// slot's byte) and a bit mask (bit `k` for slot `k`). Eight bytes at once, where a loop over the slots had
/// been a twentieth of a refit's instructions.
#[inline(always)]
fn occupied_slots(meta: [u8; 8]) -> (u64, u32) {
    const LOW7: u64 = 0x7F7F_7F7F_7F7F_7F7F;
    let x = u64::from_le_bytes(meta);
    // A byte's high bit, set where the byte is not 0: its low seven bits plus 0x7F reach 0x80 unless
    // they are all 0 (no carry leaves the byte), or its own high bit is set.
    let ones = ((((x & LOW7) + LOW7) | x) & !LOW7) >> 7;
    // Multiplying gathers bit 0 of byte k into bit 56 + k, with no carries between the partial products.
    (
        ones * 0xFF,
        (ones.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u32,
    )
}

/// The eight children's boxes on a node's 8-bit grid (origin `p`, step `1 / rcp_e` per axis): min x, y, z
/// rounded down, then max x, y, z rounded up, each a byte per slot.
#[cfg(target_arch = "x86_64")]
#[inline]
fn grid_boxes(children: &[ObAabb; 8], p: Vec3A, rcp_e: Vec3A) -> [[u8; 8]; 6] {
    use std::arch::x86_64::__m128;
    // Each child's corners in grid units, then transposed four children at a time so that one register
    // holds one axis of four slots: rounding and packing then run over whole registers, and no value makes
    // a trip through memory (scalar stores read back as vectors stall the store buffer, which had made this
    // half of a refit).
    let axes = |corner: fn(&ObAabb) -> Vec3A, first: usize| -> [__m128; 3] {
        let [a, b, c, d] =
            std::array::from_fn(|k| __m128::from((corner(&children[first + k]) - p) * rcp_e));
        // SAFETY: SSE2 is part of every x86-64 processor (the baseline the target assumes).
        unsafe { transpose_xyz(a, b, c, d) }
    };
    let (lo0, lo1) = (axes(|b| b.min, 0), axes(|b| b.min, 4));
    let (hi0, hi1) = (axes(|b| b.max, 0), axes(|b| b.max, 4));
    let steps = |h0: __m128, h1: __m128, up: bool| {
        // SAFETY: as above.
        unsafe { grid_steps([Vec4::from(h0), Vec4::from(h1)], up) }
    };
    [
        steps(lo0[0], lo1[0], false),
        steps(lo0[1], lo1[1], false),
        steps(lo0[2], lo1[2], false),
        steps(hi0[0], hi1[0], true),
        steps(hi0[1], hi1[1], true),
        steps(hi0[2], hi1[2], true),
    ]
}

/// The x, y and z lanes of four vectors, one register each (the first three rows of a 4 × 4 transpose).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse2")]
#[inline]
fn transpose_xyz(
    a: std::arch::x86_64::__m128,
    b: std::arch::x86_64::__m128,
    c: std::arch::x86_64::__m128,
    d: std::arch::x86_64::__m128,
) -> [std::arch::x86_64::__m128; 3] {
    use std::arch::x86_64::*;
    let ab_low = _mm_unpacklo_ps(a, b); // a.x b.x a.y b.y
    let cd_low = _mm_unpacklo_ps(c, d);
    let ab_high = _mm_unpackhi_ps(a, b); // a.z b.z a.w b.w
    let cd_high = _mm_unpackhi_ps(c, d);
    [
        _mm_movelh_ps(ab_low, cd_low),
        _mm_movehl_ps(cd_low, ab_low),
        _mm_movelh_ps(ab_high, cd_high),
    ]
}

/// [`grid_boxes`] lane by lane, where there is no SSE2.
#[cfg(not(target_arch = "x86_64"))]
fn grid_boxes(children: &[ObAabb; 8], p: Vec3A, rcp_e: Vec3A) -> [[u8; 8]; 6] {
    let mut lanes = [[0.0f32; 8]; 6];
    for (slot, child) in children.iter().enumerate() {
        let lo = ((child.min - p) * rcp_e).to_array();
        let hi = ((child.max - p) * rcp_e).to_array();
        for axis in 0..3 {
            lanes[axis][slot] = lo[axis];
            lanes[3 + axis][slot] = hi[axis];
        }
    }
    std::array::from_fn(|k| {
        let half = |from: usize| Vec4::from_slice(&lanes[k][from..from + 4]);
        grid_steps([half(0), half(4)], k >= 3)
    })
}

/// Eight positions on a node's 8-bit grid rounded down (`up` false) or up, clamped to [0, 255]: what
/// `floor` (or `ceil`) then `clamp` gives. Clamping first gives the same (the bounds are whole numbers),
/// and on [0, 255] truncation is the floor and the truncation plus one where it fell short the ceiling.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse2")]
#[inline]
fn grid_steps(v: [Vec4; 2], up: bool) -> [u8; 8] {
    use std::arch::x86_64::*;
    let steps = |v: Vec4| {
        let v: __m128 = v.clamp(Vec4::ZERO, Vec4::splat(255.0)).into();
        let t = _mm_cvttps_epi32(v);
        if up {
            // All ones (−1) in the lanes the truncation fell short in.
            let short = _mm_castps_si128(_mm_cmplt_ps(_mm_cvtepi32_ps(t), v));
            _mm_sub_epi32(t, short)
        } else {
            t
        }
    };
    let words = _mm_packs_epi32(steps(v[0]), steps(v[1]));
    (_mm_cvtsi128_si64(_mm_packus_epi16(words, words)) as u64).to_le_bytes()
}

/// [`grid_steps`] lane by lane, where there is no SSE2.
#[cfg(not(target_arch = "x86_64"))]
fn grid_steps(v: [Vec4; 2], up: bool) -> [u8; 8] {
    let lanes = [v[0].to_array(), v[1].to_array()].concat();
    std::array::from_fn(|k| {
        let x = if up {
            lanes[k].ceil()
        } else {
            lanes[k].floor()
        };
        x.clamp(0.0, 255.0) as u8
    })
}

/// Refits `template`'s tree to the shape `vertices`, children first, into `nodes` and `exact` (buffers,
/// overwritten): each node's exact box and the 8-bit quantised boxes of its children, the way obvhs
/// quantises them when it builds. `same_tree`: `nodes` already hold a fit of `template` (its topology,
/// and in empty slots the bytes it was built with), so only the boxes need writing. Returns the root's
/// box.
fn refit_boxes(
    template: &RefitBvh,
    vertices: &[Vec3A],
    same_tree: bool,
    nodes: &mut Vec<CwBvhNode>,
    exact: &mut Vec<ObAabb>,
) -> ObAabb {
    let triangle_box = |t: &[u32; 3]| {
        let (a, b, c) = corners(vertices, t);
        ObAabb::new(a.min(b).min(c), a.max(b).max(c))
    };
    if !same_tree || nodes.len() != template.bvh.nodes.len() {
        nodes.clear();
        nodes.extend_from_slice(&template.bvh.nodes);
    }
    // Every entry is written (below) before it is read: no need to clear what a fit before left.
    exact.resize(nodes.len(), ObAabb::empty());
    // Each node's children's boxes; an empty slot's entry is whatever an earlier node left there, since
    // `quantise_children` keeps an empty slot's bytes whatever its box.
    let mut children = [ObAabb::empty(); 8];
    // Children always come after their parent, so one backward pass sees every child before its parent.
    for n in (0..nodes.len()).rev() {
        let node = nodes[n];
        // The corner indices come from the template, which may have left the cache since another
        // person was posed; fetched ahead, they wait for the node instead of the other way round.
        if let Some(ahead) = n.checked_sub(PREFETCH_NODES_AHEAD) {
            let first = (nodes[ahead].primitive_base_idx as usize).min(template.ordered.len());
            let last = (first + PREFETCH_TRIANGLES).min(template.ordered.len());
            prefetch_lines(&template.ordered[first..last]);
        }
        let mut aabb = ObAabb::empty();
        // Occupied slots only, lowest first (the order of the union does not change its bits).
        let (occupied_bytes, mut occupied) = occupied_slots(node.child_meta);
        while occupied != 0 {
            let slot = occupied.trailing_zeros() as usize;
            occupied &= occupied - 1;
            let meta = node.child_meta[slot];
            let child = if node.imask & (1 << slot) != 0 {
                let below = (node.imask & ((1u8 << slot) - 1)).count_ones();
                exact[(node.child_base_idx + below) as usize]
            } else {
                let first = (node.primitive_base_idx + u32::from(meta & 0b1_1111)) as usize;
                let count = (meta >> 5).count_ones() as usize;
                debug_assert!(first + count <= template.ordered.len());
                // SAFETY: the template's tree was built over `ordered`: each leaf's triangles lie
                // within it.
                let leaf = unsafe { template.ordered.get_unchecked(first..first + count) };
                leaf.iter()
                    .fold(ObAabb::empty(), |b, t| b.union(&triangle_box(t)))
            };
            children[slot] = child;
            aabb = aabb.union(&child);
        }
        exact[n] = aabb;
        quantise_children(&mut nodes[n], &aabb, &children, occupied_bytes);
    }
    exact.first().copied().unwrap_or_else(ObAabb::empty)
}

/// One shape of a [`RefitBvh`]'s mesh, and its tree: the template's, refitted to the shape by the first
/// walk (or [`PosedBvh::refit`]). A LiDAR sweep poses everyone its columns can reach, and some of them no
/// ray comes near (in the benchmark hall one pose in seven to eleven): those cost a skin, no refit. The
/// hits are the same whoever refits, and when.
pub struct PosedBvh {
    /// The tree with its boxes fitted to this shape, once it is.
    tree: OnceLock<CwBvh>,
    /// Buffers of an earlier shape's fit, for this shape's.
    spare: Mutex<FitBuffers>,
    /// The shape's vertices; triangles are read through the template's index lists, which keeps a posed
    /// mesh small (a tenth of a copied triangle list) and its rays' memory traffic low.
    vertices: Vec<Vec3A>,
    template: Arc<RefitBvh>,
    bounds: Aabb,
}

/// What a refit writes: the tree's nodes and each node's exact box (kept only as a buffer).
#[derive(Default)]
struct FitBuffers {
    nodes: Vec<CwBvhNode>,
    exact: Vec<ObAabb>,
    /// The template whose topology `nodes` holds, if they are a fit of one: a refit of the same
    /// template then rewrites only their boxes instead of copying its tree first (held, so that no other
    /// template can take its address).
    fitted_from: Option<Arc<RefitBvh>>,
}

impl PosedBvh {
    /// Refits the tree's boxes to this shape now, if no walk has yet. Rays refit it when they first walk
    /// it, but a caller who will cast from many tasks at once can spare them the wait.
    pub fn refit(&self) {
        self.tree();
    }

    /// The tree fitted to this shape, refitted now if it is not yet.
    fn tree(&self) -> &CwBvh {
        self.tree.get_or_init(|| {
            let mut spare = self.spare.lock().unwrap_or_else(|e| e.into_inner());
            let FitBuffers {
                mut nodes,
                mut exact,
                fitted_from,
            } = std::mem::take(&mut *spare);
            let same_tree = fitted_from.is_some_and(|t| Arc::ptr_eq(&t, &self.template));
            let total_aabb = refit_boxes(
                &self.template,
                &self.vertices,
                same_tree,
                &mut nodes,
                &mut exact,
            );
            spare.exact = exact;
            spare.fitted_from = Some(Arc::clone(&self.template));
            CwBvh {
                nodes,
                primitive_indices: Vec::new(),
                total_aabb,
                exact_node_aabbs: None,
                uses_spatial_splits: false,
            }
        })
    }

    /// Whether the tree is fitted to this shape yet (by [`PosedBvh::refit`] or a walk).
    pub fn is_fitted(&self) -> bool {
        self.tree.get().is_some()
    }

    /// [`PosedBvh::cast_each`] of the rays `rays[i]`, `i` from `which`, by projecting the shape's triangles
    /// onto them ([`FanCaster`]) rather than walking the tree, which need not be fitted: the same hits but
    /// at ties, two triangles within a few units in the last place (see [`crate::fan`]). Returns `false`, having found nothing, when
    /// the shape comes too near the rays' origins for a fan (see [`crate::fan`]).
    pub fn cast_fan(
        &self,
        fan: &mut FanCaster,
        rays: &[Ray],
        which: impl IntoIterator<Item = usize>,
        mut found: impl FnMut(usize, MeshHit),
    ) -> bool {
        let ordered = &self.template.ordered;
        fan.cast(
            rays,
            which,
            &self.vertices,
            ordered,
            self.bounds,
            |i, slot, t| {
                let (v0, v1, v2) = corners(&self.vertices, &ordered[slot as usize]);
                found(
                    i,
                    MeshHit {
                        t,
                        triangle: self.template.mesh_index[slot as usize],
                        normal: Vec3::from(Triangle { v0, v1, v2 }.compute_normal()),
                    },
                )
            },
        )
    }

    /// Bounding box of this shape, metres.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The shape's vertices, in the mesh's order.
    pub fn vertices(&self) -> &[Vec3A] {
        &self.vertices
    }

    /// The closest hit with `t` in `(0, ray.t_max]`, if any.
    #[inline]
    pub fn cast(&self, ray: &Ray) -> Option<MeshHit> {
        if self.template.ordered.is_empty() {
            return None;
        }
        let triangle = |id: usize| {
            let (v0, v1, v2) = corners(&self.vertices, &self.template.ordered[id]);
            Triangle { v0, v1, v2 }
        };
        let mut hit = RayHit::none();
        let found = self
            .tree()
            .ray_traverse(query(ray), &mut hit, |r, id| surface_hit(&triangle(id), r));
        if !found {
            return None;
        }
        let id = hit.primitive_id as usize;
        Some(MeshHit {
            t: hit.t,
            triangle: self.template.mesh_index[id],
            normal: Vec3::from(triangle(id).compute_normal()),
        })
    }

    /// [`PosedBvh::cast`] of many rays at once, as [`MeshBvh::cast_each`].
    pub fn cast_each(&self, rays: &[Ray], mut found: impl FnMut(usize, MeshHit)) {
        if self.template.ordered.is_empty() {
            return;
        }
        let primitives = IndexedTriangles {
            vertices: &self.vertices,
            ordered: &self.template.ordered,
        };
        cast_packets(self.tree(), rays, &primitives, |key, slot, t| {
            let id = slot as usize;
            found(
                key,
                MeshHit {
                    t,
                    triangle: self.template.mesh_index[id],
                    normal: Vec3::from(primitives.triangle(id).compute_normal()),
                },
            )
        });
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
    fn grid_rounding_is_floor_and_ceil_clamped_to_a_byte() {
        let values = [
            -3.5f32,
            -0.0,
            0.0,
            0.25,
            1.0,
            1.000_001,
            127.5,
            254.0,
            254.9,
            255.0,
            255.5,
            1e9,
            f32::INFINITY,
            f32::NEG_INFINITY,
            7.0 - f32::EPSILON * 4.0,
            3.999_999_8,
        ];
        for chunk in values.chunks(8) {
            let mut v = [0.0f32; 8];
            v[..chunk.len()].copy_from_slice(chunk);
            let halves = [Vec4::from_slice(&v[..4]), Vec4::from_slice(&v[4..])];
            for up in [false, true] {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: SSE2 is part of every x86-64 processor.
                let got = unsafe { grid_steps(halves, up) };
                #[cfg(not(target_arch = "x86_64"))]
                let got = grid_steps(halves, up);
                let want =
                    v.map(|x| (if up { x.ceil() } else { x.floor() }).clamp(0.0, 255.0) as u8);
                assert_eq!(got, want, "{v:?}, up = {up}");
            }
        }
    }

    /// A node's child boxes as a scalar reference computes them: each slot's corners in grid units,
    /// rounded down (min) or up (max) and clamped to a byte, empty slots left alone.
    fn reference_grid(node: &mut obvhs::cwbvh::node::CwBvhNode, children: &[ObAabb; 8]) {
        let p = Vec3A::from(node.p);
        let rcp_e = Vec3A::from_array(node.e.map(|e| f32::from_bits((254 - u32::from(e)) << 23)));
        for (slot, child) in children.iter().enumerate() {
            if node.child_meta[slot] == 0 {
                continue;
            }
            let lo = ((child.min - p) * rcp_e).to_array();
            let hi = ((child.max - p) * rcp_e).to_array();
            let byte = |x: f32| x.clamp(0.0, 255.0) as u8;
            node.child_min_x[slot] = byte(lo[0].floor());
            node.child_min_y[slot] = byte(lo[1].floor());
            node.child_min_z[slot] = byte(lo[2].floor());
            node.child_max_x[slot] = byte(hi[0].ceil());
            node.child_max_y[slot] = byte(hi[1].ceil());
            node.child_max_z[slot] = byte(hi[2].ceil());
        }
    }

    #[test]
    fn quantised_children_match_the_scalar_reference_byte_for_byte() {
        use rand::Rng;
        let mut rng = crate::rng::stream(7, crate::rng::StreamKey::Crowd);
        let mut nodes_seen = 0;
        for _ in 0..2000 {
            let mut children = [ObAabb::empty(); 8];
            let mut node = obvhs::cwbvh::node::CwBvhNode::default();
            let (mut aabb, origin) = (
                ObAabb::empty(),
                Vec3A::new(
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-1.0..3.0),
                ),
            );
            let scale = 10f32.powf(rng.random_range(-3.0..1.0));
            for (slot, child) in children.iter_mut().enumerate() {
                // Some slots empty, with bytes of their own that must survive.
                node.child_min_x[slot] = rng.random();
                node.child_max_z[slot] = rng.random();
                if rng.random::<f32>() < 0.25 {
                    continue;
                }
                node.child_meta[slot] = 0b0010_0000;
                let a = origin + Vec3A::new(rng.random(), rng.random(), rng.random()) * scale;
                let b = a + Vec3A::new(rng.random(), rng.random(), rng.random()) * scale * 0.5;
                *child = ObAabb::new(a, b);
                aabb = aabb.union(child);
            }
            if aabb.min.x > aabb.max.x {
                continue;
            }
            nodes_seen += 1;
            let mut expected = node;
            let occupied = occupied_slots(node.child_meta).0;
            quantise_children(&mut node, &aabb, &children, occupied);
            expected.p = node.p;
            expected.e = node.e;
            reference_grid(&mut expected, &children);
            assert_eq!(format!("{node:?}"), format!("{expected:?}"));
        }
        assert!(nodes_seen > 1900);
    }

    #[test]
    fn occupied_slots_are_the_nonzero_meta_bytes() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut metas: Vec<[u8; 8]> = vec![[0; 8], [0xFF; 8], [1; 8], [0x80; 8]];
        metas.extend((0..20_000).map(|_| {
            // Mostly 0, 1, 0x7F, 0x80 and 0xFF, the bytes at the edges of the test's arithmetic.
            std::array::from_fn(|_| match rng.random_range(0..6) {
                0 => 0,
                1 => 1,
                2 => 0x7F,
                3 => 0x80,
                4 => 0xFF,
                _ => rng.random(),
            })
        }));
        for meta in metas {
            let bytes = u64::from_le_bytes(meta.map(|m| if m == 0 { 0 } else { 0xFF }));
            let bits = (0..8).fold(0u32, |b, k| b | u32::from(meta[k] != 0) << k);
            assert_eq!(occupied_slots(meta), (bytes, bits), "{meta:?}");
        }
    }

    #[test]
    fn empty_mesh_never_hits() {
        let bvh = MeshBvh::build(&[], &[], BuildQuality::Fast);
        assert!(bvh.cast(&Ray::new(Vec3::ZERO, Vec3::X, 10.0)).is_none());
    }

    /// Fans of rays from a few origins towards `target`, every octant among them, some aimed exactly at
    /// vertices and edges (where two triangles tie in distance) and some with short `t_max`.
    fn fans(target: Vec3, vertices: &[Vec3]) -> Vec<Ray> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut rays = Vec::new();
        for origin in [
            Vec3::new(-4.0, 0.3, 1.35),
            Vec3::new(3.0, -2.5, 0.2),
            Vec3::new(0.1, 0.2, 6.0),
            target + Vec3::new(0.01, -0.02, 0.03),
        ] {
            for k in 0..400 {
                let aim = match k % 4 {
                    0 => vertices[rng.random_range(0..vertices.len())],
                    1 => {
                        let (a, b) = (
                            vertices[rng.random_range(0..vertices.len())],
                            vertices[rng.random_range(0..vertices.len())],
                        );
                        0.5 * (a + b)
                    }
                    _ => {
                        target
                            + Vec3::new(
                                rng.random_range(-1.5..1.5),
                                rng.random_range(-1.5..1.5),
                                rng.random_range(-1.5..1.5),
                            )
                    }
                };
                let Some(direction) = (aim - origin).try_normalize() else {
                    continue;
                };
                let t_max = if k % 7 == 0 {
                    rng.random_range(0.5..5.0)
                } else {
                    50.0
                };
                rays.push(Ray::new(origin, direction, t_max));
            }
        }
        rays
    }

    fn assert_same_hits(
        rays: &[Ray],
        one: impl Fn(&Ray) -> Option<MeshHit>,
        each: impl Fn(&[Ray], &mut dyn FnMut(usize, MeshHit)),
    ) -> usize {
        let mut packed = vec![None; rays.len()];
        each(rays, &mut |key, hit| {
            assert!(packed[key].is_none(), "ray {key} reported twice");
            packed[key] = Some(hit);
        });
        let mut hits = 0;
        for (key, (ray, packed)) in rays.iter().zip(&packed).enumerate() {
            let single = one(ray);
            hits += usize::from(single.is_some());
            let bits = |h: &Option<MeshHit>| {
                h.map(|h| {
                    (
                        h.t.to_bits(),
                        h.triangle,
                        h.normal.to_array().map(f32::to_bits),
                    )
                })
            };
            assert_eq!(bits(&single), bits(packed), "ray {key}: {ray:?}");
        }
        hits
    }

    #[test]
    fn packets_find_each_rays_own_hit_bit_for_bit() {
        // A sphere, a box and a floor grid: shared edges and vertices give exact ties in distance, which
        // must go to the same triangle as a single-ray traversal's.
        let mut world = TriangleMesh::default();
        world.append(
            &TriangleMesh::icosphere(1.0, 3),
            &Affine3A::from_translation(Vec3::new(0.5, 0.0, 1.0)),
        );
        world.append(
            &TriangleMesh::cuboid(Vec3::new(0.3, 0.6, 0.9)),
            &Affine3A::from_translation(Vec3::new(-1.0, 1.2, 0.9)),
        );
        world.append(
            &TriangleMesh::floor_rectangle(8.0, 8.0),
            &Affine3A::IDENTITY,
        );
        let target = Vec3::new(0.0, 0.0, 1.0);
        let rays = fans(target, &world.positions);
        // With the CPU's widest lane tests (AVX2 on most), then with the baseline ones (SSE2 on x86-64).
        for baseline in [false, true] {
            crate::packet::BASELINE_ONLY.set(baseline);
            packets_find_each_rays_own_hit_on(&world, &rays, target);
        }
    }

    fn packets_find_each_rays_own_hit_on(world: &TriangleMesh, rays: &[Ray], target: Vec3) {
        for quality in [BuildQuality::Fast, BuildQuality::High] {
            let bvh = MeshBvh::build(&world.positions, &world.triangles, quality);
            let hits = assert_same_hits(
                rays,
                |r| bvh.cast(r),
                |rays, found| bvh.cast_each(rays, found),
            );
            assert!(hits > rays.len() / 2, "{hits} of {} rays hit", rays.len());
        }
        // A refitted tree, posed away from its reference shape (boxes no longer those of a build).
        let sphere = TriangleMesh::icosphere(1.0, 3);
        let template = Arc::new(RefitBvh::build(&sphere.positions, &sphere.triangles));
        let posed: Vec<Vec3> = sphere
            .positions
            .iter()
            .map(|p| Vec3::new(p.x * (1.0 + 0.3 * p.z), p.y, 1.0 + p.z * 0.8))
            .collect();
        let bvh = template.fit(&posed);
        let rays = fans(target, &posed);
        let hits = assert_same_hits(
            &rays,
            |r| bvh.cast(r),
            |rays, found| bvh.cast_each(rays, found),
        );
        assert!(hits > rays.len() / 3, "{hits} of {} rays hit", rays.len());
    }

    #[test]
    fn fans_find_each_rays_own_hit_but_at_ties() {
        use rand::{Rng, SeedableRng};
        let sphere = TriangleMesh::icosphere(0.5, 4);
        let template = Arc::new(RefitBvh::build(&sphere.positions, &sphere.triangles));
        // Posed away from the reference shape: a squashed, sheared ellipsoid 1 m tall.
        let posed: Vec<Vec3> = (sphere.positions.iter())
            .map(|p| Vec3::new(p.x * (0.6 + 0.4 * p.z), 0.5 * p.y + 0.2 * p.z, 1.0 + p.z))
            .collect();
        let tree = template.fit(&posed);
        let shape = template.shape_with(None, |v| v.extend(posed.iter().map(|&p| Vec3A::from(p))));
        assert!(!shape.is_fitted());
        assert_eq!(shape.bounds(), tree.bounds());
        let mut fan = FanCaster::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut hits, mut ties) = (0, 0);
        // Near and far, origins in one point or spread along the sensor's path (up to 6 cm), and how
        // many fans that takes: spread too far for how near, the rays are cast as two or four fans.
        for (distance, spread, fans) in [
            (0.9, 0.0, 1..=1),
            (0.9, 0.01, 1..=1),
            (0.9, 0.1, 2..=4),
            (2.5, 0.06, 1..=1),
            (6.0, 0.0, 1..=1),
            (6.0, 0.02, 1..=1),
        ] {
            let centre = Vec3::new(-distance, 0.3, 1.35);
            let path = Vec3::new(0.3, 0.9, 0.1).normalize() * spread;
            let mut rays = Vec::new();
            for k in 0..3000 {
                let origin = centre + path * (k as f32 / 3000.0 - 0.5);
                let aim = match k % 3 {
                    0 => posed[rng.random_range(0..posed.len())],
                    1 => {
                        let t = sphere.triangles[rng.random_range(0..sphere.triangles.len())];
                        0.5 * (posed[t[0] as usize] + posed[t[1] as usize])
                    }
                    _ => Vec3::new(
                        rng.random_range(-0.8..0.8),
                        rng.random_range(-0.8..0.8),
                        rng.random_range(0.2..2.2),
                    ),
                };
                let t_max = if k % 11 == 0 { distance } else { 50.0 };
                rays.push(Ray::new(origin, (aim - origin).normalize(), t_max));
            }
            let mut fanned = vec![None; rays.len()];
            assert!(
                shape.cast_fan(&mut fan, &rays, 0..rays.len(), |i, h| fanned[i] = Some(h)),
                "a fan {distance} m from the mesh is cast"
            );
            assert!(fans.contains(&fan.fans()), "{} fans", fan.fans());
            for (k, (ray, fanned)) in rays.iter().zip(&fanned).enumerate() {
                let walked = tree.cast(ray);
                match (walked, fanned) {
                    (None, None) => {}
                    (Some(w), Some(f)) => {
                        hits += 1;
                        if w != *f {
                            // A tie at a shared edge or vertex: the fan's triangle is its own test's
                            // hit, and as near as the tree's or (where the tree's box tests rounded
                            // it away) a few units in the last place nearer.
                            let [a, b, c] =
                                sphere.triangles[f.triangle as usize].map(|i| posed[i as usize]);
                            let tri = Triangle {
                                v0: a.into(),
                                v1: b.into(),
                                v2: c.into(),
                            };
                            assert_eq!(surface_hit(&tri, &query(ray)).to_bits(), f.t.to_bits());
                            assert!(
                                f.t <= w.t && w.t - f.t <= 1e-6 * w.t,
                                "{ray:?}: {w:?} {f:?}"
                            );
                            assert!(k % 3 != 2, "a ray aimed at no edge ties: {ray:?}");
                            ties += 1;
                        }
                    }
                    _ => panic!("{ray:?}: the tree finds {walked:?}, the fan {fanned:?}"),
                }
            }
        }
        assert!(hits > 5_000, "{hits} hits");
        // Two rays in three are aimed at vertices and edges.
        assert!(ties * 20 < hits, "{ties} ties in {hits} hits");
        // Rays from inside the mesh are no fan: declined, nothing found.
        let inside = [Ray::new(Vec3::new(0.0, 0.0, 1.0), Vec3::X, 10.0)];
        assert!(!shape.cast_fan(&mut fan, &inside, 0..1, |_, _| panic!("nothing is found")));
    }

    #[test]
    fn a_shape_is_refitted_by_its_first_walk_with_the_same_hits() {
        let sphere = TriangleMesh::icosphere(1.0, 3);
        let template = Arc::new(RefitBvh::build(&sphere.positions, &sphere.triangles));
        let posed: Vec<Vec3> = (sphere.positions.iter())
            .map(|p| Vec3::new(p.x * (1.0 + 0.3 * p.z), p.y, 1.0 + p.z * 0.8))
            .collect();
        let fitted = template.fit(&posed);
        // In the buffers of a fit of another shape, as a sweep's spare poses are.
        let spare = template.fit(&sphere.positions);
        let shape = template.shape_with(Some(spare), |v| {
            v.extend(posed.iter().map(|&p| Vec3A::from(p)))
        });
        assert!(!shape.is_fitted());
        let rays: Vec<Ray> = (0..64)
            .map(|k| {
                let a = k as f32 * 0.1;
                let origin = Vec3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.0 + 0.02 * k as f32);
                Ray::new(
                    origin,
                    (Vec3::new(0.0, 0.0, 1.0) - origin).normalize(),
                    10.0,
                )
            })
            .collect();
        let mut walked = vec![None; rays.len()];
        shape.cast_each(&rays, |i, h| walked[i] = Some((h.t.to_bits(), h.triangle)));
        assert!(shape.is_fitted());
        // Refitted in a tree of the same template, only its boxes rewritten: the same nodes, byte for byte.
        assert!(shape.tree().nodes == fitted.tree().nodes);
        for (ray, walked) in rays.iter().zip(&walked) {
            let expected = fitted.cast(ray).map(|h| (h.t.to_bits(), h.triangle));
            assert!(expected.is_some(), "every ray is aimed at the body");
            assert_eq!(*walked, expected);
        }
    }

    #[test]
    fn a_refit_bounds_every_node_by_its_triangles() {
        let sphere = TriangleMesh::icosphere(1.0, 4);
        let template = Arc::new(RefitBvh::build(&sphere.positions, &sphere.triangles));
        let posed: Vec<Vec3> = (sphere.positions.iter())
            .map(|p| {
                Vec3::new(
                    p.x * (1.0 + 0.3 * p.z),
                    p.y - 0.2 * p.x * p.x,
                    1.0 + p.z * 0.8,
                )
            })
            .collect();
        let fit = template.fit(&posed);
        // Each node's exact box, from its triangles' corners, against the fit's.
        let nodes = &template.bvh.nodes;
        let mut reference = vec![ObAabb::empty(); nodes.len()];
        for n in (0..nodes.len()).rev() {
            let node = nodes[n];
            for slot in 0..8 {
                let meta = node.child_meta[slot];
                if meta == 0 {
                    continue;
                }
                let child = if node.imask & (1 << slot) != 0 {
                    let below = (node.imask & ((1u8 << slot) - 1)).count_ones();
                    reference[(node.child_base_idx + below) as usize]
                } else {
                    let first = (node.primitive_base_idx + u32::from(meta & 0b1_1111)) as usize;
                    let count = (meta >> 5).count_ones() as usize;
                    (template.ordered[first..first + count].iter())
                        .flat_map(|t| t.map(|i| Vec3A::from(posed[i as usize])))
                        .fold(ObAabb::empty(), |b, p| b.union(&ObAabb::new(p, p)))
                };
                reference[n] = reference[n].union(&child);
            }
        }
        let buffers = fit.spare.lock().expect("no fit panicked");
        assert_eq!(buffers.exact.len(), reference.len());
        for (n, (a, b)) in buffers.exact.iter().zip(&reference).enumerate() {
            assert!(
                a.min == b.min && a.max == b.max,
                "node {n}: {a:?} against {b:?}"
            );
        }
    }
}
