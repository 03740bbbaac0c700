//! `bodyscan eval RECORDING.mcap --estimator seed004_height`: seed 004's height estimate (§3.2) for each
//! person in each sweep of each LiDAR, scored against the person's stature label, by distance, with the
//! paper's Table 1 beside it.
//!
//! The estimator ([`bodyscan_estimators::estimate_height`]) sees a person's points and the sweep's
//! background (the points on nobody), as the paper's change detection gives them; the segmentation here
//! is the recording's own (each point's instance id), so this scores the height rule and the sensor, not
//! a detector.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use serde::Serialize;

use bodyscan_estimators::estimate_height;
use bodyscan_export::{read_people_sweeps, Background};

use super::eval::{binned, mean, BinMetric};
use crate::plot::{line_chart, Line, PALETTE};

/// Fewest points of a person that make a measurement.
pub const MIN_POINTS: usize = 20;

/// Seed 004's Table 1: the distance to the user (m) and the height estimated there (cm), for a user of
/// 172 cm.
pub const PAPER_TABLE_1: [(f64, f64); 12] = [
    (1.25, 171.0),
    (1.51, 170.0),
    (1.75, 169.0),
    (2.04, 173.0),
    (2.28, 174.0),
    (2.54, 175.0),
    (2.90, 166.0),
    (3.20, 168.0),
    (3.82, 171.0),
    (4.50, 167.0),
    (5.35, 173.0),
    (5.92, 168.0),
];

/// The paper's user's height, cm.
pub const PAPER_USER_CM: f64 = 172.0;

/// One estimate.
#[derive(Clone, Debug, Serialize)]
pub struct HeightMeasurement {
    /// Sweep index.
    pub sweep: u64,
    /// Person id.
    pub person: u32,
    /// Ground distance from the sensor, metres.
    pub ground_distance_m: f64,
    /// The person's stature label, cm.
    pub stature_cm: f64,
    /// The estimate, cm.
    pub estimate_cm: f64,
    /// The person's points in the sweep.
    pub points: usize,
}

/// Error figures of a set of estimates, cm.
#[derive(Clone, Debug, Serialize)]
pub struct HeightErrors {
    /// Mean of estimate − truth (the paper's "mean error": its Table 1 gives −1.58).
    pub mean_error_cm: f64,
    /// Mean of |estimate − truth|.
    pub mean_abs_error_cm: f64,
    /// Root mean square error.
    pub rmse_cm: f64,
    /// Largest |estimate − truth|.
    pub max_abs_error_cm: f64,
}

impl HeightErrors {
    fn of(errors: &[f64]) -> HeightErrors {
        HeightErrors {
            mean_error_cm: mean(errors),
            mean_abs_error_cm: mean(&errors.iter().map(|e| e.abs()).collect::<Vec<_>>()),
            rmse_cm: mean(&errors.iter().map(|e| e * e).collect::<Vec<_>>()).sqrt(),
            max_abs_error_cm: errors.iter().map(|e| e.abs()).fold(0.0, f64::max),
        }
    }
}

/// One person's estimates over the recording.
#[derive(Clone, Debug, Serialize)]
pub struct PersonHeights {
    /// Person id.
    pub person: u32,
    /// Mean ground distance from the sensor, metres.
    pub ground_distance_m: f64,
    /// How far their ground distance ranged, metres (0 for someone standing still).
    pub distance_range_m: f64,
    /// Their stature label, cm.
    pub stature_cm: f64,
    /// Mean, lowest and highest estimate, cm.
    pub mean_estimate_cm: f64,
    pub min_estimate_cm: f64,
    pub max_estimate_cm: f64,
    /// Sweeps measured.
    pub measurements: usize,
}

/// People who stayed within this ground distance range are listed one by one, as the paper's Table 1
/// lists its standing user at each distance, metres.
pub const STANDING_RANGE_M: f64 = 0.2;

/// `metrics.json` of a height evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct HeightMetrics {
    /// The MCAP file.
    pub recording: String,
    /// The LiDAR whose sweeps were scored.
    pub sensor: String,
    /// Its sweeps.
    pub sweeps: usize,
    /// People measured at least once.
    pub people: usize,
    /// Person-sweeps measured (at least [`MIN_POINTS`] points and a floor in view).
    pub measurements: usize,
    /// Over every measurement.
    pub errors: HeightErrors,
    /// The paper's Table 1 read the same way.
    pub paper: HeightErrors,
    /// Mean estimate − truth per 0.5 m of ground distance, cm.
    pub mean_error_by_distance: Vec<BinMetric>,
    /// Per person, nearest first.
    pub per_person: Vec<PersonHeights>,
    /// Every estimate.
    pub estimates: Vec<HeightMeasurement>,
}

/// Scores the height estimate on every sweep of the recording's LiDAR (the one with the most
/// labelled sweeps) and writes the report.
pub fn eval_height(recording: &Path, output: &Path) -> anyhow::Result<HeightMetrics> {
    let sweeps = read_people_sweeps(recording, Background::Keep)
        .with_context(|| format!("reading {}", recording.display()))?;
    let Some((sensor, sweeps)) = sweeps.into_iter().max_by_key(|(_, s)| s.len()) else {
        bail!(
            "{}: no LiDAR sweeps with people labels (record a scenario with a LiDAR and people)",
            recording.display()
        );
    };
    let mut estimates = Vec::new();
    for sweep in &sweeps {
        for label in &sweep.labels.people {
            let Some(points) = sweep.points.get(&label.id) else {
                continue;
            };
            if points.len() < MIN_POINTS {
                continue;
            }
            if let Some(h) = estimate_height(points, &sweep.background) {
                estimates.push(HeightMeasurement {
                    sweep: sweep.labels.sweep,
                    person: label.id,
                    ground_distance_m: f64::from(label.ground_distance_m),
                    stature_cm: f64::from(label.stature_m) * 100.0,
                    estimate_cm: f64::from(h.height_m) * 100.0,
                    points: points.len(),
                });
            }
        }
    }
    if estimates.is_empty() {
        bail!(
            "{}: no person returned {MIN_POINTS} points with the floor in view on `{sensor}`",
            recording.display()
        );
    }
    let errors: Vec<f64> = estimates
        .iter()
        .map(|e| e.estimate_cm - e.stature_cm)
        .collect();
    let paper: Vec<f64> = PAPER_TABLE_1
        .iter()
        .map(|(_, h)| h - PAPER_USER_CM)
        .collect();
    let mut people: Vec<u32> = estimates.iter().map(|e| e.person).collect();
    people.sort_unstable();
    people.dedup();
    let mut per_person: Vec<PersonHeights> = people
        .iter()
        .map(|&id| {
            let mine: Vec<&HeightMeasurement> =
                estimates.iter().filter(|e| e.person == id).collect();
            let of =
                |f: fn(&HeightMeasurement) -> f64| mine.iter().map(|e| f(e)).collect::<Vec<f64>>();
            let (distances, heights) = (of(|e| e.ground_distance_m), of(|e| e.estimate_cm));
            let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            PersonHeights {
                person: id,
                ground_distance_m: mean(&distances),
                distance_range_m: hi(&distances) - lo(&distances),
                stature_cm: mine[0].stature_cm,
                mean_estimate_cm: mean(&heights),
                min_estimate_cm: lo(&heights),
                max_estimate_cm: hi(&heights),
                measurements: mine.len(),
            }
        })
        .collect();
    per_person.sort_by(|a, b| a.ground_distance_m.total_cmp(&b.ground_distance_m));
    let metrics = HeightMetrics {
        recording: recording.display().to_string(),
        sensor,
        sweeps: sweeps.len(),
        people: people.len(),
        measurements: estimates.len(),
        errors: HeightErrors::of(&errors),
        paper: HeightErrors::of(&paper),
        mean_error_by_distance: binned(
            estimates.len(),
            0.5,
            |i| estimates[i].ground_distance_m,
            |i| errors[i],
        ),
        per_person,
        estimates,
    };
    write_report(output, &metrics)?;
    Ok(metrics)
}

fn write_report(dir: &Path, m: &HeightMetrics) -> anyhow::Result<()> {
    super::eval::write_metrics(dir, m)?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Seed 004: height from one LiDAR sweep\n\n`{}`, sensor `{}`: {} sweeps, {} people, {} \
         measurements (at least {MIN_POINTS} points and the floor in view).\n",
        m.recording, m.sensor, m.sweeps, m.people, m.measurements
    );
    let _ = writeln!(md, "| | bodyscan | seed 004, Table 1 |\n|---|---|---|");
    for (name, ours, paper) in [
        (
            "mean error (estimate − truth), cm",
            m.errors.mean_error_cm,
            m.paper.mean_error_cm,
        ),
        (
            "mean absolute error, cm",
            m.errors.mean_abs_error_cm,
            m.paper.mean_abs_error_cm,
        ),
        ("RMSE, cm", m.errors.rmse_cm, m.paper.rmse_cm),
        (
            "largest |error|, cm",
            m.errors.max_abs_error_cm,
            m.paper.max_abs_error_cm,
        ),
    ] {
        // Only the mean error has a sign.
        if name.starts_with("mean error") {
            let _ = writeln!(md, "| {name} | {ours:+.2} | {paper:+.2} |");
        } else {
            let _ = writeln!(md, "| {name} | {ours:.2} | {paper:.2} |");
        }
    }
    let standing: Vec<&PersonHeights> = m
        .per_person
        .iter()
        .filter(|p| p.distance_range_m <= STANDING_RANGE_M)
        .collect();
    if !standing.is_empty() {
        let _ = writeln!(
            md,
            "\nPeople standing still, nearest first (estimates over the sweeps; the paper's one estimate of \
             its {PAPER_USER_CM:.0} cm user at the nearest of its distances, within 0.1 m):\n\n\
             | distance, m | stature, cm | bodyscan mean (lowest – highest), cm | sweeps | seed 004, cm |\n\
             |---|---|---|---|---|"
        );
        for p in &standing {
            let paper = PAPER_TABLE_1
                .iter()
                .min_by(|a, b| {
                    (a.0 - p.ground_distance_m)
                        .abs()
                        .total_cmp(&(b.0 - p.ground_distance_m).abs())
                })
                .filter(|(d, _)| (d - p.ground_distance_m).abs() <= 0.1)
                .map_or("—".to_string(), |(d, h)| format!("{h:.0} at {d:.2} m"));
            let _ = writeln!(
                md,
                "| {:.2} | {:.0} | {:.1} ({:.1} – {:.1}) | {} | {paper} |",
                p.ground_distance_m,
                p.stature_cm,
                p.mean_estimate_cm,
                p.min_estimate_cm,
                p.max_estimate_cm,
                p.measurements
            );
        }
    }
    let _ = writeln!(
        md,
        "\nBy distance (mean estimate − truth, cm):\n\n| distance, m | bodyscan | n |\n|---|---|---|"
    );
    for b in &m.mean_error_by_distance {
        let _ = writeln!(
            md,
            "| {:.1} – {:.1} | {:+.1} | {} |",
            b.lo, b.hi, b.value, b.count
        );
    }
    md.push_str("\n![height error by distance](height_error_by_distance.png)\n");
    super::eval::write_summary(dir, &md)?;
    // People standing still at their own distances, as the paper's Table 1; else 0.5 m bins.
    let ours = if standing.len() == m.per_person.len() {
        Line {
            name: "bodyscan (each person's mean)".to_string(),
            points: standing
                .iter()
                .map(|p| (p.ground_distance_m, p.mean_estimate_cm - p.stature_cm))
                .collect(),
            color: PALETTE[0],
            markers: true,
        }
    } else {
        Line {
            name: "bodyscan (mean per 0.5 m)".to_string(),
            points: m
                .mean_error_by_distance
                .iter()
                .map(|b| (0.5 * (b.lo + b.hi), b.value))
                .collect(),
            color: PALETTE[0],
            markers: true,
        }
    };
    let paper = Line {
        name: "seed 004, Table 1".to_string(),
        points: PAPER_TABLE_1
            .iter()
            .map(|&(d, h)| (d, h - PAPER_USER_CM))
            .collect(),
        color: PALETTE[1],
        markers: true,
    };
    line_chart(
        &dir.join("height_error_by_distance.png"),
        "Height estimate − truth by distance",
        ("ground distance (m)", "error (cm)"),
        &[ours, paper],
        None,
    )?;
    Ok(())
}
