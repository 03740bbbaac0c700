//! `bodyscan eval RECORDING.mcap --estimator seed000_angles`: seed 000's joint angles (§3.2) for each
//! person in each camera frame — from one LiDAR sweep (the paper's "LiDAR + AI S"), from 11 merged sweeps
//! ("LiDAR + AI F") and from the 2D keypoints alone (its "YOLO v7" column) — against the angle of the true
//! joints, per exercise × view × distance beside the paper's Tables A1–A9.
//!
//! The keypoints are the camera's labelled COCO keypoints (a perfect detector), and each person's points
//! are the recording's own segmentation (their instance id), as the paper's crop to the subject gives
//! them. The angle is the paper's: at the right shoulder between hip and wrist for shoulder abduction
//! and flexion, at the right elbow between shoulder and wrist for elbow flexion. The view is the
//! person's body angle to the LiDAR (frontal under 22.5°, oblique under 67.5°, else lateral); the
//! distance their ground distance to the nearest metre. F merges the 11 sweeps round the frame's in the
//! world frame, as the paper offsets each by the stage's travel.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use glam::{Vec2, Vec3};
use serde::Serialize;

use bodyscan_estimators::seed000::{angle_deg, fit_to_box, joint_centroid};
use bodyscan_export::{for_each_camera_frame, read_people_sweeps, Background, PeopleSweep};

use super::eval::mean;
use crate::plot::{line_chart, Line, PALETTE};

/// COCO-17 indices of the right shoulder, elbow, wrist and hip.
const R_SHOULDER: usize = 6;
const R_ELBOW: usize = 8;
const R_WRIST: usize = 10;
const R_HIP: usize = 12;

/// Sweeps merged for the F variant (the paper's 11).
pub const MERGED_SWEEPS: usize = 11;

/// The three ways an angle is estimated.
pub const METHODS: [&str; 3] = ["camera_2d", "lidar_s", "lidar_f"];

/// The paper's names for [`METHODS`].
const PAPER_METHODS: [&str; 3] = ["YOLO v7", "LiDAR + AI S", "LiDAR + AI F"];

/// Seed 000's Tables A1–A9: per exercise and view, MAE (°), RMSE (°) and MAPE (%) at 3 m (YOLO v7, S, F)
/// then at 4 m (YOLO v7, S, F).
pub const PAPER_TABLES: [(&str, &str, [[f64; 6]; 3]); 9] = [
    (
        "shoulder_abduction",
        "frontal",
        [
            [3.58, 3.07, 3.57, 0.98, 4.42, 2.28],
            [4.07, 4.26, 4.64, 1.26, 5.00, 2.77],
            [7.71, 5.52, 5.99, 2.23, 11.23, 5.73],
        ],
    ),
    (
        "shoulder_abduction",
        "oblique",
        [
            [4.30, 3.29, 1.78, 9.70, 5.68, 2.41],
            [5.24, 4.40, 2.34, 10.44, 7.21, 2.97],
            [10.52, 8.70, 7.57, 21.87, 10.46, 6.69],
        ],
    ),
    (
        "shoulder_abduction",
        "lateral",
        [
            [44.81, 35.98, 35.69, 35.28, 27.51, 23.47],
            [49.05, 41.32, 39.94, 39.05, 32.63, 28.90],
            [72.35, 58.45, 63.98, 61.87, 52.89, 42.74],
        ],
    ),
    (
        "shoulder_flexion",
        "frontal",
        [
            [4.69, 5.20, 4.13, 4.80, 3.67, 4.88],
            [5.11, 5.71, 5.06, 5.25, 4.51, 5.84],
            [10.78, 20.56, 19.03, 7.99, 9.70, 20.18],
        ],
    ),
    (
        "shoulder_flexion",
        "oblique",
        [
            [14.23, 13.08, 9.98, 16.07, 19.73, 12.48],
            [16.68, 16.39, 12.91, 19.29, 22.75, 15.64],
            [28.00, 36.64, 27.10, 46.80, 78.50, 40.06],
        ],
    ),
    (
        "shoulder_flexion",
        "lateral",
        [
            [17.82, 10.15, 10.53, 21.84, 12.43, 10.59],
            [21.08, 11.10, 10.96, 26.40, 13.64, 11.82],
            [49.22, 47.27, 53.50, 34.16, 28.42, 20.57],
        ],
    ),
    (
        "elbow_flexion",
        "frontal",
        [
            [2.28, 10.55, 2.26, 5.92, 19.04, 5.04],
            [2.68, 12.56, 2.72, 14.33, 22.58, 6.05],
            [2.24, 10.14, 2.03, 5.81, 19.80, 4.88],
        ],
    ),
    (
        "elbow_flexion",
        "oblique",
        [
            [16.56, 7.33, 11.97, 10.79, 12.21, 8.93],
            [17.31, 9.49, 12.44, 11.30, 16.17, 9.80],
            [14.96, 6.70, 11.45, 10.31, 13.10, 9.02],
        ],
    ),
    (
        "elbow_flexion",
        "lateral",
        [
            [85.80, 81.94, 75.85, 83.64, 78.08, 49.72],
            [90.32, 95.17, 85.65, 89.30, 87.81, 70.34],
            [70.86, 65.13, 62.02, 72.25, 66.65, 38.23],
        ],
    ),
];

/// One angle of one person in one frame.
#[derive(Clone, Debug, Serialize)]
pub struct AngleSample {
    /// Frame time, seconds.
    pub t_s: f64,
    /// Person id.
    pub person: u32,
    /// The exercise (`shoulder_abduction`, `shoulder_flexion`, `elbow_flexion`).
    pub exercise: String,
    /// `frontal`, `oblique` or `lateral`.
    pub view: String,
    /// Ground distance, metres, to the nearest metre.
    pub distance_m: u32,
    /// The angle of the true joints, degrees.
    pub truth_deg: f64,
    /// Each of [`METHODS`]' estimates, degrees (`None` where a keypoint found no points).
    pub camera_2d_deg: Option<f64>,
    pub lidar_s_deg: Option<f64>,
    pub lidar_f_deg: Option<f64>,
}

/// The paper's figures for one group, method by method.
#[derive(Clone, Debug, Serialize)]
pub struct ErrorFigures {
    /// Angles scored.
    pub n: usize,
    pub mae_deg: f64,
    pub rmse_deg: f64,
    /// Mean of |error| / truth, per cent.
    pub mape_pct: f64,
    /// Mean signed error (estimate − truth).
    pub mean_deg: f64,
    /// Sample standard deviation of the signed error.
    pub std_deg: f64,
}

impl ErrorFigures {
    fn of(pairs: &[(f64, f64)]) -> Option<ErrorFigures> {
        if pairs.is_empty() {
            return None;
        }
        let errors: Vec<f64> = pairs.iter().map(|(e, t)| e - t).collect();
        let m = mean(&errors);
        let n = errors.len();
        let var = if n > 1 {
            errors.iter().map(|e| (e - m).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Some(ErrorFigures {
            n,
            mae_deg: mean(&errors.iter().map(|e| e.abs()).collect::<Vec<_>>()),
            rmse_deg: mean(&errors.iter().map(|e| e * e).collect::<Vec<_>>()).sqrt(),
            mape_pct: 100.0
                * mean(
                    &pairs
                        .iter()
                        .map(|(e, t)| ((e - t) / t).abs())
                        .collect::<Vec<_>>(),
                ),
            mean_deg: m,
            std_deg: var.sqrt(),
        })
    }
}

/// One exercise × view × distance.
#[derive(Clone, Debug, Serialize)]
pub struct AngleGroup {
    pub exercise: String,
    pub view: String,
    pub distance_m: u32,
    /// By method name ([`METHODS`]).
    pub ours: BTreeMap<String, ErrorFigures>,
    /// The paper's MAE, RMSE and MAPE by method name, where its tables have the group.
    pub paper: BTreeMap<String, [f64; 3]>,
}

/// `metrics.json` of a joint-angle evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct AngleMetrics {
    pub recording: String,
    /// The camera whose keypoints were used, and the LiDAR.
    pub camera: String,
    pub lidar: String,
    pub frames: usize,
    pub groups: Vec<AngleGroup>,
    pub samples: Vec<AngleSample>,
}

fn view_of(body_angle_rad: f32) -> &'static str {
    let a = body_angle_rad.abs().to_degrees();
    if a < 22.5 {
        "frontal"
    } else if a < 67.5 {
        "oblique"
    } else {
        "lateral"
    }
}

/// The joints (A, B, C) of the paper's angle for `exercise`, as COCO indices.
fn joints_of(exercise: &str) -> Option<[usize; 3]> {
    match exercise {
        "shoulder_abduction" | "shoulder_flexion" => Some([R_HIP, R_SHOULDER, R_WRIST]),
        "elbow_flexion" => Some([R_SHOULDER, R_ELBOW, R_WRIST]),
        _ => None,
    }
}

/// The person's points of `sweeps`, world frame.
fn world_points(sweeps: &[PeopleSweep], person: u32) -> Vec<Vec3> {
    sweeps
        .iter()
        .flat_map(|s| {
            let pose = s.world_from_sensor;
            s.points
                .get(&person)
                .into_iter()
                .flatten()
                .map(move |&p| pose.transform_point3(p))
        })
        .collect()
}

/// The LiDAR estimate from `points`: the cloud fitted on the box, each keypoint's centroid, the angle.
fn lidar_angle(points: &[Vec3], across: Vec3, bbox: [f32; 4], keypoints: [Vec2; 3]) -> Option<f64> {
    let fitted = fit_to_box(points, across, bbox);
    let c = keypoints.map(|k| joint_centroid(k, &fitted, points));
    angle_deg(c[0]?, c[1]?, c[2]?).map(f64::from)
}

/// Scores the joint angles on every camera frame of the recording and writes the report.
pub fn eval_angles(recording: &Path, output: &Path) -> anyhow::Result<AngleMetrics> {
    let sweeps = read_people_sweeps(recording, Background::Skip)
        .with_context(|| format!("reading {}", recording.display()))?;
    let Some((lidar, sweeps)) = sweeps.into_iter().max_by_key(|(_, s)| s.len()) else {
        bail!(
            "{}: no LiDAR sweeps with people labels (record scenes/seed000_rehab_camera.toml)",
            recording.display()
        );
    };
    let mid = |s: &PeopleSweep| 0.5 * (s.labels.t_start_ns + s.labels.t_end_ns) as f64 * 1e-9;
    let mut samples = Vec::new();
    let mut frames = 0;
    let mut camera = None;
    for_each_camera_frame(recording, |frame| -> anyhow::Result<()> {
        let labels = &frame.labels;
        let Some(world_from_optical) = frame.world_from_optical else {
            return Ok(());
        };
        frames += 1;
        camera.get_or_insert_with(|| labels.camera.clone());
        let t_s = labels.t_ns as f64 * 1e-9;
        // The sweep nearest the frame, and the 11 round it.
        let Some(k) = (0..sweeps.len()).min_by(|&a, &b| {
            (mid(&sweeps[a]) - t_s)
                .abs()
                .total_cmp(&(mid(&sweeps[b]) - t_s).abs())
        }) else {
            return Ok(());
        };
        let half = MERGED_SWEEPS / 2;
        let first = k
            .saturating_sub(half)
            .min(sweeps.len().saturating_sub(MERGED_SWEEPS));
        let merged = &sweeps[first..(first + MERGED_SWEEPS).min(sweeps.len())];
        let x = world_from_optical.transform_vector3(glam::DVec3::X);
        let across = Vec3::new(x.x as f32, x.y as f32, 0.0);
        for person in &labels.people {
            let Some(state) = sweeps[k].labels.people.iter().find(|p| p.id == person.id) else {
                continue;
            };
            let (Some(abc), Some(bbox)) = (joints_of(&state.exercise), person.bbox_xywh) else {
                continue;
            };
            let visible = abc
                .iter()
                .all(|&j| person.keypoints.get(j).is_some_and(|k| k[2] >= 1.0));
            let (Some(world), true) = (
                abc.iter()
                    .map(|&j| person.keypoints_world.get(j).map(|p| Vec3::from_array(*p)))
                    .collect::<Option<Vec<Vec3>>>(),
                visible,
            ) else {
                continue;
            };
            let Some(truth) = angle_deg(world[0], world[1], world[2]) else {
                continue;
            };
            let px = abc.map(|j| Vec2::new(person.keypoints[j][0], person.keypoints[j][1]));
            let camera_2d = angle_deg(px[0].extend(0.0), px[1].extend(0.0), px[2].extend(0.0));
            let single = world_points(&sweeps[k..=k], person.id);
            let all = world_points(merged, person.id);
            samples.push(AngleSample {
                t_s,
                person: person.id,
                exercise: state.exercise.clone(),
                view: view_of(state.body_angle_rad).to_string(),
                distance_m: state.ground_distance_m.round().max(0.0) as u32,
                truth_deg: f64::from(truth),
                camera_2d_deg: camera_2d.map(f64::from),
                lidar_s_deg: lidar_angle(&single, across, bbox, px),
                lidar_f_deg: lidar_angle(&all, across, bbox, px),
            });
        }
        Ok(())
    })?;
    let Some(camera) = camera else {
        bail!(
            "{}: no camera frames with labels (record scenes/seed000_rehab_camera.toml)",
            recording.display()
        );
    };
    if samples.is_empty() {
        bail!(
            "{}: nobody did an exercise with their right arm's keypoints in view of `{camera}`",
            recording.display()
        );
    }
    let mut keys: Vec<(String, String, u32)> = samples
        .iter()
        .map(|s| (s.exercise.clone(), s.view.clone(), s.distance_m))
        .collect();
    keys.sort();
    keys.dedup();
    let groups = keys
        .into_iter()
        .map(|(exercise, view, distance_m)| {
            let mine: Vec<&AngleSample> = samples
                .iter()
                .filter(|s| s.exercise == exercise && s.view == view && s.distance_m == distance_m)
                .collect();
            let estimates: [fn(&AngleSample) -> Option<f64>; 3] =
                [|s| s.camera_2d_deg, |s| s.lidar_s_deg, |s| s.lidar_f_deg];
            let ours = METHODS
                .iter()
                .zip(estimates)
                .filter_map(|(name, f)| {
                    let pairs: Vec<(f64, f64)> = mine
                        .iter()
                        .filter_map(|s| f(s).map(|e| (e, s.truth_deg)))
                        .collect();
                    ErrorFigures::of(&pairs).map(|e| (name.to_string(), e))
                })
                .collect();
            let column = match distance_m {
                3 => Some(0),
                4 => Some(3),
                _ => None,
            };
            let paper = PAPER_TABLES
                .iter()
                .find(|(e, v, _)| *e == exercise && *v == view)
                .zip(column)
                .map(|((_, _, t), c)| {
                    METHODS
                        .iter()
                        .enumerate()
                        .map(|(m, name)| {
                            (name.to_string(), [t[0][c + m], t[1][c + m], t[2][c + m]])
                        })
                        .collect()
                })
                .unwrap_or_default();
            AngleGroup {
                exercise,
                view,
                distance_m,
                ours,
                paper,
            }
        })
        .collect();
    let metrics = AngleMetrics {
        recording: recording.display().to_string(),
        camera,
        lidar,
        frames,
        groups,
        samples,
    };
    write_report(output, &metrics)?;
    Ok(metrics)
}

fn write_report(dir: &Path, m: &AngleMetrics) -> anyhow::Result<()> {
    super::eval::write_metrics(dir, m)?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Seed 000: joint angles from a vertical LiDAR and a camera\n\n`{}`: camera `{}`, LiDAR `{}`, {} \
         frames, {} angles. MAE / RMSE in degrees, MAPE in per cent; the paper's (Tables A1–A9) after \
         each of ours.\n\n\
         | exercise | view | distance | method | n | MAE | paper | RMSE | paper | MAPE | paper | mean | std \
         |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        m.recording,
        m.camera,
        m.lidar,
        m.frames,
        m.samples.len()
    );
    for g in &m.groups {
        for (method, paper_name) in METHODS.iter().zip(PAPER_METHODS) {
            let Some(e) = g.ours.get(*method) else {
                continue;
            };
            let p = g.paper.get(*method);
            let paper = |i: usize| p.map_or("—".to_string(), |p| format!("{:.2}", p[i]));
            let _ = writeln!(
                md,
                "| {} | {} | {} m | {paper_name} | {} | {:.2} | {} | {:.2} | {} | {:.2} | {} | {:+.2} | {:.2} |",
                g.exercise,
                g.view,
                g.distance_m,
                e.n,
                e.mae_deg,
                paper(0),
                e.rmse_deg,
                paper(1),
                e.mape_pct,
                paper(2),
                e.mean_deg,
                e.std_deg
            );
        }
    }
    md.push_str("\n![angles over time](angles_over_time.png)\n");
    super::eval::write_summary(dir, &md)?;
    // The first person's angle through the run, each way.
    let first = m.samples.iter().map(|s| s.person).min().unwrap_or(0);
    let of = |f: fn(&AngleSample) -> Option<f64>| -> Vec<(f64, f64)> {
        m.samples
            .iter()
            .filter(|s| s.person == first)
            .filter_map(|s| f(s).map(|v| (s.t_s, v)))
            .collect()
    };
    let line = |name: &str, color: usize, points: Vec<(f64, f64)>| Line {
        name: name.to_string(),
        points,
        color: PALETTE[color],
        markers: true,
    };
    line_chart(
        &dir.join("angles_over_time.png"),
        &format!("Person {first}: the exercise's angle"),
        ("time (s)", "angle (°)"),
        &[
            line("truth", 2, of(|s| Some(s.truth_deg))),
            line("camera 2D", 3, of(|s| s.camera_2d_deg)),
            line("LiDAR + camera, 1 sweep", 1, of(|s| s.lidar_s_deg)),
            line("LiDAR + camera, 11 sweeps", 0, of(|s| s.lidar_f_deg)),
        ],
        None,
    )?;
    Ok(())
}
