//! `bodyscan eval TEST.mcap --estimator seed002_posture --train A.mcap [--train B.mcap …]`: seed 002's
//! posture recognition from one vertical scan line (§3.3, §4.3), trained on the training recordings'
//! scan lines and scored on the test recording's (other people), beside the paper's Table 1.
//!
//! Each scan line of the pan scanner is one sample per person it crossed, as the paper classifies each
//! single vertical scan. The person's points are the scan's returns with their instance id: the
//! recording's own segmentation stands for the paper's background subtraction against the empty room
//! (which on a static room keeps the same points); the estimator then applies the paper's 300 mm
//! clean-up. The label (`posture` in `/sensors/<name>/scan_labels`) is the class to learn and to score;
//! scan lines of other postures (walking) are left out, as the paper trained on the five alone.
//! `--no-mirrors` keeps only the direct returns (`mirror` 0), the paper's figures outside the brackets.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use glam::Vec3;
use serde::Serialize;

use bodyscan_estimators::seed002_posture::{
    posture_feature, PostureClassifier, PostureFeature, PostureSvmSettings, ShapeContextSettings,
    POSTURES,
};
use bodyscan_export::{read_pan_scans, PanScan};

use crate::plot::{bar_chart, Bar};

/// Training scan lines kept per posture and recording, evenly spread over its lines: the paper had 300
/// a posture, and the machines' kernel matrix grows with the square of the set.
pub const MAX_TRAIN_PER_POSTURE: usize = 400;

/// Table 1 of seed 002: precision, recall and F per posture in [`POSTURES`] order; `.0` from the direct
/// points alone, `.1` with the mirrors' (the bracketed figures).
pub const PAPER_TABLE_1: [([f64; 3], [f64; 3]); 5] = [
    ([0.82, 0.95, 0.88], [0.81, 0.94, 0.87]),
    ([0.84, 0.95, 0.88], [0.82, 0.93, 0.87]),
    ([0.81, 0.97, 0.88], [0.80, 0.97, 0.88]),
    ([0.82, 0.95, 0.88], [0.81, 0.93, 0.88]),
    ([0.82, 0.96, 0.88], [0.80, 0.96, 0.87]),
];

/// Table 1's mean row: `.0` direct points alone, `.1` with the mirrors'.
pub const PAPER_TABLE_1_MEAN: ([f64; 3], [f64; 3]) = ([0.82, 0.95, 0.88], [0.81, 0.94, 0.87]);

/// One posture's figures.
#[derive(Clone, Debug, Serialize)]
pub struct PostureScore {
    /// Label name.
    pub posture: String,
    /// Test scan lines of it.
    pub support: usize,
    /// Of the lines called this posture, the share that are.
    pub precision: f64,
    /// Of the lines of this posture, the share called it.
    pub recall: f64,
    /// Harmonic mean of the two.
    pub f: f64,
    /// The paper's precision, recall and F for the same points (mirrors or not).
    pub paper: [f64; 3],
}

/// `metrics.json` of a posture evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct PostureMetrics {
    /// The test recording.
    pub recording: String,
    /// The training recordings.
    pub training: Vec<String>,
    /// The pan scanner.
    pub sensor: String,
    /// Whether the mirrors' points were used.
    pub mirrors: bool,
    /// Training scan lines, all postures.
    pub train_lines: usize,
    /// Test scan lines scored.
    pub test_lines: usize,
    /// Correct share of the test lines.
    pub accuracy: f64,
    /// Mean precision, recall and F over the postures.
    pub mean_precision: f64,
    pub mean_recall: f64,
    pub mean_f: f64,
    /// Per posture, in Table 1's order.
    pub postures: Vec<PostureScore>,
    /// `confusion[truth][estimate]`, postures in Table 1's order.
    pub confusion: Vec<Vec<usize>>,
    /// The kernel and constants: Gaussian ε and C.
    pub gaussian_eps: f64,
    pub c: f64,
}

/// The samples of one recording: each scan line's feature per person in one of the five postures.
struct Samples {
    sensor: String,
    features: Vec<PostureFeature>,
    classes: Vec<usize>,
}

/// Reads the recording's pan scanner (the one with the most labelled lines) and makes its samples.
fn samples(path: &Path, mirrors: bool) -> anyhow::Result<Samples> {
    let scans = read_pan_scans(path).with_context(|| format!("reading {}", path.display()))?;
    let Some((sensor, scans)) = scans.into_iter().max_by_key(|(_, s)| s.len()) else {
        bail!(
            "{}: no pan scanner with scan labels (record a scenario with a `[[pan_scanners]]` device, \
             such as scenes/seed002_static_postures.toml, in the default output profile)",
            path.display()
        );
    };
    let settings = ShapeContextSettings::default();
    let mut out = Samples {
        sensor,
        features: Vec::new(),
        classes: Vec::new(),
    };
    for scan in &scans {
        for (class, points) in people_points(scan, mirrors) {
            if let Some(f) = posture_feature(&points, &settings) {
                out.features.push(f);
                out.classes.push(class);
            }
        }
    }
    if out.features.is_empty() {
        bail!(
            "{}: `{}` has no scan line on a person in one of the five postures ({}) with enough points \
             (record the people holding them, as scenes/seed002_static_postures.toml does)",
            path.display(),
            out.sensor,
            POSTURES.join(", ")
        );
    }
    Ok(out)
}

/// Each labelled person's class and points of one scan line; people in other postures are left out.
fn people_points(scan: &PanScan, mirrors: bool) -> Vec<(usize, Vec<Vec3>)> {
    scan.labels
        .people
        .iter()
        .filter_map(|person| {
            let class = POSTURES.iter().position(|&p| p == person.posture)?;
            let points = scan
                .people
                .get(&person.id)?
                .iter()
                .filter(|r| mirrors || r.mirror == 0)
                .map(|r| r.position)
                .filter(|p| p.is_finite())
                .collect();
            Some((class, points))
        })
        .collect()
}

/// At most `limit` samples of each posture, evenly spread over the recording (every k-th line).
fn thin(s: Samples, limit: usize) -> (Vec<PostureFeature>, Vec<usize>) {
    let mut features = Vec::new();
    let mut classes = Vec::new();
    for k in 0..POSTURES.len() {
        let of_k: Vec<usize> = (0..s.classes.len())
            .filter(|&i| s.classes[i] == k)
            .collect();
        let n = of_k.len().min(limit);
        for j in 0..n {
            let i = of_k[j * of_k.len() / n];
            features.push(s.features[i]);
            classes.push(k);
        }
    }
    (features, classes)
}

/// Trains on `training`, scores on `recording`, writes the report to `output`.
pub fn eval_posture(
    recording: &Path,
    training: &[PathBuf],
    output: &Path,
    mirrors: bool,
) -> anyhow::Result<PostureMetrics> {
    if training.is_empty() {
        bail!(
            "--estimator seed002_posture trains on other people's recordings: give one or more \
             `--train OTHER.mcap` (e.g. scenes/seed002_static_postures.toml run with another \
             `--set people[0].stature_m=…`)"
        );
    }
    let mut train_features = Vec::new();
    let mut train_classes = Vec::new();
    for path in training {
        if path == recording {
            bail!(
                "{}: the test recording is also a --train recording; train on other people",
                path.display()
            );
        }
        let (f, c) = thin(samples(path, mirrors)?, MAX_TRAIN_PER_POSTURE);
        train_features.extend(f);
        train_classes.extend(c);
    }
    let svm = PostureSvmSettings::default();
    let classifier =
        PostureClassifier::train(&train_features, &train_classes, &svm).with_context(|| {
            format!(
                "training on {}: every training recording together must hold all five postures",
                training
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
    let test = samples(recording, mirrors)?;
    let n = POSTURES.len();
    let mut confusion = vec![vec![0usize; n]; n];
    for (f, &truth) in test.features.iter().zip(&test.classes) {
        confusion[truth][classifier.predict(f)] += 1;
    }
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let postures: Vec<PostureScore> = (0..n)
        .map(|k| {
            let tp = confusion[k][k];
            let called: usize = (0..n).map(|t| confusion[t][k]).sum();
            let support: usize = confusion[k].iter().sum();
            let (precision, recall) = (ratio(tp, called), ratio(tp, support));
            let f = if precision + recall > 0.0 {
                2.0 * precision * recall / (precision + recall)
            } else {
                0.0
            };
            let paper = if mirrors {
                PAPER_TABLE_1[k].1
            } else {
                PAPER_TABLE_1[k].0
            };
            PostureScore {
                posture: POSTURES[k].to_string(),
                support,
                precision,
                recall,
                f,
                paper,
            }
        })
        .collect();
    let mean = |g: fn(&PostureScore) -> f64| postures.iter().map(g).sum::<f64>() / n as f64;
    let correct: usize = (0..n).map(|k| confusion[k][k]).sum();
    let metrics = PostureMetrics {
        recording: recording.display().to_string(),
        training: training.iter().map(|p| p.display().to_string()).collect(),
        sensor: test.sensor.clone(),
        mirrors,
        train_lines: train_features.len(),
        test_lines: test.features.len(),
        accuracy: ratio(correct, test.features.len()),
        mean_precision: mean(|s| s.precision),
        mean_recall: mean(|s| s.recall),
        mean_f: mean(|s| s.f),
        postures,
        confusion,
        gaussian_eps: svm.gaussian_eps,
        c: svm.c,
    };
    write_report(output, &metrics)?;
    Ok(metrics)
}

fn write_report(dir: &Path, m: &PostureMetrics) -> anyhow::Result<()> {
    super::eval::write_metrics(dir, m)?;
    let mut md = String::new();
    let points = if m.mirrors {
        "direct and mirror-folded points (the paper's bracketed figures)"
    } else {
        "direct points only (`--no-mirrors`; the paper's figures outside the brackets)"
    };
    let _ = writeln!(
        md,
        "# Seed 002: posture from one vertical scan line\n\nTest recording `{}`, pan scanner `{}`, {points}; \
         trained on {} scan lines of {}, scored on {} scan lines. Shape context of 5 rings × 12 pies, one \
         Gaussian-kernel SVM per posture against the rest (ε = {}, C = {}; the paper: libsvm's sigmoid \
         kernel, 10-fold cross-validation on one subject).\n\nAccuracy {:.3}.\n",
        m.recording,
        m.sensor,
        m.train_lines,
        m.training.join(", "),
        m.test_lines,
        m.gaussian_eps,
        m.c,
        m.accuracy
    );
    let _ = writeln!(
        md,
        "| posture | lines | precision | recall | F | paper precision | paper recall | paper F |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for s in &m.postures {
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            s.posture, s.support, s.precision, s.recall, s.f, s.paper[0], s.paper[1], s.paper[2]
        );
    }
    let paper_mean = |i: usize| {
        if m.mirrors {
            PAPER_TABLE_1_MEAN.1[i]
        } else {
            PAPER_TABLE_1_MEAN.0[i]
        }
    };
    let _ = writeln!(
        md,
        "| mean | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
        m.test_lines,
        m.mean_precision,
        m.mean_recall,
        m.mean_f,
        paper_mean(0),
        paper_mean(1),
        paper_mean(2)
    );
    let _ = writeln!(
        md,
        "Confusion matrix (rows: true posture, columns: estimated):\n\n| true \\ estimated | {} |\n|---|{}",
        POSTURES.join(" | "),
        "---:|".repeat(POSTURES.len())
    );
    for (k, row) in m.confusion.iter().enumerate() {
        let cells: Vec<String> = row.iter().map(|c| c.to_string()).collect();
        let _ = writeln!(md, "| {} | {} |", POSTURES[k], cells.join(" | "));
    }
    md.push_str("\n![F per posture](posture_f.png)\n");
    super::eval::write_summary(dir, &md)?;
    let bars: Vec<Bar> = m
        .postures
        .iter()
        .enumerate()
        .map(|(k, s)| Bar {
            lo: k as f64 + 0.1,
            hi: k as f64 + 0.9,
            value: s.f,
        })
        .collect();
    bar_chart(
        &dir.join("posture_f.png"),
        "F per posture (0 standing, 1 chair, 2 floor, 3 reaching, 4 squatting)",
        ("posture", "F"),
        &bars,
        Some((0.0, 1.0)),
    )
}
