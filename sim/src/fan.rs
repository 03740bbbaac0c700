//! Closest hits of a fan of rays (rays that leave from about one point) on one mesh, found by projecting
//! the mesh's triangles onto the fan instead of walking a tree.
//!
//! A training sample casts a couple of thousand rays of one LiDAR revolution at one freshly posed body.
//! Refitting the body's tree for them costs more than the rays (0.38 ms for MakeHuman's 26,756 triangles),
//! and the rays then still walk it. Here each triangle is instead projected, through the rays' common
//! point, onto a grid of the rays' directions, and is tested only against the rays its projection can
//! cover. That needs the skinned vertices and no tree at all.
//!
//! **The projection.** Let C be the middle of the rays' origins (every origin within Δ of it), A the unit
//! axis from C toward the mesh's box, U level and V up across it. A point p at depth z = (p − C)·A > 0
//! projects to P(p) = ((p − C)·U, (p − C)·V) / z. A central projection maps a triangle in front of C onto
//! the triangle of its projected corners, so a triangle's projection lies in the box of its corners'
//! projections. A ray from C + δ (|δ| ≤ Δ) along d, with direction point r = (d·U, d·V) / (d·A), crosses
//! depth z at P = r + w / z, w = δ_UV − r δ_A, |w| ≤ Δ (1 + |r|) in each coordinate. The ray is binned at
//! its crossing of depth z*, halfway in 1 / z between the mesh's nearest and farthest vertex, and a hit
//! between depths z_near and z_far lies within Δ (1 + |r|) max(1/z_near − 1/z*, 1/z* − 1/z_far) of it
//! ([`Margin`]). A triangle visits the grid cells its box, grown by that margin, covers and tests the rays
//! in them that lie in it; a ray whose point lies farther than the widest margin outside the box of all
//! the vertices' projections meets no triangle and is not binned.
//!
//! **Passing over most triangles.** A LiDAR's lasers are a degree or more apart, and most triangles lie
//! between two rows of rays. Each vertex gets the rank of the gap between rows it lies in (with the
//! widest margin any triangle can have), or a rank of its own when a row passes within that margin; a
//! triangle whose three ranks agree is passed over after three loads.
//!
//! **The same hits as a tree.** Every triangle a ray can meet is tested with [`crate::bvh`]'s own triangle
//! test against the ray's closest hit so far, and the closest wins: the distance and triangle a traversal
//! finds, bit for bit, except at ties, where two triangles meet the ray within a few units in the last
//! place (at a shared edge or vertex). There the fan keeps the earlier triangle in the given order, a
//! traversal the first one it visits; and a traversal's box tests may round the nearer one away, which
//! a fan never does. Seed 001's training sets come out byte-identical either way.
//!
//! A fan needs the whole mesh in front of C: when a vertex comes within [`NEAREST_DEPTH_M`] + 2Δ of C in
//! depth (a sensor at or inside a person), [`FanCaster::cast`] declines and the caller walks a tree. When
//! the margin is wider than a grid cell (a sensor moving fast past a person close by), the rays are halved
//! in their given order (a LiDAR's columns, so each half spans half the sensor's path and Δ about halves)
//! and each half cast as a fan of its own, twice at most ([`MAX_SPLITS`]); still too wide, it declines.

use glam::{Mat3A, Vec3A, Vec4};
use obvhs::{ray::Ray as ObRay, triangle::Triangle};

use crate::bvh::{corners, query, surface_hit};
use crate::geometry::{Aabb, Ray};

/// Nearest depth a mesh's vertex may have in front of the fan's centre, beyond twice the origins' spread,
/// metres: nearer, the projection's margins grow without bound.
pub const NEAREST_DEPTH_M: f32 = 0.05;

/// Grid cells per ray: more cells than rays, so that most cells a small triangle covers are empty (a
/// LiDAR's rays lie in rows far apart) and a full one holds about one ray.
const CELLS_PER_RAY: usize = 4;

/// Bands of y per ray for the first test of a triangle (see [`Bands`]).
const BANDS_PER_RAY: usize = 16;

/// Most cells in a grid.
const MAX_CELLS: usize = 1 << 16;

/// Largest margin the origins' spread may add to a triangle's box, in cells; beyond it [`FanCaster::cast`]
/// halves the fan.
const MAX_MARGIN_CELLS: f32 = 1.0;

/// Times [`FanCaster::cast`] may halve a fan whose margin is too wide before it declines.
const MAX_SPLITS: u32 = 2;

/// Slack on every projected box, in projected units (tangents) per unit of the box's largest coordinate:
/// a hundred times the rounding of the projections and of the triangle test's edges.
const ROUNDING: f32 = 1e-5;

/// Reusable buffers for casting fans (a mesh's projected corners are a few hundred kilobytes).
#[derive(Default)]
pub struct FanCaster {
    /// The rays taking part, with their closest hit so far (`query.tmax`, `slot`).
    rays: Vec<FanRay>,
    /// Each vertex's projection (x, y), its depth z and 1 / z.
    projected: Vec<Vec4>,
    /// Each vertex's key: the gap between rows of rays it lies in, or its own (see the module doc).
    keys: Vec<u32>,
    /// `binned[cell_start[c]..cell_start[c + 1]]`: the rays whose direction point lies in cell `c`.
    cell_start: Vec<u32>,
    binned: Vec<Binned>,
    /// Buffers for sorting the rays into cells.
    points: Vec<Binned>,
    next: Vec<u32>,
    /// Fans the last [`FanCaster::cast`] cast (more than one where it halved the rays).
    fans: u32,
}

#[derive(Clone, Copy)]
struct FanRay {
    query: ObRay,
    /// Index into the caller's rays.
    index: u32,
    /// Triangle (position in the caller's order) of the closest hit, `u32::MAX` for none.
    slot: u32,
}

/// A ray's direction point in the grid, and the ray (index into [`FanCaster::rays`]).
#[derive(Clone, Copy, Default)]
struct Binned {
    x: f32,
    y: f32,
    ray: u32,
}

/// Fine bands of y over the rays' direction points, and how many of them hold a point below each.
struct Bands {
    min: f32,
    scale: f32,
    /// `below[b]`: bands under band `b` that hold a point.
    below: Vec<u32>,
}

impl Bands {
    fn over(points: &[Binned], min: f32, max: f32) -> Bands {
        let count = (points.len() * BANDS_PER_RAY).min(MAX_CELLS);
        let scale = if max > min {
            count as f32 / (max - min)
        } else {
            0.0
        };
        let mut below = vec![0u32; count + 1];
        let band = |y: f32| (((y - min) * scale) as usize).min(count - 1);
        for p in points {
            below[band(p.y) + 1] = 1;
        }
        for b in 0..count {
            below[b + 1] += below[b];
        }
        Bands { min, scale, below }
    }

    /// For a vertex at `y` whose triangles' margins are at most `margin`: how many bands hold points
    /// below its lowest reach, and below or at its highest reach.
    #[inline(always)]
    fn ranks(&self, y: f32, margin: f32) -> [u32; 2] {
        let last = (self.below.len() - 2) as f32;
        let band = (y - self.min) * self.scale;
        let reach = margin * self.scale;
        // Past either end every point is below, or none: `below[0]` is 0 and `below[last + 1]` all.
        let low = (band - reach).max(0.0).min(last + 1.0);
        let high = (band + reach).max(-1.0).min(last) + 1.0;
        // SAFETY: both are finite (`max` and `min` return the number when the other operand is NaN) and
        // within `0..=last + 1`, which indexes `below`.
        unsafe {
            let (low, high): (u32, u32) = (low.to_int_unchecked(), high.to_int_unchecked());
            [
                *self.below.get_unchecked(low as usize),
                *self.below.get_unchecked(high as usize),
            ]
        }
    }
}

/// The uniform grid over the rays' direction points.
struct Grid {
    min: [f32; 2],
    max: [f32; 2],
    /// Cells per unit, each axis.
    scale: [f32; 2],
    cells: [usize; 2],
    /// A cell's side, projected units.
    side: f32,
}

impl Grid {
    /// About one cell per ray, square in projected units, over the direction points' box.
    fn over(points: &[Binned]) -> Grid {
        let (mut min, mut max) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in points {
            min = [min[0].min(p.x), min[1].min(p.y)];
            max = [max[0].max(p.x), max[1].max(p.y)];
        }
        let extent = [max[0] - min[0], max[1] - min[1]];
        let n = (points.len() * CELLS_PER_RAY).min(MAX_CELLS) as f32;
        let side = (extent[0] * extent[1] / n)
            .sqrt()
            .max(extent[0].max(extent[1]) / n)
            .max(f32::MIN_POSITIVE);
        let cells = extent.map(|e| ((e / side).ceil() as usize).clamp(1, n as usize));
        Grid {
            min,
            max,
            scale: [0, 1].map(|a| {
                if extent[a] > 0.0 {
                    cells[a] as f32 / extent[a]
                } else {
                    0.0
                }
            }),
            cells,
            side,
        }
    }

    /// The cell of a point inside the grid's box.
    #[inline(always)]
    fn cell(&self, x: f32, y: f32) -> usize {
        let ix = (((x - self.min[0]) * self.scale[0]) as usize).min(self.cells[0] - 1);
        let iy = (((y - self.min[1]) * self.scale[1]) as usize).min(self.cells[1] - 1);
        iy * self.cells[0] + ix
    }

    /// The cells `[first, last]` along axis `a` that the interval `[lo, hi]` overlaps; `None` when it
    /// misses the grid.
    #[inline(always)]
    fn span(&self, a: usize, lo: f32, hi: f32) -> Option<(usize, usize)> {
        if hi < self.min[a] || lo > self.max[a] {
            return None;
        }
        let first = ((lo - self.min[a]) * self.scale[a]).max(0.0) as usize;
        let last = ((hi - self.min[a]) * self.scale[a]) as usize;
        Some((first.min(self.cells[a] - 1), last.min(self.cells[a] - 1)))
    }
}

impl FanCaster {
    /// Fans the last [`FanCaster::cast`] cast: 1, or more where its rays' origins lay too far apart.
    pub fn fans(&self) -> u32 {
        self.fans
    }

    /// The closest hit of each ray `rays[i]`, `i` from `which` (each at most once), on the triangles
    /// `triangles` (corner indices into `vertices`, world frame, metres) that lie in `bounds`:
    /// `found(i, position of the triangle in triangles, t)` for each ray that hits, with `t` in
    /// `(0, t_max]`. Returns `false`, having found nothing, when the mesh comes too near the rays' origins
    /// for a fan, or they lie too far apart for four (see the module doc).
    pub(crate) fn cast(
        &mut self,
        rays: &[Ray],
        which: impl IntoIterator<Item = usize>,
        vertices: &[Vec3A],
        triangles: &[[u32; 3]],
        bounds: Aabb,
        mut found: impl FnMut(usize, u32, f32),
    ) -> bool {
        self.rays.clear();
        self.fans = 0;
        self.rays.extend(which.into_iter().map(|i| FanRay {
            query: query(&rays[i]),
            index: i as u32,
            slot: u32::MAX,
        }));
        if self.rays.is_empty() || triangles.is_empty() {
            return true;
        }
        if !self.cast_group(0..self.rays.len(), vertices, triangles, bounds, 0) {
            return false;
        }
        for ray in &self.rays {
            if ray.slot != u32::MAX {
                found(ray.index as usize, ray.slot, ray.query.tmax);
            }
        }
        true
    }

    /// Casts `self.rays[group]` as one fan, or, when their origins lie too far apart for one ([`Margin`]
    /// wider than [`MAX_MARGIN_CELLS`]), as two fans of half the rays each (in the given order: a LiDAR's
    /// columns, and so half the sensor's motion), [`MAX_SPLITS`] deep. Returns `false` when it cannot.
    fn cast_group(
        &mut self,
        group: std::ops::Range<usize>,
        vertices: &[Vec3A],
        triangles: &[[u32; 3]],
        bounds: Aabb,
        splits: u32,
    ) -> bool {
        let (mut lo, mut hi) = (Vec3A::INFINITY, Vec3A::NEG_INFINITY);
        for ray in &self.rays[group.clone()] {
            lo = lo.min(ray.query.origin);
            hi = hi.max(ray.query.origin);
        }
        let centre = 0.5 * (lo + hi);
        // Rounded up: the bound needs every origin within it.
        let spread = 0.5 * (hi - lo).length() * (1.0 + 1e-5) + 1e-7;
        let axis = (Vec3A::from(0.5 * (bounds.min + bounds.max)) - centre).normalize_or_zero();
        if axis == Vec3A::ZERO {
            return false;
        }
        // U level and V up as far as the axis allows: a LiDAR's rows of rays then run along U.
        let level = Vec3A::Z.cross(axis);
        let u = if level.length_squared() > 1e-6 {
            level.normalize()
        } else {
            axis.any_orthonormal_vector()
        };
        let v = axis.cross(u);
        // Rows U, V, A: one product gives a point's three coordinates (three dots cost twice as much).
        let frame = Mat3A::from_cols(u, v, axis).transpose();
        let project = |p: Vec3A| {
            let q = frame * (p - centre);
            let inv_z = 1.0 / q.z;
            let r = q * inv_z;
            Vec4::new(r.x, r.y, q.z, inv_z)
        };

        // Every vertex projected, and the nearest and farthest depths and the largest coordinate of any:
        // with every vertex in front of C, so is every point of every triangle, and the triangle's
        // projection lies within its corners' (tighter than the mesh box's corners, which stand in air).
        self.projected.clear();
        let (mut low, mut high, mut sum) = (Vec4::INFINITY, Vec4::NEG_INFINITY, Vec4::ZERO);
        self.projected.extend(vertices.iter().map(|&p| {
            let p = project(p);
            (low, high, sum) = (low.min(p), high.max(p), sum + p);
            p
        }));
        let (nearest, farthest) = (low.z, high.z);
        let largest = (low.x.abs().max(high.x.abs())).max(low.y.abs().max(high.y.abs()));
        // A NaN declines too (a sum keeps it where a minimum may not).
        if nearest < NEAREST_DEPTH_M + 2.0 * spread || !sum.is_finite() {
            return false;
        }
        // Each ray's direction point is shifted to where the ray crosses the depth z* halfway (in 1 / z)
        // between the nearest and farthest vertex, which leaves the least offset anywhere in the mesh.
        let inv_mid = 0.5 * (1.0 / nearest + 1.0 / farthest);
        let margin = Margin { spread, inv_mid };
        // No triangle's margin is wider: none has a larger coordinate or a nearer or farther corner.
        let widest = margin.of(largest, 1.0 / nearest, 1.0 / farthest);

        // A ray that does not head away from C along the axis stays within Δ of C's depth, short of
        // every vertex, and one whose point lies farther than the widest margin outside the vertices'
        // projections misses every triangle: neither is binned.
        let (x_lo, x_hi) = (low.x - widest, high.x + widest);
        let (y_lo, y_hi) = (low.y - widest, high.y + widest);
        let mut points = std::mem::take(&mut self.points);
        points.clear();
        for (k, ray) in group.clone().zip(&self.rays[group.clone()]) {
            let d = ray.query.direction;
            let dz = d.dot(axis);
            if dz > 0.0 {
                let (x, y) = (d.dot(u) / dz, d.dot(v) / dz);
                let offset = ray.query.origin - centre;
                let (along, depth) = (offset.dot(u), offset.dot(axis));
                let up = offset.dot(v);
                let (x, y) = (
                    x + (along - x * depth) * inv_mid,
                    y + (up - y * depth) * inv_mid,
                );
                if (x >= x_lo) & (x <= x_hi) & (y >= y_lo) & (y <= y_hi) {
                    points.push(Binned {
                        x,
                        y,
                        ray: k as u32,
                    });
                }
            }
        }
        if points.is_empty() {
            self.points = points;
            return true;
        }
        let grid = Grid::over(&points);
        // Origins spread far apart for how near the mesh is (a sensor moving fast past a person close by)
        // grow every triangle's box by many cells: half the rays each, from half the sensor's path, do
        // better.
        if widest > MAX_MARGIN_CELLS * grid.side {
            self.points = points;
            let (n, mid) = (group.len(), group.start + group.len() / 2);
            return splits < MAX_SPLITS
                && n >= 2
                && self.cast_group(group.start..mid, vertices, triangles, bounds, splits + 1)
                && self.cast_group(mid..group.end, vertices, triangles, bounds, splits + 1);
        }
        self.fans += 1;
        // A counting sort of the points by cell.
        let cell_count = grid.cells[0] * grid.cells[1];
        self.cell_start.clear();
        self.cell_start.resize(cell_count + 1, 0);
        for p in &points {
            self.cell_start[grid.cell(p.x, p.y) + 1] += 1;
        }
        for c in 0..cell_count {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.binned.clear();
        self.binned.resize(points.len(), Binned::default());
        self.next.clear();
        self.next.extend_from_slice(&self.cell_start);
        for p in &points {
            let c = grid.cell(p.x, p.y);
            self.binned[self.next[c] as usize] = *p;
            self.next[c] += 1;
        }
        self.points = points;

        // Most triangles lie between two rows of rays (a LiDAR's lasers are a degree or more apart). A
        // vertex whose reach in y (with the largest margin any triangle can have) holds no ray gets the
        // key of the gap it lies in, any other vertex a key of its own: a triangle whose three keys agree
        // lies within one gap and is passed over after three loads.
        let bands = Bands::over(&self.binned, grid.min[1], grid.max[1]);
        self.keys.clear();
        self.keys
            .extend(self.projected.iter().enumerate().map(|(i, p)| {
                let [below, through] = bands.ranks(p.y, widest);
                if below == through {
                    below
                } else {
                    OWN_KEY | i as u32
                }
            }));

        for (slot, t) in triangles.iter().enumerate() {
            let (ka, kb, kc) = corners_of(&self.keys, t);
            // One branch for the two comparisons.
            if (ka ^ kb) | (kb ^ kc) == 0 {
                continue;
            }
            let (a, b, c) = corners_of(&self.projected, t);
            let (low, high) = (a.min(b).min(c), a.max(b).max(c));
            let largest_x = low.x.abs().max(high.x.abs());
            let largest_y = low.y.abs().max(high.y.abs());
            // The nearest corner has the largest 1 / z.
            let margin_x = margin.of(largest_x, high.w, low.w);
            let margin_y = margin.of(largest_y, high.w, low.w);
            let (x0, x1) = (low.x - margin_x, high.x + margin_x);
            let (y0, y1) = (low.y - margin_y, high.y + margin_y);
            let (Some((cx0, cx1)), Some((cy0, cy1))) = (grid.span(0, x0, x1), grid.span(1, y0, y1))
            else {
                continue;
            };
            let mut triangle = None;
            for cy in cy0..=cy1 {
                let row = cy * grid.cells[0];
                let first = self.cell_start[row + cx0] as usize;
                let last = self.cell_start[row + cx1 + 1] as usize;
                for p in &self.binned[first..last] {
                    // One branch, not four: which way each comparison goes is hard to guess.
                    if !((p.x >= x0) & (p.x <= x1) & (p.y >= y0) & (p.y <= y1)) {
                        continue;
                    }
                    let tri = triangle.get_or_insert_with(|| {
                        let (v0, v1, v2) = corners(vertices, t);
                        Triangle { v0, v1, v2 }
                    });
                    let ray = &mut self.rays[p.ray as usize];
                    let hit = surface_hit(tri, &ray.query);
                    if hit < ray.query.tmax {
                        ray.query.tmax = hit;
                        ray.slot = slot as u32;
                    }
                }
            }
        }
        true
    }
}

/// How far a ray's shifted direction point can lie from the projection of its hit (see the module doc).
struct Margin {
    /// Δ: every ray origin lies within it of C, metres.
    spread: f32,
    /// 1 / z* of the shift, 1 / m.
    inv_mid: f32,
}

impl Margin {
    /// The margin along an axis for a box of projections whose largest coordinate there is `largest`,
    /// of points between 1 / `inv_near` and 1 / `inv_far` deep: a ray with direction point r and origin
    /// offset δ crosses depth z at r + w / z, |w| ≤ Δ (1 + |r|) per axis; its shifted point is off by
    /// |w| |1 / z − 1 / z*|, and a ray that hits has |r| ≤ (X + Δ / near) / (1 − Δ / near). Rounding
    /// slack on top.
    #[inline(always)]
    fn of(&self, largest: f32, inv_near: f32, inv_far: f32) -> f32 {
        let off = (inv_near - self.inv_mid)
            .max(self.inv_mid - inv_far)
            .max(0.0);
        let a = self.spread * inv_near;
        let r = (largest + a) / (1.0 - a);
        self.spread * (1.0 + r) * off + ROUNDING * (1.0 + r)
    }
}

/// A vertex key's mark that it is the vertex's own (see [`FanCaster::cast`]).
const OWN_KEY: u32 = 1 << 31;

/// What `per_vertex` holds for a triangle's three corners (`per_vertex` is in the vertices' order).
#[inline(always)]
fn corners_of<T: Copy>(projected: &[T], t: &[u32; 3]) -> (T, T, T) {
    (
        projected[t[0] as usize],
        projected[t[1] as usize],
        projected[t[2] as usize],
    )
}
