//! Seed 002's person tracker on a horizontal scan at hip height: background subtraction, then a circle of
//! the hip's radius fitted to the person's contour.
//!
//! The paper runs a particle filter whose observation model scores a particle by how close every contour
//! point lies to a circle of radius R = 160 mm around it, and forbids particles between the scanner and the
//! contour. This is the same model solved directly: the hip's centre is the point R behind the contour
//! (seen from the scanner) that best fits the circle, found by a few Gauss–Newton steps from the contour's
//! centroid pushed back by R. It is deterministic, which the run's byte-identical output needs.
//!
//! Frame: the scanner's (REP-103, x forward, y left), metres.

use glam::Vec2;

/// One step of a horizontal scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanReturn {
    /// Where the return lies in the scan plane, metres (NaN for no return).
    pub point: Vec2,
    /// Measured range, metres (NaN for no return).
    pub range_m: f32,
    /// Range of the empty room along the same beam, metres (+∞ where the empty room returns nothing).
    pub background_m: f32,
}

/// The tracker's constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HipTrackerSettings {
    /// A return this much shorter than the background is foreground, metres (the paper's background grid
    /// has 10 mm cells; range noise needs a wider margin).
    pub foreground_margin_m: f32,
    /// Neighbouring foreground returns farther apart than this start a new segment, metres.
    pub segment_gap_m: f32,
    /// Fewest returns a segment needs to be a person.
    pub min_returns: usize,
    /// Hip radius of the circle model, metres (the paper's R = 160 mm).
    pub hip_radius_m: f32,
    /// A tracked person is looked for within this distance of the last estimate, metres.
    pub gate_m: f32,
}

impl Default for HipTrackerSettings {
    fn default() -> Self {
        HipTrackerSettings {
            foreground_margin_m: 0.08,
            segment_gap_m: 0.12,
            min_returns: 4,
            hip_radius_m: 0.16,
            gate_m: 0.6,
        }
    }
}

/// A single-person tracker: the first person found is followed until lost.
#[derive(Clone, Debug)]
pub struct HipTracker {
    settings: HipTrackerSettings,
    estimate: Option<Vec2>,
}

impl HipTracker {
    /// A tracker with no estimate yet.
    pub fn new(settings: HipTrackerSettings) -> HipTracker {
        HipTracker {
            settings,
            estimate: None,
        }
    }

    /// The current estimate of the hip centre, scanner frame, metres.
    pub fn estimate(&self) -> Option<Vec2> {
        self.estimate
    }

    /// Takes one scan (steps in angular order) and returns the new estimate. A scan with no segment within
    /// the gate drops the track, so the next scan picks up whoever is there.
    pub fn update(&mut self, scan: &[ScanReturn]) -> Option<Vec2> {
        let s = self.settings;
        let segments = person_segments(scan, &s);
        let centres: Vec<(Vec2, usize)> = segments
            .iter()
            .filter(|seg| seg.len() >= s.min_returns)
            .map(|seg| (fit_circle(seg, s.hip_radius_m), seg.len()))
            .collect();
        self.estimate = match self.estimate {
            // Keep following: the nearest centre within the gate.
            Some(last) => centres
                .iter()
                .map(|&(c, _)| c)
                .filter(|c| c.distance(last) <= s.gate_m)
                .min_by(|a, b| a.distance(last).total_cmp(&b.distance(last))),
            // Start: the segment with the most returns.
            None => centres.iter().max_by_key(|&&(_, n)| n).map(|&(c, _)| c),
        };
        self.estimate
    }
}

/// The scan's foreground (returns shorter than the background by the margin) cut into runs of neighbouring
/// returns, in angular order: each run one candidate person's contour.
pub fn person_segments(scan: &[ScanReturn], s: &HipTrackerSettings) -> Vec<Vec<Vec2>> {
    let foreground = |r: &ScanReturn| {
        r.range_m.is_finite() && r.range_m < r.background_m - s.foreground_margin_m
    };
    let mut segments: Vec<Vec<Vec2>> = Vec::new();
    let mut current: Vec<Vec2> = Vec::new();
    for r in scan {
        if foreground(r) {
            if current
                .last()
                .is_some_and(|last| last.distance(r.point) > s.segment_gap_m)
            {
                segments.push(std::mem::take(&mut current));
            }
            current.push(r.point);
        } else if !current.is_empty() {
            segments.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        segments.push(current);
    }
    segments
}

/// Centre of the circle of radius `radius` that best fits `points` (seen from the origin: the centre lies
/// behind them).
pub fn fit_circle(points: &[Vec2], radius: f32) -> Vec2 {
    let n = points.len() as f32;
    let centroid = points.iter().copied().sum::<Vec2>() / n;
    let mut c = centroid + centroid.normalize_or_zero() * radius;
    // Gauss–Newton on Σ (|p − c| − R)²: a few steps from a start this close converge.
    for _ in 0..8 {
        let (mut jtj, mut jtr) = (glam::Mat2::ZERO, Vec2::ZERO);
        for p in points {
            let d = c - *p;
            let len = d.length().max(1e-6);
            let j = d / len; // ∂|c − p| / ∂c
            jtj += glam::Mat2::from_cols(j * j.x, j * j.y);
            jtr += j * (len - radius);
        }
        if jtj.determinant().abs() < 1e-9 {
            break;
        }
        let step = jtj.inverse() * jtr;
        c -= step;
        if step.length() < 1e-5 {
            break;
        }
    }
    // The model forbids a centre in front of the contour: keep it behind.
    if c.length() < centroid.length() {
        centroid + centroid.normalize_or_zero() * radius
    } else {
        c
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A scan of an empty room 4 m round with a hip of radius `radius` at `centre`, 0.25° steps over
    /// ±135°.
    pub(crate) fn scan_of(centre: Vec2, radius: f32) -> Vec<ScanReturn> {
        (0..1081)
            .map(|i| {
                let a = ((i as f32) - 540.0) * 0.25f32.to_radians();
                let d = Vec2::new(a.cos(), a.sin());
                // Ray–circle intersection.
                let b = d.dot(centre);
                let disc = b * b - (centre.length_squared() - radius * radius);
                let range = if disc >= 0.0 && b - disc.sqrt() > 0.0 {
                    b - disc.sqrt()
                } else {
                    4.0
                };
                ScanReturn {
                    point: d * range,
                    range_m: range,
                    background_m: 4.0,
                }
            })
            .collect()
    }

    #[test]
    fn finds_a_hip_and_follows_it() {
        let mut t = HipTracker::new(HipTrackerSettings::default());
        assert_eq!(t.update(&scan_of(Vec2::new(9.0, 9.0), 0.17)), None);
        let truth = Vec2::new(2.0, 0.5);
        let e = t.update(&scan_of(truth, 0.16)).unwrap();
        assert!(e.distance(truth) < 0.005, "{e}");
        // A hip wider than the model still lands near its centre (behind the contour, not on it).
        let moved = Vec2::new(2.1, 0.55);
        let e = t.update(&scan_of(moved, 0.2)).unwrap();
        assert!(e.distance(moved) < 0.06, "{e}");
        assert!(e.length() > moved.length() - 0.2);
        // Out of the gate: lost, then found again.
        assert_eq!(
            t.update(&scan_of(Vec2::new(3.5, -1.0), 0.16)).map(|_| ()),
            None
        );
        assert!(t.update(&scan_of(Vec2::new(3.5, -1.0), 0.16)).is_some());
    }
}
