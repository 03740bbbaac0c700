//! Seed 002's person tracker as the paper runs it (§3.2): a particle filter on the hip's 2D position over
//! the horizontal scan's person contour, beside [`HipTracker`](crate::HipTracker)'s direct solve of the
//! same circle model.
//!
//! - **Transition** (Eqs. 6–8): every particle moves by the track's recent velocity, `Δt·v` along `θ`,
//!   plus a spread `ω = (Δt·v + α)·r`, α = 100 mm; `v` and `θ` come from the smoothed track, each
//!   estimate being the mean of the last T = 1 s of estimates. The paper draws `r` uniform in [0, 1]; here
//!   each axis draws it uniform in [−1, 1], since a one-sided spread would push the cloud towards +x, +y.
//! - **Observation** (Eqs. 9–10): a particle's weight is `exp(−E / λ²)` with `E = Σ |dᵢ − R|` over the
//!   contour's returns, in millimetres as the paper's constants are (λ = 50, R = 160 mm); a particle
//!   between the scanner and the contour weighs nothing.
//! - **Estimate**: the weighted mean; then the particles are resampled (systematic resampling).
//!
//! The contour is every background-subtracted return within the gate of the last estimate (hips, legs
//! and a swinging hand alike, as the paper's "human contour points"), or, to start, round the circle fitted
//! to the largest segment. Random draws come from one seeded stream, so the same scans give the same
//! track.
//!
//! Frame: the scanner's (REP-103, x forward, y left), metres.

use glam::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::hip_tracker::{fit_circle, person_segments, HipTrackerSettings, ScanReturn};

/// The filter's constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HipParticleFilterSettings {
    /// Particles.
    pub particles: usize,
    /// λ of the observation model, millimetres (the paper's 50).
    pub lambda_mm: f32,
    /// α of the spread, millimetres (the paper's 100).
    pub alpha_mm: f32,
    /// The smoothing window T, seconds (the paper's 1 s).
    pub history_s: f64,
    /// Seed of the filter's random stream.
    pub seed: u64,
}

impl Default for HipParticleFilterSettings {
    fn default() -> Self {
        HipParticleFilterSettings {
            particles: 500,
            lambda_mm: 50.0,
            alpha_mm: 100.0,
            history_s: 1.0,
            seed: 0,
        }
    }
}

/// A single-person particle filter: the first person found is followed until lost.
#[derive(Clone, Debug)]
pub struct HipParticleFilter {
    settings: HipParticleFilterSettings,
    contour: HipTrackerSettings,
    rng: ChaCha8Rng,
    particles: Vec<Vec2>,
    /// (time, estimate) over the last `history_s`.
    history: Vec<(f64, Vec2)>,
    /// The last two smoothed positions, with their times: the velocity's source.
    smoothed: [Option<(f64, Vec2)>; 2],
    estimate: Option<Vec2>,
}

impl HipParticleFilter {
    /// A filter with no estimate yet; `contour` sets the background subtraction, the segmentation, the
    /// hip radius R and the gate, as for [`HipTracker`](crate::HipTracker).
    pub fn new(settings: HipParticleFilterSettings, contour: HipTrackerSettings) -> Self {
        HipParticleFilter {
            settings,
            contour,
            rng: ChaCha8Rng::seed_from_u64(settings.seed),
            particles: Vec::new(),
            history: Vec::new(),
            smoothed: [None, None],
            estimate: None,
        }
    }

    /// The current estimate of the hip centre, scanner frame, metres.
    pub fn estimate(&self) -> Option<Vec2> {
        self.estimate
    }

    /// Takes the scan at `t_s` (seconds; steps in angular order) and returns the new estimate. A scan with
    /// no contour within the gate drops the track.
    pub fn update(&mut self, t_s: f64, scan: &[ScanReturn]) -> Option<Vec2> {
        let c = self.contour;
        let segments = person_segments(scan, &c);
        // Where the person is looked for: the last estimate, or to start the largest segment's circle.
        let around = self.estimate.or_else(|| {
            segments
                .iter()
                .filter(|seg| seg.len() >= c.min_returns)
                .max_by_key(|seg| seg.len())
                .map(|seg| fit_circle(seg, c.hip_radius_m))
        });
        let contour: Vec<Vec2> = around.map_or_else(Vec::new, |centre| {
            segments
                .iter()
                .flatten()
                .copied()
                .filter(|p| p.distance(centre) <= c.gate_m)
                .collect()
        });
        if contour.len() < c.min_returns {
            self.lose();
            return None;
        }
        let contour = &contour[..];
        if self.particles.is_empty() {
            self.scatter_at(contour);
        } else {
            let (dt_v, theta) = self.motion(t_s);
            let step = dt_v * Vec2::from_angle(theta);
            let spread = dt_v + self.settings.alpha_mm * 1e-3;
            for k in 0..self.particles.len() {
                let r = self.symmetric();
                self.particles[k] += step + spread * r;
            }
        }
        let mut weights = self.weights(contour);
        if weights.iter().sum::<f64>() <= 0.0 {
            // Every particle ran in front of the contour (the person turned towards the scanner faster
            // than the track's velocity said): start again round it.
            self.scatter_at(contour);
            weights = self.weights(contour);
        }
        let total: f64 = weights.iter().sum();
        let estimate = if total > 0.0 {
            self.particles
                .iter()
                .zip(&weights)
                .fold(glam::DVec2::ZERO, |a, (p, &w)| a + p.as_dvec2() * w)
                .as_vec2()
                / total as f32
        } else {
            self.particles.iter().copied().sum::<Vec2>() / self.particles.len() as f32
        };
        self.resample(&weights, total);
        self.remember(t_s, estimate);
        self.estimate = Some(estimate);
        self.estimate
    }

    /// Spreads the particles by α round the contour's centroid pushed back by R.
    fn scatter_at(&mut self, contour: &[Vec2]) {
        let centroid = contour.iter().copied().sum::<Vec2>() / contour.len() as f32;
        let start = centroid + centroid.normalize_or_zero() * self.contour.hip_radius_m;
        let alpha = self.settings.alpha_mm * 1e-3;
        self.particles = (0..self.settings.particles)
            .map(|_| start + alpha * self.symmetric())
            .collect();
    }

    fn lose(&mut self) {
        self.particles.clear();
        self.history.clear();
        self.smoothed = [None, None];
        self.estimate = None;
    }

    /// A uniform draw in [−1, 1]² (x first).
    fn symmetric(&mut self) -> Vec2 {
        let x: f32 = self.rng.random_range(-1.0..=1.0);
        let y: f32 = self.rng.random_range(-1.0..=1.0);
        Vec2::new(x, y)
    }

    /// `Δt·v` (metres) and `θ` (radians) from the last two smoothed positions, to the scan at `t_s`.
    fn motion(&self, t_s: f64) -> (f32, f32) {
        match self.smoothed {
            [Some((t0, p0)), Some((t1, p1))] if t1 > t0 => {
                let v = p1.distance(p0) / (t1 - t0) as f32;
                let dt = (t_s - t1) as f32;
                let d = p1 - p0;
                (dt * v, d.y.atan2(d.x))
            }
            _ => (0.0, 0.0),
        }
    }

    /// Each particle's weight, exp(−E/λ²) (E in millimetres), zero between the scanner and the contour.
    fn weights(&self, contour: &[Vec2]) -> Vec<f64> {
        let radius_mm = f64::from(self.contour.hip_radius_m) * 1e3;
        let lambda2 = f64::from(self.settings.lambda_mm).powi(2);
        let bearings: Vec<f32> = contour.iter().map(|p| p.y.atan2(p.x)).collect();
        let (lo, hi) = bearings
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &b| {
                (lo.min(b), hi.max(b))
            });
        self.particles
            .iter()
            .map(|p| {
                let bearing = p.y.atan2(p.x);
                if (lo..=hi).contains(&bearing) {
                    // The contour's return nearest in bearing: a particle short of it is in front.
                    let nearest = bearings
                        .iter()
                        .zip(contour)
                        .min_by(|a, b| (a.0 - bearing).abs().total_cmp(&(b.0 - bearing).abs()))
                        .map(|(_, q)| q.length())
                        .unwrap_or(0.0);
                    if p.length() < nearest {
                        return 0.0;
                    }
                }
                let e: f64 = contour
                    .iter()
                    .map(|q| (f64::from(p.distance(*q)) * 1e3 - radius_mm).abs())
                    .sum();
                (-e / lambda2).exp()
            })
            .collect()
    }

    /// Systematic resampling: one draw, N equally spaced pointers into the cumulative weights.
    fn resample(&mut self, weights: &[f64], total: f64) {
        let n = self.particles.len();
        let offset: f64 = self.rng.random_range(0.0..1.0);
        if total <= 0.0 || !total.is_finite() {
            return;
        }
        let mut next = Vec::with_capacity(n);
        let mut cumulative = weights[0] / total;
        let mut i = 0;
        for k in 0..n {
            let u = (k as f64 + offset) / n as f64;
            while u > cumulative && i + 1 < n {
                i += 1;
                cumulative += weights[i] / total;
            }
            next.push(self.particles[i]);
        }
        self.particles = next;
    }

    /// Adds the estimate to the window and the window's mean to the smoothed track.
    fn remember(&mut self, t_s: f64, estimate: Vec2) {
        self.history.push((t_s, estimate));
        let window = self.settings.history_s;
        self.history.retain(|(t, _)| t_s - t <= window);
        let mean = self.history.iter().map(|(_, p)| *p).sum::<Vec2>() / self.history.len() as f32;
        self.smoothed = [self.smoothed[1], Some((t_s, mean))];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hip_tracker::tests::scan_of;

    #[test]
    fn follows_a_hip_walking_across_and_is_deterministic() {
        // A hip of the model's radius walking at 1 m/s across the scanner's view, scanned at 40 Hz.
        let track = |seed: u64| {
            let mut f = HipParticleFilter::new(
                HipParticleFilterSettings {
                    seed,
                    ..Default::default()
                },
                HipTrackerSettings::default(),
            );
            let mut errors = Vec::new();
            for k in 0..120 {
                let t = k as f64 / 40.0;
                let truth = Vec2::new(2.0, -1.5 + t as f32);
                let e = f.update(t, &scan_of(truth, 0.16)).expect("in view");
                errors.push(e.distance(truth));
            }
            errors
        };
        let errors = track(7);
        // Once the velocity is learnt (after the 1 s window), within the spread's few centimetres.
        let settled = &errors[60..];
        let mean = settled.iter().sum::<f32>() / settled.len() as f32;
        assert!(mean < 0.05, "mean error {mean} m");
        assert!(settled.iter().all(|&e| e < 0.12), "{settled:?}");
        assert_eq!(errors, track(7), "the same seed gives the same track");
        assert_ne!(errors, track(8));
    }

    #[test]
    fn loses_a_hip_that_leaves_the_gate_and_finds_the_next() {
        let mut f = HipParticleFilter::new(Default::default(), HipTrackerSettings::default());
        assert_eq!(f.update(0.0, &scan_of(Vec2::new(9.0, 9.0), 0.17)), None);
        assert!(f
            .update(0.025, &scan_of(Vec2::new(2.0, 0.5), 0.16))
            .is_some());
        assert_eq!(f.update(0.05, &scan_of(Vec2::new(3.5, -1.0), 0.16)), None);
        let e = f
            .update(0.075, &scan_of(Vec2::new(3.5, -1.0), 0.16))
            .expect("found again");
        assert!(e.distance(Vec2::new(3.5, -1.0)) < 0.1, "{e}");
    }

    #[test]
    fn no_particle_survives_in_front_of_the_contour() {
        let truth = Vec2::new(2.0, 0.0);
        let scan = scan_of(truth, 0.16);
        let contour = &person_segments(&scan, &HipTrackerSettings::default())[0];
        let mut f = HipParticleFilter::new(Default::default(), HipTrackerSettings::default());
        f.particles = vec![Vec2::new(1.7, 0.0), truth, Vec2::new(2.0, 0.05)];
        let w = f.weights(contour);
        assert_eq!(w[0], 0.0);
        assert!(w[1] > 0.5, "{w:?}");
        assert!(w[1] > w[2]);
    }
}
