//! Seed 003's calibration and metrological characterisation (§5.2, §6): repeated shots at known
//! distances, a least-squares line through them that corrects the instrument's gain and offset, and the
//! figures the paper gives its instrument: per calibration point the spread 2Δ = max − min (Eq. 14) and
//! the uniform distribution's standard uncertainty Δ/√3 (Eq. 15), the expanded uncertainty (k = 2, with
//! the reference's), RMSE (Eq. 16), the largest error and the instrument class (Eq. 17).
//!
//! Distances in metres.

use std::collections::BTreeMap;

use serde::Serialize;

/// The paper's calibration points: the distances the feet were placed at (§5.2, §6.1), metres.
pub const CALIBRATION_POINTS_M: [f64; 4] = [0.780, 0.950, 1.140, 1.400];

/// Standard uncertainty of the reference distance: the paper's tape, "less than 1 mm" (§5.2), which it
/// also takes as the correction's (§6.1), metres. bodyscan's reference (the labels) is exact; keeping the
/// tape's figure makes the expanded uncertainty comparable with the paper's.
pub const REFERENCE_UNCERTAINTY_M: f64 = 0.001;

/// Coverage factor of the expanded uncertainty (a 95 % level).
const COVERAGE_K: f64 = 2.0;

/// One measurement and its reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shot {
    /// What was measured (here a foot): the spread 2Δ is that of repeated shots of one measurand, not
    /// of two feet side by side, whose readings differ by their shapes.
    pub measurand: u64,
    /// The true distance, metres.
    pub reference_m: f64,
    /// The instrument's reading, metres.
    pub measured_m: f64,
}

/// The calibration curve `measured = gain · reference + offset`, fitted by least squares on the
/// calibration shots (the reference is the exact variable), and its inverse, the correction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LinearCalibration {
    /// Slope of the reading against the reference (1 for an instrument without gain error).
    pub gain: f64,
    /// Reading at a zero reference, metres.
    pub offset_m: f64,
}

impl LinearCalibration {
    /// The least-squares line through `shots`; `None` with fewer than two distinct references or a
    /// flat curve (nothing to invert).
    pub fn fit(shots: &[Shot]) -> Option<LinearCalibration> {
        let n = shots.len() as f64;
        let mean_x = shots.iter().map(|s| s.reference_m).sum::<f64>() / n;
        let mean_y = shots.iter().map(|s| s.measured_m).sum::<f64>() / n;
        let (mut sxx, mut sxy) = (0.0, 0.0);
        for s in shots {
            let dx = s.reference_m - mean_x;
            sxx += dx * dx;
            sxy += dx * (s.measured_m - mean_y);
        }
        if shots.len() < 2 || sxx <= 1e-12 {
            return None;
        }
        let gain = sxy / sxx;
        (gain.abs() > 1e-9 && gain.is_finite()).then_some(LinearCalibration {
            gain,
            offset_m: mean_y - gain * mean_x,
        })
    }

    /// The corrected reading: the reference the curve maps to `measured_m`.
    pub fn correct(&self, measured_m: f64) -> f64 {
        (measured_m - self.offset_m) / self.gain
    }
}

/// One calibration point's figures, after correction.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointFigures {
    /// The calibration point, metres.
    pub nominal_m: f64,
    /// Shots there.
    pub shots: usize,
    /// Distinct measurands among them.
    pub measurands: usize,
    /// Mean reference of those shots (each foot's own true distance), metres.
    pub mean_reference_m: f64,
    /// Mean reading before correction, metres.
    pub mean_uncorrected_m: f64,
    /// Mean corrected reading, metres.
    pub mean_corrected_m: f64,
    /// 2Δ = max − min of the corrected readings of one measurand (Eq. 14), the largest over the
    /// point's measurands, metres.
    pub two_delta_m: f64,
    /// u = Δ/√3 (Eq. 15), metres.
    pub standard_uncertainty_m: f64,
    /// U = k·√(u² + u_ref²), k = 2, metres.
    pub expanded_uncertainty_m: f64,
    /// Largest |corrected − reference| there, metres.
    pub max_abs_error_m: f64,
}

/// An instrument characterised as the paper characterises its own.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Characterisation {
    /// The fitted curve.
    pub calibration: LinearCalibration,
    /// Per calibration point, nearest first.
    pub points: Vec<PointFigures>,
    /// Shots over every point.
    pub shots: usize,
    /// RMSE of the readings before correction, metres.
    pub uncorrected_rmse_m: f64,
    /// Largest |reading − reference| before correction, metres.
    pub uncorrected_max_abs_error_m: f64,
    /// RMSE after correction (Eq. 16), metres.
    pub rmse_m: f64,
    /// Largest |corrected − reference| (§5.2's "maximum error"), metres.
    pub max_abs_error_m: f64,
    /// 1 − Σ(corrected − reference)² / Σ(reference − mean)²: how close the corrected curve lies to the
    /// bisector (the paper's Fig. 7 gives R² = 0.994).
    pub r_squared: f64,
    /// The largest point's U (the paper reports U at 1.4 m, its largest), metres.
    pub expanded_uncertainty_m: f64,
    /// Full scale: the farthest calibration point, metres.
    pub full_scale_m: f64,
    /// Eq. 17 before rounding: largest error / full scale · 100.
    pub class_value: f64,
    /// Eq. 17 rounded to the nearest 0.5, as the paper states it.
    pub instrument_class: f64,
    /// Eq. 17 rounded up to the next 0.5, as accuracy classes are usually given.
    pub instrument_class_rounded_up: f64,
}

/// Eq. 17 for a largest error and full scale: (the value, rounded to the nearest 0.5, rounded up to
/// the next 0.5).
pub fn instrument_class(max_abs_error_m: f64, full_scale_m: f64) -> (f64, f64, f64) {
    let value = max_abs_error_m / full_scale_m * 100.0;
    // A hair below each step so that an exact 1.5 is class 1.5, not 2, when rounding up.
    let up = ((2.0 * value) - 1e-9).ceil().max(0.0) / 2.0;
    (value, (2.0 * value).round() / 2.0, up)
}

/// Fits the calibration on every shot of `points` (calibration point, its shots) and characterises the
/// corrected instrument, with `reference_uncertainty_m` the reference's standard uncertainty. `None`
/// when the shots do not determine a line (fewer than two distinct distances).
pub fn characterise(
    points: &[(f64, Vec<Shot>)],
    reference_uncertainty_m: f64,
) -> Option<Characterisation> {
    let all: Vec<Shot> = points.iter().flat_map(|(_, s)| s.iter().copied()).collect();
    let calibration = LinearCalibration::fit(&all)?;
    let corrected = |s: &Shot| calibration.correct(s.measured_m);
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (sum, n) = v.fold((0.0, 0usize), |(a, n), x| (a + x, n + 1));
        sum / n as f64
    };
    let rms = |v: &mut dyn Iterator<Item = f64>| mean(&mut v.map(|e| e * e)).sqrt();
    let largest = |v: &mut dyn Iterator<Item = f64>| v.map(f64::abs).fold(0.0, f64::max);
    let mut figures: Vec<PointFigures> = points
        .iter()
        .filter(|(_, shots)| !shots.is_empty())
        .map(|(nominal_m, shots)| {
            let mut spans: BTreeMap<u64, (f64, f64)> = BTreeMap::new();
            for s in shots {
                let c = corrected(s);
                let span = spans
                    .entry(s.measurand)
                    .or_insert((f64::INFINITY, f64::NEG_INFINITY));
                *span = (span.0.min(c), span.1.max(c));
            }
            let two_delta_m = spans.values().map(|(lo, hi)| hi - lo).fold(0.0, f64::max);
            let standard_uncertainty_m = 0.5 * two_delta_m / 3f64.sqrt();
            PointFigures {
                nominal_m: *nominal_m,
                shots: shots.len(),
                measurands: spans.len(),
                mean_reference_m: mean(&mut shots.iter().map(|s| s.reference_m)),
                mean_uncorrected_m: mean(&mut shots.iter().map(|s| s.measured_m)),
                mean_corrected_m: mean(&mut shots.iter().map(corrected)),
                two_delta_m,
                standard_uncertainty_m,
                expanded_uncertainty_m: COVERAGE_K
                    * standard_uncertainty_m.hypot(reference_uncertainty_m),
                max_abs_error_m: largest(&mut shots.iter().map(|s| corrected(s) - s.reference_m)),
            }
        })
        .collect();
    figures.sort_by(|a, b| a.nominal_m.total_cmp(&b.nominal_m));
    let max_abs_error_m = largest(&mut all.iter().map(|s| corrected(s) - s.reference_m));
    let mean_reference = mean(&mut all.iter().map(|s| s.reference_m));
    let residual: f64 = all
        .iter()
        .map(|s| (corrected(s) - s.reference_m).powi(2))
        .sum();
    let spread: f64 = all
        .iter()
        .map(|s| (s.reference_m - mean_reference).powi(2))
        .sum();
    let full_scale_m = figures.last().map_or(0.0, |p| p.nominal_m);
    let (class_value, instrument_class, instrument_class_rounded_up) =
        instrument_class(max_abs_error_m, full_scale_m);
    Some(Characterisation {
        calibration,
        shots: all.len(),
        uncorrected_rmse_m: rms(&mut all.iter().map(|s| s.measured_m - s.reference_m)),
        uncorrected_max_abs_error_m: largest(&mut all.iter().map(|s| s.measured_m - s.reference_m)),
        rmse_m: rms(&mut all.iter().map(|s| corrected(s) - s.reference_m)),
        max_abs_error_m,
        r_squared: 1.0 - residual / spread,
        expanded_uncertainty_m: figures
            .iter()
            .map(|p| p.expanded_uncertainty_m)
            .fold(0.0, f64::max),
        full_scale_m,
        class_value,
        instrument_class,
        instrument_class_rounded_up,
        points: figures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_calibration_recovers_a_known_gain_and_offset() {
        // An instrument that reads 1.3 × the distance − 0.12 m, with ±2 mm of alternating scatter.
        let points: Vec<(f64, Vec<Shot>)> = CALIBRATION_POINTS_M
            .iter()
            .map(|&d| {
                let shots = (0..50)
                    .map(|k| Shot {
                        measurand: 0,
                        reference_m: d,
                        measured_m: 1.3 * d - 0.12 + if k % 2 == 0 { 0.002 } else { -0.002 },
                    })
                    .collect();
                (d, shots)
            })
            .collect();
        let c = characterise(&points, REFERENCE_UNCERTAINTY_M).unwrap();
        assert!((c.calibration.gain - 1.3).abs() < 1e-12, "{c:?}");
        assert!((c.calibration.offset_m + 0.12).abs() < 1e-12);
        assert_eq!(c.shots, 200);
        assert_eq!(c.points.len(), 4);
        // Corrected, every shot is 2 mm / 1.3 off: that is the RMSE and the largest error.
        let e = 0.002 / 1.3;
        assert!((c.rmse_m - e).abs() < 1e-12 && (c.max_abs_error_m - e).abs() < 1e-12);
        for p in &c.points {
            assert!((p.two_delta_m - 2.0 * e).abs() < 1e-12);
            assert!((p.standard_uncertainty_m - e / 3f64.sqrt()).abs() < 1e-12);
            let u = 2.0 * (e * e / 3.0 + 1e-6).sqrt();
            assert!((p.expanded_uncertainty_m - u).abs() < 1e-12);
            assert!((p.mean_corrected_m - p.nominal_m).abs() < 1e-12);
        }
        assert!(c.uncorrected_max_abs_error_m > 0.29 && c.r_squared > 0.9999);
        assert_eq!(c.full_scale_m, 1.4);
        assert!(
            LinearCalibration::fit(&points[0].1).is_none(),
            "one distance"
        );
        // Two feet read 10 mm apart, each steady: the spread is each foot's, not the pair's.
        let feet: Vec<(f64, Vec<Shot>)> = [0.78, 1.4]
            .iter()
            .map(|&d| {
                let shots = (0..20)
                    .map(|k| Shot {
                        measurand: k % 2,
                        reference_m: d,
                        measured_m: d + 0.01 * (k % 2) as f64,
                    })
                    .collect();
                (d, shots)
            })
            .collect();
        let c = characterise(&feet, 0.0).unwrap();
        assert!(c
            .points
            .iter()
            .all(|p| p.two_delta_m < 1e-12 && p.measurands == 2));
        assert!((c.max_abs_error_m - 0.005).abs() < 1e-12);
    }

    #[test]
    fn the_class_is_eq_17_rounded() {
        // The paper's Table 3 at a 1.4 m full scale: 2.2 cm is 1.57 (class 1.5 to the nearest 0.5, 2
        // rounded up), 1.9 cm 1.36 (1.5 either way), 2.8 cm 2.0 (2 either way).
        let (v, nearest, up) = instrument_class(0.022, 1.4);
        assert!((v - 1.5714).abs() < 1e-3 && nearest == 1.5 && up == 2.0);
        assert_eq!(instrument_class(0.019, 1.4).1, 1.5);
        assert_eq!(instrument_class(0.019, 1.4).2, 1.5);
        assert_eq!(instrument_class(0.028, 1.4).1, 2.0);
        assert_eq!(instrument_class(0.028, 1.4).2, 2.0);
        assert_eq!(instrument_class(0.021, 1.4).2, 1.5, "exactly 1.5");
    }
}
