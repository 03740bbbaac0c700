//! Closest-hit traversal of obvhs' CWBVH for a packet of up to eight rays at once.
//!
//! A LiDAR column is a fan of rays from one origin, and neighbouring rays visit nearly the same nodes. A
//! single-ray traversal pays, at every node, for decoding the node's 48 quantised child planes, for its
//! stack and bit bookkeeping, for the branches that decide where to go next, and for the node's trip from
//! memory. Here up to eight rays share one walk down the tree: each node is fetched and decoded once, its
//! eight child boxes are tested (in SIMD lanes, as obvhs does) against each ray that entered it, one stack
//! serves all, and a leaf's triangle is tested against four rays at a time (one ray per SIMD lane).
//!
//! **Instruction sets.** The tests are SSE2 (every x86-64 CPU: four children or four rays an instruction),
//! or AVX2 where the CPU has it, checked at run time (eight of each): the AVX2 code is the SSE2 code line
//! for line at twice the width, so that a reader can check that both do the same operations in the same
//! order, and `bvh.rs`'s packet test runs both against single rays.
//!
//! **Each ray's result is bit for bit that of its own single-ray traversal** (obvhs' `ray_traverse` with
//! [`crate::bvh`]'s triangle test):
//! - the packet walks the tree in obvhs' order (depth first, children by the octant of the direction, which
//!   every ray of a packet shares), and a ray takes part only in the nodes its own box tests let it into, so
//!   a ray sees its nodes and triangles in the order it would alone, with the same `tmax` at each step;
//! - a child box is tested with obvhs' arithmetic and a triangle with glam's: the same products, sums and
//!   quotients of the same operands in the same order, lane by lane, without fused multiply-adds.
//!
//! Ties in distance therefore go to the same triangle as before, and no output changes. `bvh.rs`'s tests
//! compare packets with single rays on meshes full of exact ties.

use std::mem::MaybeUninit;

use obvhs::{
    cwbvh::{node::CwBvhNode, CwBvh},
    ray::Ray as ObRay,
    triangle::Triangle,
};

use crate::bvh::surface_hit;

/// Rays in a packet.
pub(crate) const LANES: usize = 8;

/// obvhs' box-test floor on the entry distance (`cwbvh::node::EPSILON`, crate-private there).
const NODE_T_MIN: f32 = 0.0001;

/// obvhs' traversal stack depth (`cwbvh::TRAVERSAL_STACK_SIZE`, which `CwBvh::validate` holds its trees
/// to): one entry per tree level. Past it obvhs' stack keeps overwriting its top entry, and so does this
/// one, to stay the same walk even then.
const STACK_DEPTH: usize = 32;

/// Up to [`LANES`] rays traversed together, and each one's closest hit so far.
///
/// Every ray of a packet must have the same direction octant ([`octant`]).
#[derive(Clone, Copy)]
pub(crate) struct Packet {
    /// The rays as obvhs takes them; a ray's `tmax` shrinks to its closest hit as the traversal finds it.
    pub rays: [ObRay; LANES],
    /// Each lane's closest primitive slot (BVH order), `u32::MAX` when none.
    pub hits: [u32; LANES],
    /// Bit `i` set: lane `i` holds a ray.
    pub lanes: u32,
}

impl Packet {
    /// An empty packet (no lanes in use).
    pub fn new() -> Packet {
        let unused = ObRay::new(glam::Vec3A::ZERO, glam::Vec3A::X, 0.0, f32::NEG_INFINITY);
        Packet {
            rays: [unused; LANES],
            hits: [u32::MAX; LANES],
            lanes: 0,
        }
    }

    /// Puts `ray` in lane `lane`, with no hit yet.
    #[inline]
    pub fn set(&mut self, lane: usize, ray: ObRay) {
        self.rays[lane] = ray;
        self.hits[lane] = u32::MAX;
        self.lanes |= 1 << lane;
    }
}

/// The direction octant that decides obvhs' child order (three sign bits).
#[inline(always)]
pub(crate) fn octant(direction: glam::Vec3A) -> u32 {
    u32::from(direction.x < 0.0)
        | u32::from(direction.y < 0.0) << 1
        | u32::from(direction.z < 0.0) << 2
}

/// obvhs' `ray_get_octant_inv4`: each byte holds the inverted octant the child order is permuted by.
#[inline(always)]
fn octant_inv4(direction: glam::Vec3A) -> u32 {
    (if direction.x < 0.0 { 0 } else { 0x0404_0404 })
        | (if direction.y < 0.0 { 0 } else { 0x0202_0202 })
        | (if direction.z < 0.0 { 0 } else { 0x0101_0101 })
}

/// One node's children still to visit: obvhs' "node group" (the first child's index, and the hit bits in
/// the high byte above the node's `imask`), with each lane's own hit mask.
#[derive(Clone, Copy, Default)]
struct Group {
    base: u32,
    bits: u32,
    lane_bits: [u32; LANES],
}

/// Finds each lane's closest hit in `bvh` (primitive slot `i` being the triangle `triangle(i)`), as obvhs'
/// `ray_traverse` does one ray at a time with [`crate::bvh`]'s triangle test: hits at zero distance (a
/// ray's own start surface) do not count.
#[inline]
pub(crate) fn traverse(bvh: &CwBvh, packet: &mut Packet, primitives: &impl Primitives) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && !baseline_only() {
        // SAFETY: the CPU has AVX2.
        return unsafe { traverse_avx2(bvh, packet, primitives) };
    }
    walk::<lanes::Baseline>(bvh, packet, primitives)
}

/// A tree's primitives as a walk reads them: by slot (BVH order).
pub(crate) trait Primitives {
    /// Slot `slot`'s triangle.
    fn triangle(&self, slot: usize) -> Triangle;

    /// Asks the processor to fetch what [`Primitives::triangle`] will read for the slots `slots`, where
    /// it reads through an index (a posed mesh's corner indices): the walk tests them right after.
    #[inline(always)]
    fn prefetch(&self, slots: std::ops::Range<usize>) {
        let _ = slots;
    }
}

#[cfg(test)]
thread_local! {
    /// Set by a test to walk with [`lanes::Baseline`] even where the CPU has more.
    pub(crate) static BASELINE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[inline(always)]
fn baseline_only() -> bool {
    #[cfg(test)]
    return BASELINE_ONLY.get();
    #[cfg(not(test))]
    false
}

/// [`walk`] compiled for AVX2, so that its lane tests' 8-wide instructions inline into the loop.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn traverse_avx2(bvh: &CwBvh, packet: &mut Packet, primitives: &impl Primitives) {
    walk::<lanes::Avx2>(bvh, packet, primitives)
}

/// A packet's box and triangle tests, per instruction set; every one gives the same bits.
trait LaneTests {
    /// Each lane's hit mask for `node`'s children in obvhs' encoding (internal children's traversal bits
    /// in the high byte, leaf primitives' bits below), for the lanes in `entering` (the others get 0).
    fn node_hits(
        node: &CwBvhNode,
        rays: &[ObRay; LANES],
        entering: u32,
        oct_inv4: u32,
        negative: [bool; 3],
    ) -> [u32; LANES];

    /// [`crate::bvh::surface_hit`] for the lanes in `testing` (others: values nobody reads).
    fn triangle_hits(triangle: &Triangle, rays: &[ObRay; LANES], testing: u32) -> [f32; LANES];
}

#[inline(always)]
fn walk<T: LaneTests>(bvh: &CwBvh, packet: &mut Packet, mesh: &impl Primitives) {
    let active = packet.lanes;
    if bvh.nodes.is_empty() || active == 0 {
        return;
    }
    let first = packet.rays[active.trailing_zeros() as usize].direction;
    debug_assert!((0..LANES)
        .filter(|l| active & (1 << l) != 0)
        .all(|l| octant(packet.rays[l].direction) == octant(first)));
    let oct_inv4 = octant_inv4(first);
    let negative = [first.x < 0.0, first.y < 0.0, first.z < 0.0];

    // Left uninitialised: a kilobyte of zeros would cost as much as a node test, and only entries below
    // `depth`, each written before `depth` rose past it, are read.
    let mut stack = [const { MaybeUninit::<Group>::uninit() }; STACK_DEPTH];
    let mut depth = 0;
    // The root, as obvhs starts: a group of one internal child at index 0, entered by every lane.
    let mut group = Group {
        base: 0,
        bits: 0x8000_0000,
        lane_bits: std::array::from_fn(|l| {
            if active & (1 << l) != 0 {
                0x8000_0000
            } else {
                0
            }
        }),
    };
    let mut primitives = Group::default();
    loop {
        while primitives.bits != 0 {
            let offset = 31 - primitives.bits.leading_zeros();
            primitives.bits &= !(1 << offset);
            let slot = primitives.base + offset;
            let testing = (0..LANES).fold(0u32, |m, l| {
                m | ((primitives.lane_bits[l] >> offset) & 1) << l
            });
            let tri = mesh.triangle(slot as usize);
            let t = if testing.count_ones() == 1 {
                let lane = testing.trailing_zeros() as usize;
                let mut t = [f32::INFINITY; LANES];
                t[lane] = surface_hit(&tri, &packet.rays[lane]);
                t
            } else {
                T::triangle_hits(&tri, &packet.rays, testing)
            };
            for (lane, &t) in t.iter().enumerate() {
                let ray = &mut packet.rays[lane];
                if testing & (1 << lane) != 0 && t < ray.tmax {
                    packet.hits[lane] = slot;
                    ray.tmax = t;
                }
            }
        }

        if group.bits & 0xff00_0000 != 0 {
            let hits_imask = group.bits;
            let child_offset = 31 - hits_imask.leading_zeros();
            group.bits &= !(1 << child_offset);
            let entering = (0..LANES).fold(0u32, |m, l| {
                m | ((group.lane_bits[l] >> child_offset) & 1) << l
            });
            let base = group.base;
            if group.bits & 0xff00_0000 != 0 {
                stack[depth] = MaybeUninit::new(group);
                depth = (depth + 1).min(STACK_DEPTH - 1);
            }
            let slot_index = (child_offset - 24) ^ (oct_inv4 & 0xff);
            let relative_index = (hits_imask & !(0xffff_ffffu32 << slot_index)).count_ones();
            let node = &bvh.nodes[(base + relative_index) as usize];

            let lane_bits = T::node_hits(node, &packet.rays, entering, oct_inv4, negative);
            let union = lane_bits.iter().fold(0, |u, b| u | b);
            prefetch_children(bvh, node, union >> 24, oct_inv4);
            let leaves = union & 0x00ff_ffff;
            if leaves != 0 {
                let base = node.primitive_base_idx as usize;
                mesh.prefetch(
                    base + leaves.trailing_zeros() as usize
                        ..base + 32 - leaves.leading_zeros() as usize,
                );
            }
            group = Group {
                base: node.child_base_idx,
                bits: (union & 0xff00_0000) | u32::from(node.imask),
                lane_bits,
            };
            primitives = Group {
                base: node.primitive_base_idx,
                bits: union & 0x00ff_ffff,
                lane_bits,
            };
        } else {
            group.bits = 0;
        }

        if primitives.bits == 0 && group.bits & 0xff00_0000 == 0 {
            if depth == 0 {
                break;
            }
            depth -= 1;
            // SAFETY: entry `depth` was written when `depth` last rose past it.
            group = unsafe { stack[depth].assume_init() };
        }
    }
}

/// Asks the processor to fetch the internal children of `node` that some lane entered (`entered`: bit
/// `k` for the child in octant-ordered place `k`, as the walk numbers them): a walk's time goes mostly to
/// waiting for nodes, and a child is visited only after its parent's leaves and the nearer siblings.
#[inline(always)]
fn prefetch_children(bvh: &CwBvh, node: &CwBvhNode, entered: u32, oct_inv4: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let mut bits = entered & 0xff;
        while bits != 0 {
            let place = bits.trailing_zeros();
            bits &= bits - 1;
            let slot = place ^ (oct_inv4 & 0xff);
            let below = (u32::from(node.imask) & ((1 << slot) - 1)).count_ones();
            if let Some(child) = bvh.nodes.get((node.child_base_idx + below) as usize) {
                let at = (child as *const CwBvhNode).cast::<i8>();
                // SAFETY: both addresses lie within the child node (80 bytes); a prefetch never faults and
                // changes nothing a program can see.
                unsafe {
                    _mm_prefetch::<_MM_HINT_T0>(at);
                    _mm_prefetch::<_MM_HINT_T0>(at.add(64));
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (bvh, node, entered, oct_inv4);
}

/// The box and triangle tests, SIMD on x86-64.
#[cfg(target_arch = "x86_64")]
mod lanes {
    use super::{LaneTests, ObRay, Triangle, LANES, NODE_T_MIN};
    use glam::Vec3A;
    use obvhs::cwbvh::node::CwBvhNode;
    use std::arch::x86_64::*;

    /// The tests in SSE2, which every x86-64 CPU has: four children, or four rays, an instruction.
    pub(super) struct Sse2;

    /// The tests every CPU of the target has.
    pub(super) type Baseline = Sse2;

    impl LaneTests for Sse2 {
        #[inline(always)]
        fn node_hits(
            node: &CwBvhNode,
            rays: &[ObRay; LANES],
            entering: u32,
            oct_inv4: u32,
            negative: [bool; 3],
        ) -> [u32; LANES] {
            node_hits_sse2(node, rays, entering, oct_inv4, negative)
        }

        #[inline(always)]
        fn triangle_hits(triangle: &Triangle, rays: &[ObRay; LANES], testing: u32) -> [f32; LANES] {
            triangle_hits_sse2(triangle, rays, testing)
        }
    }

    /// The tests in AVX2: a lane's eight children, or the packet's eight rays, an instruction. Only
    /// [`super::traverse_avx2`] uses it, once the CPU is known to have AVX2.
    pub(super) struct Avx2;

    impl LaneTests for Avx2 {
        #[inline(always)]
        fn node_hits(
            node: &CwBvhNode,
            rays: &[ObRay; LANES],
            entering: u32,
            oct_inv4: u32,
            negative: [bool; 3],
        ) -> [u32; LANES] {
            // SAFETY: used only where AVX2 was detected (see the type's doc).
            unsafe { node_hits_avx2(node, rays, entering, oct_inv4, negative) }
        }

        #[inline(always)]
        fn triangle_hits(
            triangle: &Triangle,
            rays: &[ObRay; LANES],
            _testing: u32,
        ) -> [f32; LANES] {
            // SAFETY: as above.
            unsafe { triangle_hits_avx2(triangle, rays) }
        }
    }

    /// obvhs' `CwBvhNode::intersect_ray_simd` per lane, each against its own `tmax`: the same products and
    /// sums in the same order. What the lanes share is done once: the 48 quantised planes are widened to
    /// floats and put in near/far order for the packet's octant (`negative`: the direction's sign per
    /// axis), and each child's hit bits are laid out so that a lane's mask is an AND and an OR.
    #[inline(always)]
    fn node_hits_sse2(
        node: &CwBvhNode,
        rays: &[ObRay; LANES],
        entering: u32,
        oct_inv4: u32,
        negative: [bool; 3],
    ) -> [u32; LANES] {
        // SAFETY: SSE2 is part of every x86-64 target; every load reads a whole array of the size loaded.
        unsafe {
            let zero = _mm_setzero_si128();
            let widen = |q: &[u8; 8]| {
                let bytes = _mm_loadl_epi64(q.as_ptr() as *const __m128i);
                let words = _mm_unpacklo_epi8(bytes, zero);
                [
                    _mm_cvtepi32_ps(_mm_unpacklo_epi16(words, zero)),
                    _mm_cvtepi32_ps(_mm_unpackhi_epi16(words, zero)),
                ]
            };
            let planes = [
                (widen(&node.child_min_x), widen(&node.child_max_x)),
                (widen(&node.child_min_y), widen(&node.child_max_y)),
                (widen(&node.child_min_z), widen(&node.child_max_z)),
            ];
            let [near, far]: [[[__m128; 2]; 3]; 2] = {
                let pick = |a: usize, far: bool| {
                    let (lo, hi) = planes[a];
                    if negative[a] != far {
                        hi
                    } else {
                        lo
                    }
                };
                [
                    [pick(0, false), pick(1, false), pick(2, false)],
                    [pick(0, true), pick(1, true), pick(2, true)],
                ]
            };
            let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
            let bits: [u32; 8] = std::array::from_fn(|c| {
                (((child_bits8 >> (c * 8)) & 0xff) as u32) << ((bit_index8 >> (c * 8)) & 0xff)
            });
            let bits = [
                _mm_loadu_si128(bits.as_ptr() as *const __m128i),
                _mm_loadu_si128(bits.as_ptr().add(4) as *const __m128i),
            ];
            let extent = node.compute_extent();
            let p = Vec3A::from(node.p);
            let mut lane_bits = [0u32; LANES];
            for (lane, (out, ray)) in lane_bits.iter_mut().zip(rays).enumerate() {
                if entering & (1 << lane) == 0 {
                    continue;
                }
                let scale = extent * ray.inv_direction;
                let shift = (p - ray.origin) * ray.inv_direction;
                let scale = [
                    _mm_set1_ps(scale.x),
                    _mm_set1_ps(scale.y),
                    _mm_set1_ps(scale.z),
                ];
                let shift = [
                    _mm_set1_ps(shift.x),
                    _mm_set1_ps(shift.y),
                    _mm_set1_ps(shift.z),
                ];
                let mut mask = _mm_setzero_si128();
                for half in 0..2 {
                    let t = |q: &[[__m128; 2]; 3], a: usize| {
                        _mm_add_ps(_mm_mul_ps(q[a][half], scale[a]), shift[a])
                    };
                    let entry = _mm_max_ps(t(&near, 0), _mm_max_ps(t(&near, 1), t(&near, 2)));
                    let exit = _mm_min_ps(t(&far, 0), _mm_min_ps(t(&far, 1), t(&far, 2)));
                    let entry = _mm_max_ps(entry, _mm_set1_ps(NODE_T_MIN));
                    let exit = _mm_min_ps(exit, _mm_set1_ps(ray.tmax));
                    let hit = _mm_castps_si128(_mm_cmple_ps(entry, exit));
                    mask = _mm_or_si128(mask, _mm_and_si128(hit, bits[half]));
                }
                mask = _mm_or_si128(mask, _mm_shuffle_epi32(mask, 0b01_00_11_10));
                mask = _mm_or_si128(mask, _mm_shuffle_epi32(mask, 0b10_11_00_01));
                *out = _mm_cvtsi128_si32(mask) as u32;
            }
            lane_bits
        }
    }

    /// [`crate::bvh::surface_hit`] for every lane at once, four at a time (unused lanes compute values nobody
    /// reads): the same operations per lane as glam's `Vec3A` cross and dot products (no fused multiply-adds; a dot product
    /// sums x and y, then z), so the same bits.
    #[inline(always)]
    fn triangle_hits_sse2(
        triangle: &Triangle,
        rays: &[ObRay; LANES],
        testing: u32,
    ) -> [f32; LANES] {
        let mut t = [f32::INFINITY; LANES];
        for (half, (t, rays)) in t.chunks_exact_mut(4).zip(rays.chunks_exact(4)).enumerate() {
            if testing >> (4 * half) & 0b1111 != 0 {
                t.copy_from_slice(&triangle_hits4(triangle, rays));
            }
        }
        t
    }

    /// [`triangle_hits`] for four rays.
    #[inline(always)]
    fn triangle_hits4(triangle: &Triangle, rays: &[ObRay]) -> [f32; 4] {
        let e1 = triangle.v0 - triangle.v1;
        let e2 = triangle.v2 - triangle.v0;
        let n = e1.cross(e2);
        // SAFETY: SSE2 is part of every x86-64 target.
        unsafe {
            let lanes = |f: &dyn Fn(&ObRay) -> f32| {
                _mm_setr_ps(f(&rays[0]), f(&rays[1]), f(&rays[2]), f(&rays[3]))
            };
            let o = [
                lanes(&|r| r.origin.x),
                lanes(&|r| r.origin.y),
                lanes(&|r| r.origin.z),
            ];
            let d = [
                lanes(&|r| r.direction.x),
                lanes(&|r| r.direction.y),
                lanes(&|r| r.direction.z),
            ];
            let (tmin, tmax) = (lanes(&|r| r.tmin), lanes(&|r| r.tmax));
            let splat = |v: Vec3A| [_mm_set1_ps(v.x), _mm_set1_ps(v.y), _mm_set1_ps(v.z)];
            let (v0, e1, e2, n) = (splat(triangle.v0), splat(e1), splat(e2), splat(n));
            let dot = |a: &[__m128; 3], b: &[__m128; 3]| {
                _mm_add_ps(
                    _mm_add_ps(_mm_mul_ps(a[0], b[0]), _mm_mul_ps(a[1], b[1])),
                    _mm_mul_ps(a[2], b[2]),
                )
            };
            let c = [
                _mm_sub_ps(v0[0], o[0]),
                _mm_sub_ps(v0[1], o[1]),
                _mm_sub_ps(v0[2], o[2]),
            ];
            let r = [
                _mm_sub_ps(_mm_mul_ps(d[1], c[2]), _mm_mul_ps(c[1], d[2])),
                _mm_sub_ps(_mm_mul_ps(d[2], c[0]), _mm_mul_ps(c[2], d[0])),
                _mm_sub_ps(_mm_mul_ps(d[0], c[1]), _mm_mul_ps(c[0], d[1])),
            ];
            let det = dot(&n, &d);
            let (r_e2, r_e1) = (dot(&r, &e2), dot(&r, &e1));
            let sign_bit = _mm_set1_ps(-0.0);
            let sign = _mm_and_ps(det, sign_bit);
            let wrong_side = _mm_and_ps(
                _mm_or_ps(_mm_xor_ps(r_e2, sign), _mm_xor_ps(r_e1, sign)),
                sign_bit,
            );
            let inv_det = _mm_div_ps(_mm_set1_ps(1.0), det);
            let u = _mm_mul_ps(r_e2, inv_det);
            let v = _mm_mul_ps(r_e1, inv_det);
            let w = _mm_sub_ps(_mm_sub_ps(_mm_set1_ps(1.0), u), v);
            let outside = _mm_and_ps(_mm_or_ps(_mm_or_ps(u, v), w), sign_bit);
            let t = _mm_mul_ps(dot(&n, &c), inv_det);
            let zero = _mm_setzero_ps();
            // A set sign bit in either means a miss: spread it over the lane.
            let signed_miss = _mm_castps_si128(_mm_or_ps(wrong_side, outside));
            let miss = _mm_or_ps(
                _mm_castsi128_ps(_mm_srai_epi32(signed_miss, 31)),
                _mm_cmpeq_ps(inv_det, zero),
            );
            let hit = _mm_andnot_ps(
                miss,
                _mm_and_ps(
                    _mm_and_ps(_mm_cmpge_ps(t, tmin), _mm_cmple_ps(t, tmax)),
                    _mm_cmpgt_ps(t, zero),
                ),
            );
            let t = _mm_or_ps(
                _mm_and_ps(hit, t),
                _mm_andnot_ps(hit, _mm_set1_ps(f32::INFINITY)),
            );
            let mut out = [0.0; 4];
            _mm_storeu_ps(out.as_mut_ptr(), t);
            out
        }
    }

    /// [`node_hits_sse2`] with a lane's eight children in one 256-bit register instead of two halves: the
    /// same products, sums, maxima and minima per child, so the same bits.
    // Not `#[target_feature]`, which would keep it from being inlined: it inlines into
    // `traverse_avx2`, whose AVX2 its intrinsics then use.
    #[inline(always)]
    unsafe fn node_hits_avx2(
        node: &CwBvhNode,
        rays: &[ObRay; LANES],
        entering: u32,
        oct_inv4: u32,
        negative: [bool; 3],
    ) -> [u32; LANES] {
        let widen = |q: &[u8; 8]| {
            // SAFETY: reads the array's eight bytes.
            let bytes = unsafe { _mm_loadl_epi64(q.as_ptr() as *const __m128i) };
            _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(bytes))
        };
        let planes = [
            (widen(&node.child_min_x), widen(&node.child_max_x)),
            (widen(&node.child_min_y), widen(&node.child_max_y)),
            (widen(&node.child_min_z), widen(&node.child_max_z)),
        ];
        let pick = |a: usize, far: bool| {
            let (lo, hi) = planes[a];
            if negative[a] != far {
                hi
            } else {
                lo
            }
        };
        let near = [pick(0, false), pick(1, false), pick(2, false)];
        let far = [pick(0, true), pick(1, true), pick(2, true)];
        let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
        let bits: [u32; 8] = std::array::from_fn(|c| {
            (((child_bits8 >> (c * 8)) & 0xff) as u32) << ((bit_index8 >> (c * 8)) & 0xff)
        });
        // SAFETY: reads the array's 32 bytes.
        let bits = unsafe { _mm256_loadu_si256(bits.as_ptr() as *const __m256i) };
        let extent = node.compute_extent();
        let p = Vec3A::from(node.p);
        let mut lane_bits = [0u32; LANES];
        for (lane, (out, ray)) in lane_bits.iter_mut().zip(rays).enumerate() {
            if entering & (1 << lane) == 0 {
                continue;
            }
            let scale = extent * ray.inv_direction;
            let shift = (p - ray.origin) * ray.inv_direction;
            let scale = [
                _mm256_set1_ps(scale.x),
                _mm256_set1_ps(scale.y),
                _mm256_set1_ps(scale.z),
            ];
            let shift = [
                _mm256_set1_ps(shift.x),
                _mm256_set1_ps(shift.y),
                _mm256_set1_ps(shift.z),
            ];
            let t =
                |q: &[__m256; 3], a: usize| _mm256_add_ps(_mm256_mul_ps(q[a], scale[a]), shift[a]);
            let entry = _mm256_max_ps(t(&near, 0), _mm256_max_ps(t(&near, 1), t(&near, 2)));
            let exit = _mm256_min_ps(t(&far, 0), _mm256_min_ps(t(&far, 1), t(&far, 2)));
            let entry = _mm256_max_ps(entry, _mm256_set1_ps(NODE_T_MIN));
            let exit = _mm256_min_ps(exit, _mm256_set1_ps(ray.tmax));
            // `_mm_cmple_ps`'s predicate.
            let hit = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OS>(entry, exit));
            let mask = _mm256_and_si256(hit, bits);
            let mut mask = _mm_or_si128(
                _mm256_castsi256_si128(mask),
                _mm256_extracti128_si256::<1>(mask),
            );
            mask = _mm_or_si128(mask, _mm_shuffle_epi32(mask, 0b01_00_11_10));
            mask = _mm_or_si128(mask, _mm_shuffle_epi32(mask, 0b10_11_00_01));
            *out = _mm_cvtsi128_si32(mask) as u32;
        }
        lane_bits
    }

    /// [`triangle_hits_sse2`] for all eight lanes in one pass of 256-bit registers: the same operations per
    /// lane, so the same bits.
    // Not `#[target_feature]`, which would keep it from being inlined: it inlines into
    // `traverse_avx2`, whose AVX2 its intrinsics then use.
    #[inline(always)]
    unsafe fn triangle_hits_avx2(triangle: &Triangle, rays: &[ObRay; LANES]) -> [f32; LANES] {
        let e1 = triangle.v0 - triangle.v1;
        let e2 = triangle.v2 - triangle.v0;
        let n = e1.cross(e2);
        let lanes = |f: &dyn Fn(&ObRay) -> f32| {
            let v: [f32; LANES] = std::array::from_fn(|l| f(&rays[l]));
            // SAFETY: reads the array's eight floats.
            unsafe { _mm256_loadu_ps(v.as_ptr()) }
        };
        let o = [
            lanes(&|r| r.origin.x),
            lanes(&|r| r.origin.y),
            lanes(&|r| r.origin.z),
        ];
        let d = [
            lanes(&|r| r.direction.x),
            lanes(&|r| r.direction.y),
            lanes(&|r| r.direction.z),
        ];
        let (tmin, tmax) = (lanes(&|r| r.tmin), lanes(&|r| r.tmax));
        let splat = |v: Vec3A| {
            [
                _mm256_set1_ps(v.x),
                _mm256_set1_ps(v.y),
                _mm256_set1_ps(v.z),
            ]
        };
        let (v0, e1, e2, n) = (splat(triangle.v0), splat(e1), splat(e2), splat(n));
        let dot = |a: &[__m256; 3], b: &[__m256; 3]| {
            _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(a[0], b[0]), _mm256_mul_ps(a[1], b[1])),
                _mm256_mul_ps(a[2], b[2]),
            )
        };
        let c = [
            _mm256_sub_ps(v0[0], o[0]),
            _mm256_sub_ps(v0[1], o[1]),
            _mm256_sub_ps(v0[2], o[2]),
        ];
        let r = [
            _mm256_sub_ps(_mm256_mul_ps(d[1], c[2]), _mm256_mul_ps(c[1], d[2])),
            _mm256_sub_ps(_mm256_mul_ps(d[2], c[0]), _mm256_mul_ps(c[2], d[0])),
            _mm256_sub_ps(_mm256_mul_ps(d[0], c[1]), _mm256_mul_ps(c[0], d[1])),
        ];
        let det = dot(&n, &d);
        let (r_e2, r_e1) = (dot(&r, &e2), dot(&r, &e1));
        let sign_bit = _mm256_set1_ps(-0.0);
        let sign = _mm256_and_ps(det, sign_bit);
        let wrong_side = _mm256_and_ps(
            _mm256_or_ps(_mm256_xor_ps(r_e2, sign), _mm256_xor_ps(r_e1, sign)),
            sign_bit,
        );
        let inv_det = _mm256_div_ps(_mm256_set1_ps(1.0), det);
        let u = _mm256_mul_ps(r_e2, inv_det);
        let v = _mm256_mul_ps(r_e1, inv_det);
        let w = _mm256_sub_ps(_mm256_sub_ps(_mm256_set1_ps(1.0), u), v);
        let outside = _mm256_and_ps(_mm256_or_ps(_mm256_or_ps(u, v), w), sign_bit);
        let t = _mm256_mul_ps(dot(&n, &c), inv_det);
        let zero = _mm256_setzero_ps();
        // A set sign bit in either means a miss: spread it over the lane.
        let signed_miss = _mm256_castps_si256(_mm256_or_ps(wrong_side, outside));
        let miss = _mm256_or_ps(
            _mm256_castsi256_ps(_mm256_srai_epi32::<31>(signed_miss)),
            _mm256_cmp_ps::<_CMP_EQ_OQ>(inv_det, zero),
        );
        let hit = _mm256_andnot_ps(
            miss,
            _mm256_and_ps(
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GE_OS>(t, tmin),
                    _mm256_cmp_ps::<_CMP_LE_OS>(t, tmax),
                ),
                _mm256_cmp_ps::<_CMP_GT_OS>(t, zero),
            ),
        );
        let t = _mm256_or_ps(
            _mm256_and_ps(hit, t),
            _mm256_andnot_ps(hit, _mm256_set1_ps(f32::INFINITY)),
        );
        let mut out = [0.0; LANES];
        // SAFETY: writes the array's eight floats.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), t) };
        out
    }
}

/// The same tests one lane at a time, for targets without x86-64's SIMD: obvhs' own node test per ray.
#[cfg(not(target_arch = "x86_64"))]
mod lanes {
    use super::{surface_hit, LaneTests, ObRay, Triangle, LANES};
    use obvhs::cwbvh::node::CwBvhNode;

    /// One lane at a time: obvhs' own node test per ray.
    pub(super) struct Scalar;

    /// The tests every CPU of the target has.
    pub(super) type Baseline = Scalar;

    impl LaneTests for Scalar {
        #[inline(always)]
        fn node_hits(
            node: &CwBvhNode,
            rays: &[ObRay; LANES],
            entering: u32,
            oct_inv4: u32,
            _negative: [bool; 3],
        ) -> [u32; LANES] {
            std::array::from_fn(|l| {
                if entering & (1 << l) != 0 {
                    node.intersect_ray(&rays[l], oct_inv4)
                } else {
                    0
                }
            })
        }

        #[inline(always)]
        fn triangle_hits(
            triangle: &Triangle,
            rays: &[ObRay; LANES],
            _testing: u32,
        ) -> [f32; LANES] {
            std::array::from_fn(|l| surface_hit(triangle, &rays[l]))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;
    /// The SIMD triangle tests (SSE2, and AVX2 where the CPU has it) against the single-ray one on random
    /// triangles and rays, misses, hits behind the origin and near-parallel rays among them.
    #[test]
    fn lanes_triangle_test_matches_the_single_ray_one_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut v = |s: f32| {
            Vec3A::new(
                rng.random_range(-s..s),
                rng.random_range(-s..s),
                rng.random_range(-s..s),
            )
        };
        let mut hits = 0;
        for k in 0..20_000 {
            let tri = Triangle {
                v0: v(1.0),
                v1: v(1.0),
                v2: v(1.0),
            };
            let rays: [ObRay; LANES] = std::array::from_fn(|l| {
                let origin = v(3.0);
                // Every other packet aims at the triangle's centre, so that many rays hit.
                let aim = if (k + l) % 2 == 0 {
                    (tri.v0 + tri.v1 + tri.v2) / 3.0 + v(0.2)
                } else {
                    v(1.0)
                };
                ObRay::new(
                    origin,
                    (aim - origin).normalize(),
                    0.0,
                    if l == 3 { 1.0 } else { 50.0 },
                )
            });
            let testing = (k % 255 + 1) as u32;
            let baseline = <lanes::Baseline as LaneTests>::triangle_hits(&tri, &rays, testing);
            #[cfg(target_arch = "x86_64")]
            // `Avx2` only where the CPU has AVX2, as its doc asks.
            let avx2 = std::arch::is_x86_feature_detected!("avx2")
                .then(|| <lanes::Avx2 as LaneTests>::triangle_hits(&tri, &rays, testing));
            #[cfg(not(target_arch = "x86_64"))]
            let avx2: Option<[f32; LANES]> = None;
            for (l, ray) in rays.iter().enumerate() {
                if testing & (1 << l) == 0 {
                    continue;
                }
                let one = surface_hit(&tri, ray);
                hits += usize::from(one.is_finite());
                assert_eq!(one.to_bits(), baseline[l].to_bits(), "{tri:?} {ray:?}");
                if let Some(avx2) = avx2 {
                    assert_eq!(one.to_bits(), avx2[l].to_bits(), "AVX2: {tri:?} {ray:?}");
                }
            }
        }
        assert!(hits > 10_000, "{hits} hits");
    }
}
