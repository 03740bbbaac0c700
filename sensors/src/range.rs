//! The range measurement model shared by every time-of-flight scanner (rotating LiDARs, planar scanners,
//! the pan scanner): what a sensor reports for a surface at a known true distance.
//!
//! A return is drawn, noised, quantised and gated in a fixed order:
//! 1. a dropout draw (uniform in [0, 1) below `dropout_probability` loses the return),
//! 2. a Gaussian range error (σ = `range_noise_sigma_m`),
//! 3. the noisy range is rounded to `range_resolution_m`,
//! 4. a range outside `[min_range_m, max_range_m]` is no return.
//!
//! Both numbers of steps 1–2 are drawn for every return, lost or not, so one ray's outcome never shifts the
//! draws of the rays after it on the same stream. The intensity is computed from the true path, not the
//! reported range: it models the returned power, which the range error does not change.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use bodyscan_sim::rng::{stream, SimRng, StreamKey};

use crate::profile::RotatingLidarProfile;

/// The two noise numbers of one return, drawn in this order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeDraw {
    /// The return is lost (dropout).
    pub lost: bool,
    /// Gaussian error added to the true range, metres.
    pub error_m: f32,
}

/// A scanner's range model: resolution, gate, noise and dropout, from its profile.
#[derive(Clone, Debug)]
pub struct RangeMeasurement {
    /// Rounding step of reported ranges, metres; 0 = none.
    resolution_m: f32,
    /// Shortest reported range, metres.
    min_range_m: f32,
    /// Longest reported range, metres (also how far rays are cast).
    max_range_m: f32,
    /// Chance that a return is lost, [0, 1).
    dropout_probability: f32,
    /// Range error distribution, metres; `None` where the profile's σ makes no distribution.
    normal: Option<Normal<f32>>,
    /// Noise and dropout on.
    noise: bool,
}

impl RangeMeasurement {
    /// The model of `profile`, with noise and dropout on or off.
    pub fn new(profile: &RotatingLidarProfile, noise: bool) -> RangeMeasurement {
        RangeMeasurement {
            resolution_m: profile.range_resolution_m,
            min_range_m: profile.min_range_m,
            max_range_m: profile.max_range_m,
            dropout_probability: profile.dropout_probability,
            normal: Normal::new(0.0f32, profile.range_noise_sigma_m.max(0.0)).ok(),
            noise,
        }
    }

    /// Longest reported range, metres: rays need not be cast farther.
    pub fn max_range_m(&self) -> f32 {
        self.max_range_m
    }

    /// Whether noise and dropout are on.
    pub fn noisy(&self) -> bool {
        self.noise
    }

    /// The noise stream of one firing group (a LiDAR column, a pan scanner step) of sweep `sweep` of sensor
    /// `sensor_index`; `None` without noise. The same key always gives the same draws.
    pub fn stream(&self, seed: u64, sensor_index: u64, sweep: u64, group: u64) -> Option<SimRng> {
        self.noise.then(|| {
            stream(
                seed,
                StreamKey::RangeNoise {
                    sensor: sensor_index,
                    capture: sweep,
                    group,
                },
            )
        })
    }

    /// Draws the dropout and the range error of one return, in that order, both always.
    pub fn draw(&self, rng: &mut SimRng) -> RangeDraw {
        let lost = rng.random::<f32>() < self.dropout_probability;
        let error_m = self.normal.map_or(0.0, |n| n.sample(rng));
        RangeDraw { lost, error_m }
    }

    /// `range_m` rounded to the resolution, metres.
    #[inline]
    pub fn quantise(&self, range_m: f32) -> f32 {
        if self.resolution_m > 0.0 {
            round_half_away(range_m / self.resolution_m) * self.resolution_m
        } else {
            range_m
        }
    }

    /// The range reported for a surface `true_range_m` away along the beam's path, metres, with `draw`'s
    /// noise when noise is on; `None` when the return is lost or outside the range gate.
    #[inline]
    pub fn report(&self, true_range_m: f32, draw: Option<RangeDraw>) -> Option<f32> {
        let mut range = true_range_m;
        if let Some(d) = draw {
            if d.lost {
                return None;
            }
            range += d.error_m;
        }
        let range = self.quantise(range);
        (self.min_range_m..=self.max_range_m)
            .contains(&range)
            .then_some(range)
    }

    /// Relative intensity of a return: reflectance · cos(incidence) · `gain` / path², path in metres along
    /// the true beam path (folds included). `gain` is the power left after mirrors (1 without).
    #[inline]
    pub fn intensity(reflectance: f32, cos_incidence: f32, gain: f32, path_m: f32) -> f32 {
        reflectance * cos_incidence * gain / (path_m * path_m)
    }
}

/// `x.round()` (halves away from zero), bit for bit, inline: on an x86-64 CPU without SSE4.1 (the
/// target's baseline) `f32::round` is a library call, and it had been a twentieth of a LiDAR ray's cost.
#[inline(always)]
fn round_half_away(x: f32) -> f32 {
    // From 2^23 on every f32 is an integer; NaN and the infinities are their own rounding.
    if x.is_nan() || x.abs() >= 8_388_608.0 {
        return x;
    }
    // Truncation toward zero, exact below 2^23; so is the fraction `x - truncated` and the step.
    let truncated = (x as i32) as f32;
    let rounded = if (x - truncated).abs() >= 0.5 {
        truncated + 1.0f32.copysign(x)
    } else {
        truncated
    };
    // -0.3 rounds to -0.0, as `f32::round` has it.
    rounded.copysign(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::BuiltInProfile;

    fn model(resolution: f32, noise: bool) -> RangeMeasurement {
        let mut p = RotatingLidarProfile::built_in("velodyne_vlp16").unwrap();
        p.range_resolution_m = resolution;
        p.min_range_m = 0.5;
        p.max_range_m = 100.0;
        p.range_noise_sigma_m = 0.02;
        p.dropout_probability = 0.1;
        RangeMeasurement::new(&p, noise)
    }

    #[test]
    fn ranges_round_to_the_resolution() {
        let m = model(0.004, false);
        assert_eq!(m.quantise(1.0), (1.0f32 / 0.004).round() * 0.004);
        assert!((m.quantise(1.0011) - 1.0).abs() < 1e-6);
        assert!((m.quantise(1.0021) - 1.004).abs() < 1e-6);
        assert_eq!(model(0.0, false).quantise(1.234_567), 1.234_567);
    }

    #[test]
    fn rounding_is_f32_round_bit_for_bit() {
        let mut values = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            -2.5,
            0.499_999_97,
            -0.499_999_97,
            8_388_607.5,
            8_388_608.0,
            -8_388_609.0,
            f32::MAX,
            f32::MIN_POSITIVE,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        // Every 4099th bit pattern, both signs, NaNs included.
        values.extend((0..u32::MAX / 4099).map(|k| f32::from_bits(k.wrapping_mul(4099))));
        for x in values {
            let (ours, std) = (round_half_away(x), x.round());
            assert!(
                ours.to_bits() == std.to_bits() || (ours.is_nan() && std.is_nan()),
                "{x:e} ({:#x}): {ours:e}, not {std:e}",
                x.to_bits()
            );
        }
    }

    #[test]
    fn the_gate_keeps_both_edges_and_nothing_beyond() {
        let m = model(0.0, false);
        assert_eq!(m.report(0.5, None), Some(0.5));
        assert_eq!(m.report(100.0, None), Some(100.0));
        assert_eq!(m.report(0.499, None), None);
        assert_eq!(m.report(100.01, None), None);
        // The gate applies to the quantised range: 0.45 rounds up to 0.5 on a 0.25 m grid.
        assert_eq!(model(0.25, false).report(0.45, None), Some(0.5));
        assert_eq!(model(0.25, false).report(0.37, None), None);
    }

    #[test]
    fn noise_adds_the_error_and_dropout_loses_the_return() {
        let m = model(0.0, true);
        let draw = |lost, error_m| Some(RangeDraw { lost, error_m });
        assert_eq!(m.report(2.0, draw(false, 0.25)), Some(2.25));
        assert_eq!(m.report(2.0, draw(true, 0.0)), None);
    }

    #[test]
    fn intensity_is_reflectance_times_cosine_times_gain_over_path_squared() {
        assert_eq!(RangeMeasurement::intensity(0.5, 0.8, 1.0, 2.0), 0.1);
        assert_eq!(RangeMeasurement::intensity(0.5, 1.0, 0.5, 0.5), 1.0);
    }

    #[test]
    fn the_same_stream_key_gives_the_same_draws() {
        let m = model(0.0, true);
        let draws = |group| {
            let mut rng = m.stream(7, 2, 11, group).unwrap();
            (0..50).map(|_| m.draw(&mut rng)).collect::<Vec<_>>()
        };
        assert_eq!(draws(3), draws(3));
        assert_ne!(draws(3), draws(4));
        assert!(model(0.0, false).stream(7, 2, 11, 3).is_none());
        // Dropout near its probability, errors near σ.
        let all: Vec<RangeDraw> = (0..200).flat_map(draws).collect();
        let lost = all.iter().filter(|d| d.lost).count() as f64 / all.len() as f64;
        assert!((lost - 0.1).abs() < 0.02, "dropout {lost}");
        let sigma =
            (all.iter().map(|d| (d.error_m as f64).powi(2)).sum::<f64>() / all.len() as f64).sqrt();
        assert!((sigma - 0.02).abs() < 0.002, "sigma {sigma}");
    }
}
