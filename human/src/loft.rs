//! Closed tubes lofted through cross-section rings: the building block of the procedural skin.
//!
//! A piece is a run of superellipse rings along a straight axis, interpolated between a few stations,
//! with a dome at each end closing it. Every piece is closed and wound counter-clockwise seen from
//! outside, whatever its dimensions, so pieces can overlap freely and each still bounds a volume.

use std::f32::consts::{FRAC_PI_2, TAU};

use glam::Vec3;

/// A cross-section the loft passes through.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Station {
    /// Position along the axis from the loft's origin, metres.
    pub s: f32,
    /// Half extent along the loft's `u` axis, metres.
    pub half_u: f32,
    /// Half extent along `v = axis × u`, metres.
    pub half_v: f32,
    /// Shift of the ring centre off the axis, body frame, metres.
    pub offset: Vec3,
    /// Ring intervals from the previous station to this one (ignored on the first station).
    pub steps: usize,
}

impl Station {
    /// A station at `s` with half extents `half_u`, `half_v`, centred on the axis.
    pub fn new(s: f32, half_u: f32, half_v: f32, steps: usize) -> Station {
        Station {
            s,
            half_u,
            half_v,
            offset: Vec3::ZERO,
            steps,
        }
    }

    /// The same station with its centre moved by `offset`.
    pub fn shifted(self, offset: Vec3) -> Station {
        Station { offset, ..self }
    }
}

/// A closed lofted piece.
#[derive(Clone, Debug)]
pub(crate) struct Loft {
    /// Where `s = 0` is, body frame.
    pub origin: Vec3,
    /// Unit direction of increasing `s`.
    pub axis: Vec3,
    /// Unit direction of each ring's first half extent, perpendicular to `axis`.
    pub u: Vec3,
    /// At least one, in increasing `s`.
    pub stations: Vec<Station>,
    /// Length of the dome before the first station, metres (0 gives a flat end).
    pub start_cap_m: f32,
    /// Length of the dome after the last station, metres.
    pub end_cap_m: f32,
    /// Rings in each dome, besides its pole.
    pub cap_rings: usize,
    /// Vertices per ring; a multiple of 4 so that ring vertices sit exactly on both half extents. The body
    /// uses 12–24: the flat facets then stay within ~1.5 mm of the smooth section, well under a LiDAR's
    /// range noise, and the mesh stays small (12 k triangles), which is what posing and tracing cost.
    pub ring_vertices: usize,
    /// Superellipse exponent: 2 is an ellipse, larger is boxier.
    pub exponent: f32,
}

/// The mesh of one piece: vertex positions (body frame) and triangles indexing them.
pub(crate) struct LoftMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// One ring before it is turned into vertices.
#[derive(Clone, Copy)]
struct RingShape {
    s: f32,
    half_u: f32,
    half_v: f32,
    offset: Vec3,
}

impl Loft {
    /// Triangulates the piece: the start pole, the rings, the end pole; side quads split in two, fans at
    /// the poles.
    pub fn build(&self) -> LoftMesh {
        debug_assert!(!self.stations.is_empty());
        debug_assert!(self.ring_vertices >= 8 && self.ring_vertices.is_multiple_of(4));
        debug_assert!((self.axis.dot(self.u)).abs() < 1e-5);
        let rings = self.rings();
        let n = self.ring_vertices;
        // u × v = axis, so walking a ring by increasing angle goes counter-clockwise about the axis and
        // the side quads (below) face outward.
        let v = self.axis.cross(self.u);
        let exponent = 2.0 / self.exponent;
        let directions: Vec<(f32, f32)> = (0..n)
            .map(|i| {
                let (sin, cos) = (TAU * i as f32 / n as f32).sin_cos();
                // Snap the quarter points so that extents land exactly on `half_u` and `half_v`.
                let snap = |x: f32| if x.abs() < 1e-6 { 0.0 } else { x };
                (
                    superellipse(snap(cos), exponent),
                    superellipse(snap(sin), exponent),
                )
            })
            .collect();

        let first = self.stations[0];
        let last = self.stations[self.stations.len() - 1];
        let mut positions = Vec::with_capacity(rings.len() * n + 2);
        positions.push(self.origin + self.axis * (first.s - self.start_cap_m) + first.offset);
        for ring in &rings {
            let centre = self.origin + self.axis * ring.s + ring.offset;
            positions.extend(
                directions
                    .iter()
                    .map(|&(cu, cv)| centre + self.u * (ring.half_u * cu) + v * (ring.half_v * cv)),
            );
        }
        positions.push(self.origin + self.axis * (last.s + self.end_cap_m) + last.offset);

        let end_pole = (positions.len() - 1) as u32;
        let ring_start = |r: usize| (1 + r * n) as u32;
        let mut triangles = Vec::with_capacity(2 * n * rings.len());
        for i in 0..n as u32 {
            let j = (i + 1) % n as u32;
            triangles.push([0, ring_start(0) + j, ring_start(0) + i]);
        }
        for r in 0..rings.len() - 1 {
            let (lo, hi) = (ring_start(r), ring_start(r + 1));
            for i in 0..n as u32 {
                let j = (i + 1) % n as u32;
                triangles.push([lo + i, lo + j, hi + j]);
                triangles.push([lo + i, hi + j, hi + i]);
            }
        }
        let top = ring_start(rings.len() - 1);
        for i in 0..n as u32 {
            let j = (i + 1) % n as u32;
            triangles.push([end_pole, top + i, top + j]);
        }
        LoftMesh {
            positions,
            triangles,
        }
    }

    /// Ring shapes from the start dome through the stations to the end dome.
    fn rings(&self) -> Vec<RingShape> {
        let st = &self.stations;
        let xs: Vec<f32> = st.iter().map(|s| s.s).collect();
        let channels: [Vec<f32>; 5] = [
            st.iter().map(|s| s.half_u).collect(),
            st.iter().map(|s| s.half_v).collect(),
            st.iter().map(|s| s.offset.x).collect(),
            st.iter().map(|s| s.offset.y).collect(),
            st.iter().map(|s| s.offset.z).collect(),
        ];
        let slopes = channels.clone().map(|ys| monotone_slopes(&xs, &ys));

        let dome = |station: &Station, k: usize, sign: f32, cap: f32| {
            let phi = FRAC_PI_2 * k as f32 / (self.cap_rings + 1) as f32;
            RingShape {
                s: station.s + sign * cap * phi.sin(),
                half_u: station.half_u * phi.cos(),
                half_v: station.half_v * phi.cos(),
                offset: station.offset,
            }
        };
        let mut rings = Vec::new();
        for k in (1..=self.cap_rings).rev() {
            rings.push(dome(&st[0], k, -1.0, self.start_cap_m));
        }
        rings.push(RingShape {
            s: st[0].s,
            half_u: st[0].half_u,
            half_v: st[0].half_v,
            offset: st[0].offset,
        });
        for i in 1..st.len() {
            let steps = st[i].steps.max(1);
            for step in 1..=steps {
                let x = xs[i - 1] + (xs[i] - xs[i - 1]) * step as f32 / steps as f32;
                let at = |c: usize| hermite(&xs, &channels[c], &slopes[c], i - 1, x);
                rings.push(RingShape {
                    s: x,
                    half_u: at(0),
                    half_v: at(1),
                    offset: Vec3::new(at(2), at(3), at(4)),
                });
            }
        }
        let last = &st[st.len() - 1];
        for k in 1..=self.cap_rings {
            rings.push(dome(last, k, 1.0, self.end_cap_m));
        }
        rings
    }
}

/// `sign(x) · |x|^e`: a superellipse coordinate from a circle coordinate.
fn superellipse(x: f32, e: f32) -> f32 {
    x.signum() * x.abs().powf(e)
}

/// Tangent slopes for a monotone cubic Hermite interpolant through `(xs, ys)` (Fritsch–Butland:
/// weighted harmonic mean of neighbouring secants, zero at local extrema), so that the profile never
/// overshoots a station: a station that is a maximum stays the maximum. End slopes are zero so that
/// the profile meets the end domes smoothly.
fn monotone_slopes(xs: &[f32], ys: &[f32]) -> Vec<f32> {
    let n = xs.len();
    let mut m = vec![0.0; n];
    for i in 1..n.saturating_sub(1) {
        let (h0, h1) = (xs[i] - xs[i - 1], xs[i + 1] - xs[i]);
        let (d0, d1) = ((ys[i] - ys[i - 1]) / h0, (ys[i + 1] - ys[i]) / h1);
        if d0 * d1 > 0.0 {
            let (w0, w1) = (2.0 * h1 + h0, h1 + 2.0 * h0);
            m[i] = (w0 + w1) / (w0 / d0 + w1 / d1);
        }
    }
    m
}

/// The Hermite interpolant of interval `i` at `x`.
fn hermite(xs: &[f32], ys: &[f32], slopes: &[f32], i: usize, x: f32) -> f32 {
    let h = xs[i + 1] - xs[i];
    let t = (x - xs[i]) / h;
    let (t2, t3) = (t * t, t * t * t);
    (2.0 * t3 - 3.0 * t2 + 1.0) * ys[i]
        + (t3 - 2.0 * t2 + t) * h * slopes[i]
        + (-2.0 * t3 + 3.0 * t2) * ys[i + 1]
        + (t3 - t2) * h * slopes[i + 1]
}
