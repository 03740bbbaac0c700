//! `bodyscan eval RECORDING.mcap --estimator seed003_foot`: seed 003's caregiver distance (§3, §5, §6)
//! for every on-ground foot in every frame of the recording's colour cameras, from the foot's box
//! (d = h·tan β, [`bodyscan_estimators::seed003::foot_distance`]), calibrated and characterised as the
//! paper does its instrument, beside the same feet measured by the recording's depth cameras (the
//! paper's L515 and D455) and the paper's Tables 2 and 3.
//!
//! What stands in for what: the foot box is the labelled box of the foot's visible pixels with the
//! detector's scatter added ([`DetectorNoise`]), and its class the label's (the paper's YOLOv5 finds and
//! classifies the feet; this scores the geometry, the calibration and the camera, not a network). A
//! depth camera's reading is the median horizontal distance, from its optical centre, of its depth
//! pixels inside the foot's box that show the person (its instance image), so it needs the
//! `instance` stream. Its readings go through the same calibration and figures (§7.1: the L515 was
//! characterised "replicating all the steps"; the paper's stereo figures are the D455's datasheet's).
//!
//! Shots are grouped by calibration point: a foot whose true distance lies within
//! [`CALIBRATION_TOLERANCE_M`] of one of the paper's points is a shot there. The line is fitted on
//! every calibration shot and applied to every reading; the figures are the calibration shots', as the
//! paper's are, and on-ground feet away from the points (a walking caregiver) are scored separately.
//! Each foot is its own measurand: a point's 2Δ is the larger of its feet's spreads over the shots,
//! since two feet side by side read differently by their shapes (a bias, which the RMSE and the
//! largest error see) and the paper's 2Δ is the spread of repeated shots (§6.1).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use glam::{DAffine3, DVec2, DVec3};
use serde::Serialize;

use bodyscan_estimators::seed003::{
    characterise, foot_distance, instrument_class, CameraMount, Characterisation, DetectorNoise,
    FootBox, FootKey, PinholeIntrinsics, Shot, CALIBRATION_POINTS_M, REFERENCE_UNCERTAINTY_M,
};
use bodyscan_export::{for_each_camera_frame, CameraFrame, CameraLabels, DepthSource};

use crate::plot::{line_chart, Line, PALETTE};

/// A foot within this of a calibration point is a shot there, metres (the feet of a person standing at
/// a point lie a few millimetres beyond it, beside each other).
pub const CALIBRATION_TOLERANCE_M: f64 = 0.05;

/// Seed of the detector's scatter.
pub const DETECTOR_SEED: u64 = 3;

/// Fewest depth pixels on the foot that make a depth camera's reading.
pub const MIN_DEPTH_PIXELS: usize = 20;

/// A camera rolled by more than this is refused: Eq. 1–3 assume a level mount, radians (1°).
const MAX_ROLL_RAD: f64 = 0.017_453_3;

/// One column of the paper's Table 3.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PaperFigures {
    /// The paper's name for it.
    pub system: &'static str,
    /// Maximum absolute error, metres.
    pub max_abs_error_m: f64,
    /// Expanded uncertainty (95 %), metres.
    pub expanded_uncertainty_m: f64,
    /// RMSE, metres.
    pub rmse_m: f64,
    /// Instrument class.
    pub instrument_class: f64,
}

/// Seed 003's Table 3: the monocular camera (the paper's proposed system), the L515 (LiDAR camera) and
/// the D455 (stereo camera, from its datasheet).
pub const PAPER_TABLE_3: [PaperFigures; 3] = [
    PaperFigures {
        system: "proposed system (monocular camera)",
        max_abs_error_m: 0.022,
        expanded_uncertainty_m: 0.010,
        rmse_m: 0.003,
        instrument_class: 2.0,
    },
    PaperFigures {
        system: "LiDAR camera (L515)",
        max_abs_error_m: 0.019,
        expanded_uncertainty_m: 0.005,
        rmse_m: 0.001,
        instrument_class: 1.5,
    },
    PaperFigures {
        system: "stereo camera (D455)",
        max_abs_error_m: 0.028,
        expanded_uncertainty_m: 0.016,
        rmse_m: 0.005,
        instrument_class: 2.0,
    },
];

/// Seed 003's Table 2: 2Δ of the monocular camera's 50 shots at each calibration point, metres.
pub const PAPER_TABLE_2: [(f64, f64); 4] = [
    (0.780, 0.001),
    (0.950, 0.003),
    (1.140, 0.009),
    (1.400, 0.016),
];

/// How a camera's readings are made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Seed 003's estimator on the foot box of a colour camera.
    FootBox,
    /// A depth camera's depth over the foot.
    Depth,
}

/// One reading of one foot.
#[derive(Clone, Debug, Serialize)]
pub struct FootShot {
    /// Frame index of the camera.
    pub frame: u64,
    /// Person id.
    pub person: u32,
    /// `left` or `right`.
    pub side: String,
    /// The calibration point it is a shot of, if any, metres.
    pub point_m: Option<f64>,
    /// True horizontal distance from the camera's optical centre to the foot, metres.
    pub reference_m: f64,
    /// The reading before correction, metres.
    pub measured_m: f64,
    /// After correction, metres.
    pub corrected_m: f64,
    /// The box's centre row the distance was read along (foot box method), pixels.
    pub row_px: Option<f64>,
}

/// Scores of on-ground feet away from every calibration point, corrected.
#[derive(Clone, Debug, Serialize)]
pub struct OffPointFigures {
    /// Readings.
    pub shots: usize,
    /// RMSE, metres.
    pub rmse_m: f64,
    /// Largest |error|, metres.
    pub max_abs_error_m: f64,
}

/// One camera's characterisation.
#[derive(Clone, Debug, Serialize)]
pub struct CameraFigures {
    /// Camera name.
    pub camera: String,
    /// How it read the feet.
    pub method: Method,
    /// Frames with labels.
    pub frames: usize,
    /// The calibration and the paper's figures over the calibration shots.
    pub characterisation: Characterisation,
    /// On-ground feet away from the calibration points; `None` if there were none.
    pub off_points: Option<OffPointFigures>,
    /// The paper's Table 3 column it compares with; `None` if its name says none.
    pub paper: Option<PaperFigures>,
    /// Every reading.
    pub shots: Vec<FootShot>,
}

/// `metrics.json` of a foot-distance evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct FootMetrics {
    /// The MCAP file.
    pub recording: String,
    /// The detector's box-edge σ, pixels.
    pub edge_sigma_px: f64,
    /// Reference standard uncertainty in the expanded uncertainty, metres.
    pub reference_uncertainty_m: f64,
    /// Per camera: the colour cameras, then the depth cameras, each by name.
    pub cameras: Vec<CameraFigures>,
    /// The paper's Table 3.
    pub paper_table_3: [PaperFigures; 3],
    /// The paper's Table 2 (point, 2Δ), metres.
    pub paper_table_2: [(f64, f64); 4],
    /// The paper's Table 3 classes by Eq. 17 at a 1.4 m full scale: (value, nearest 0.5, rounded up),
    /// to show which rounding the paper's classes follow.
    pub paper_classes_by_eq17: Vec<(f64, f64, f64)>,
}

/// A camera's readings while the recording is read.
struct Readings {
    method: Method,
    frames: usize,
    shots: Vec<FootShot>,
}

/// Scores the foot distance of every colour camera and every depth camera of the recording and writes
/// the report; `edge_sigma_px` is the detector's box-edge scatter.
pub fn eval_foot_distance(
    recording: &Path,
    output: &Path,
    edge_sigma_px: f64,
) -> anyhow::Result<FootMetrics> {
    let detector = DetectorNoise {
        edge_sigma_px,
        seed: DETECTOR_SEED,
    };
    let mut readings: BTreeMap<(u8, String), Readings> = BTreeMap::new();
    for_each_camera_frame(recording, |frame: CameraFrame| -> anyhow::Result<()> {
        let method = if frame.has_color {
            Method::FootBox
        } else if frame
            .depth
            .as_ref()
            .is_some_and(|d| d.source == DepthSource::Measured)
        {
            Method::Depth
        } else {
            return Ok(());
        };
        let camera = frame.labels.camera.clone();
        let order = u8::from(method == Method::Depth);
        let r = readings
            .entry((order, camera.clone()))
            .or_insert_with(|| Readings {
                method,
                frames: 0,
                shots: Vec::new(),
            });
        r.frames += 1;
        let shots = match method {
            Method::FootBox => foot_box_readings(&frame, &detector),
            Method::Depth => depth_readings(&frame),
        }
        .with_context(|| format!("{}: camera `{camera}`", recording.display()))?;
        r.shots.extend(shots);
        Ok(())
    })
    .with_context(|| format!("reading {}", recording.display()))?;
    if readings.is_empty() {
        bail!(
            "{}: no camera frames with labels and a colour image or measured depth (record \
             scenes/seed003_calibration.toml)",
            recording.display()
        );
    }
    let mut cameras = Vec::new();
    for ((_, camera), r) in readings {
        if r.method == Method::Depth && r.shots.is_empty() {
            // A depth camera without its instance stream, or that saw no foot: nothing to compare.
            continue;
        }
        cameras.push(characterise_camera(recording, camera, r)?);
    }
    let metrics = FootMetrics {
        recording: recording.display().to_string(),
        edge_sigma_px,
        reference_uncertainty_m: REFERENCE_UNCERTAINTY_M,
        cameras,
        paper_table_3: PAPER_TABLE_3,
        paper_table_2: PAPER_TABLE_2,
        paper_classes_by_eq17: PAPER_TABLE_3
            .iter()
            .map(|p| instrument_class(p.max_abs_error_m, 1.4))
            .collect(),
    };
    write_report(output, &metrics)?;
    Ok(metrics)
}

/// The calibration point `reference_m` is a shot of, if any.
fn point_of(reference_m: f64) -> Option<f64> {
    CALIBRATION_POINTS_M
        .iter()
        .copied()
        .find(|p| (p - reference_m).abs() <= CALIBRATION_TOLERANCE_M)
}

/// The feet a camera's frame shows resting on the ground, with their boxes: (person, side index, side
/// name, box, true distance).
fn feet_on_ground(labels: &CameraLabels) -> Vec<(u32, u8, String, [f32; 4], f64)> {
    let mut feet = Vec::new();
    for person in &labels.people {
        for (side, foot) in person.feet.iter().enumerate() {
            if foot.class != "on_ground" {
                continue;
            }
            if let Some(b) = foot.bbox_xywh {
                feet.push((
                    person.id,
                    side as u8,
                    foot.side.clone(),
                    b,
                    f64::from(foot.ground_distance_m),
                ));
            }
        }
    }
    feet
}

/// The calibration, image size (pixels) and pose of a frame, checked.
fn camera_geometry(
    frame: &CameraFrame,
) -> anyhow::Result<(PinholeIntrinsics, (f64, f64), DAffine3)> {
    let Some(calibration) = &frame.calibration else {
        bail!("no calibration before its labels: not a bodyscan recording?");
    };
    let Some(intrinsics) = PinholeIntrinsics::from_k_d(&calibration.k, &calibration.d) else {
        bail!(
            "its calibration is not a pinhole camera matrix (K {:?})",
            calibration.k
        );
    };
    let Some(world_from_optical) = frame.world_from_optical else {
        bail!("no /tf chain from `world` to its optical frame: not a bodyscan recording?");
    };
    let size = (f64::from(calibration.width), f64::from(calibration.height));
    Ok((intrinsics, size, world_from_optical))
}

/// Seed 003's estimator on each on-ground foot of a colour camera's frame.
fn foot_box_readings(
    frame: &CameraFrame,
    detector: &DetectorNoise,
) -> anyhow::Result<Vec<FootShot>> {
    let feet = feet_on_ground(&frame.labels);
    if feet.is_empty() {
        return Ok(Vec::new());
    }
    let (intrinsics, (w, h), world_from_optical) = camera_geometry(frame)?;
    let axis = world_from_optical.transform_vector3(DVec3::Z);
    let right = world_from_optical.transform_vector3(DVec3::X);
    if right.z.abs() > MAX_ROLL_RAD.sin() {
        bail!(
            "its optical frame is rolled {:.1}°; seed 003's d = h·tan β assumes a level camera (set its \
             rpy_deg roll to 0)",
            right.z.asin().to_degrees()
        );
    }
    let mount = CameraMount {
        // The floor is the world's z = 0.
        height_m: world_from_optical.translation.z,
        tilt_rad: (-axis.z).clamp(-1.0, 1.0).asin(),
    };
    let mut shots = Vec::new();
    for (person, side, side_name, bbox, reference_m) in feet {
        let truth = FootBox::from_xywh(bbox);
        // A box cut by the image's edge has a centre that is not the foot's.
        if truth.x_px <= 0.0
            || truth.y_px <= 0.0
            || truth.x_px + truth.width_px >= w
            || truth.y_px + truth.height_px >= h
        {
            continue;
        }
        let key = FootKey {
            frame: frame.labels.frame,
            person,
            side,
        };
        let detected = detector.detect(&truth, key);
        let Some(d) = foot_distance(&detected, &intrinsics, &mount) else {
            continue;
        };
        shots.push(FootShot {
            frame: frame.labels.frame,
            person,
            side: side_name,
            point_m: point_of(reference_m),
            reference_m,
            measured_m: d.distance_m,
            corrected_m: f64::NAN,
            row_px: Some(d.pixel.y),
        });
    }
    Ok(shots)
}

/// A depth camera's reading of each on-ground foot of its frame: the median horizontal distance of its
/// depth pixels on the person inside the foot's box.
fn depth_readings(frame: &CameraFrame) -> anyhow::Result<Vec<FootShot>> {
    let (Some(depth), Some(instance)) = (&frame.depth, &frame.instance) else {
        return Ok(Vec::new());
    };
    let feet = feet_on_ground(&frame.labels);
    if feet.is_empty() {
        return Ok(Vec::new());
    }
    let (intrinsics, _, world_from_optical) = camera_geometry(frame)?;
    if (depth.width, depth.height) != (instance.width, instance.height) {
        bail!(
            "its depth image is {} × {} and its instance image {} × {}",
            depth.width,
            depth.height,
            instance.width,
            instance.height
        );
    }
    let origin = world_from_optical.translation;
    let (w, h) = (depth.width as usize, depth.height as usize);
    let mut shots = Vec::new();
    for (person, _, side_name, [x, y, bw, bh], reference_m) in feet {
        // The box's whole pixels (corner coordinates [x, x + w)).
        let (u0, v0) = (x.max(0.0) as usize, y.max(0.0) as usize);
        let (u1, v1) = (((x + bw) as usize).min(w), ((y + bh) as usize).min(h));
        let mut distances = Vec::new();
        for v in v0..v1 {
            for u in u0..u1 {
                let i = v * w + u;
                let z = f64::from(depth.depth_m[i]);
                if u32::from(instance.ids[i]) != person || !z.is_finite() {
                    continue;
                }
                let Some(n) = intrinsics.normalised(DVec2::new(u as f64, v as f64)) else {
                    continue;
                };
                let p = world_from_optical.transform_point3(DVec3::new(n.x * z, n.y * z, z));
                distances.push((p - origin).truncate().length());
            }
        }
        if distances.len() < MIN_DEPTH_PIXELS {
            continue;
        }
        distances.sort_by(f64::total_cmp);
        shots.push(FootShot {
            frame: frame.labels.frame,
            person,
            side: side_name,
            point_m: point_of(reference_m),
            reference_m,
            measured_m: distances[distances.len() / 2],
            corrected_m: f64::NAN,
            row_px: None,
        });
    }
    Ok(shots)
}

/// The paper's Table 3 column for a camera: the monocular one for a colour camera, the LiDAR camera's
/// for a depth camera named like `l515`, the stereo camera's for one named like `d455`.
fn paper_column(camera: &str, method: Method) -> Option<PaperFigures> {
    let name = camera.to_ascii_lowercase();
    match method {
        Method::FootBox => Some(PAPER_TABLE_3[0]),
        Method::Depth if name.contains("l515") => Some(PAPER_TABLE_3[1]),
        Method::Depth if name.contains("d455") => Some(PAPER_TABLE_3[2]),
        Method::Depth => None,
    }
}

/// Calibrates one camera on its calibration shots and scores it.
fn characterise_camera(
    recording: &Path,
    camera: String,
    mut r: Readings,
) -> anyhow::Result<CameraFigures> {
    let points: Vec<(f64, Vec<Shot>)> = CALIBRATION_POINTS_M
        .iter()
        .map(|&p| {
            let shots = r
                .shots
                .iter()
                .filter(|s| s.point_m == Some(p))
                .map(|s| Shot {
                    // One measurand per foot.
                    measurand: (u64::from(s.person) << 1) | u64::from(s.side == "right"),
                    reference_m: s.reference_m,
                    measured_m: s.measured_m,
                })
                .collect();
            (p, shots)
        })
        .collect();
    let Some(characterisation) = characterise(&points, REFERENCE_UNCERTAINTY_M) else {
        bail!(
            "{}: camera `{camera}` has on-ground feet at fewer than two of seed 003's calibration points \
             ({:?} m, within {CALIBRATION_TOLERANCE_M} m): record scenes/seed003_calibration.toml",
            recording.display(),
            CALIBRATION_POINTS_M
        );
    };
    for s in &mut r.shots {
        s.corrected_m = characterisation.calibration.correct(s.measured_m);
    }
    let off: Vec<f64> = r
        .shots
        .iter()
        .filter(|s| s.point_m.is_none())
        .map(|s| s.corrected_m - s.reference_m)
        .collect();
    let off_points = (!off.is_empty()).then(|| OffPointFigures {
        shots: off.len(),
        rmse_m: (off.iter().map(|e| e * e).sum::<f64>() / off.len() as f64).sqrt(),
        max_abs_error_m: off.iter().map(|e| e.abs()).fold(0.0, f64::max),
    });
    Ok(CameraFigures {
        paper: paper_column(&camera, r.method),
        camera,
        method: r.method,
        frames: r.frames,
        characterisation,
        off_points,
        shots: r.shots,
    })
}

fn write_report(dir: &Path, m: &FootMetrics) -> anyhow::Result<()> {
    super::eval::write_metrics(dir, m)?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Seed 003: caregiver distance from a monocular camera\n\n`{}`: the on-ground feet at seed 003's \
         calibration points ({} m), d = h·tan β along each foot box's centre row, corrected by the \
         least-squares line through the calibration shots (§5.2). Detector scatter: σ = {} px per box \
         edge. Expanded uncertainties use k = 2 and the paper's {} mm reference uncertainty.\n",
        m.recording,
        CALIBRATION_POINTS_M.map(|p| format!("{p:.3}")).join(", "),
        m.edge_sigma_px,
        m.reference_uncertainty_m * 1e3
    );
    // Table 3: each camera beside the paper's column it compares with.
    let mut header = String::from("| |");
    let mut rule = String::from("|---|");
    for c in &m.cameras {
        let _ = write!(header, " `{}` (bodyscan) |", c.camera);
        rule.push_str("---|");
        if let Some(p) = &c.paper {
            let _ = write!(header, " {} (seed 003) |", p.system);
            rule.push_str("---|");
        }
    }
    let _ = writeln!(md, "Table 3, after correction:\n\n{header}\n{rule}");
    type Row = (
        &'static str,
        fn(&Characterisation) -> f64,
        fn(&PaperFigures) -> f64,
        usize,
    );
    let rows: [Row; 4] = [
        (
            "maximum absolute error, m",
            |c| c.max_abs_error_m,
            |p| p.max_abs_error_m,
            3,
        ),
        (
            "expanded uncertainty (95 %), m",
            |c| c.expanded_uncertainty_m,
            |p| p.expanded_uncertainty_m,
            3,
        ),
        ("RMSE, m", |c| c.rmse_m, |p| p.rmse_m, 4),
        (
            "instrument class (Eq. 17, nearest 0.5)",
            |c| c.instrument_class,
            |p| p.instrument_class,
            1,
        ),
    ];
    for (name, ours, paper, digits) in rows {
        let mut line = format!("| {name} |");
        for c in &m.cameras {
            let _ = write!(line, " {:.digits$} |", ours(&c.characterisation));
            if let Some(p) = &c.paper {
                let _ = write!(line, " {:.digits$} |", paper(p));
            }
        }
        let _ = writeln!(md, "{line}");
    }
    let mut extra = [
        String::from("| Eq. 17 value (rounded up) |"),
        String::from("| shots at the calibration points |"),
        String::from("| before correction: RMSE, m (largest error) |"),
        String::from("| fitted gain, offset (m) |"),
        String::from("| R² of the corrected curve |"),
    ];
    for c in &m.cameras {
        let k = &c.characterisation;
        let cells = [
            format!(
                "{:.2} ({:.1})",
                k.class_value, k.instrument_class_rounded_up
            ),
            format!("{}", k.shots),
            format!(
                "{:.3} ({:.3})",
                k.uncorrected_rmse_m, k.uncorrected_max_abs_error_m
            ),
            format!("{:.4}, {:+.4}", k.calibration.gain, k.calibration.offset_m),
            format!("{:.4}", k.r_squared),
        ];
        for (line, cell) in extra.iter_mut().zip(cells) {
            let _ = write!(line, " {cell} |");
            if c.paper.is_some() {
                line.push_str(" |");
            }
        }
    }
    for line in extra {
        let _ = writeln!(md, "{line}");
    }
    let classes: Vec<String> = PAPER_TABLE_3
        .iter()
        .zip(&m.paper_classes_by_eq17)
        .map(|(p, (v, nearest, up))| {
            format!(
                "{:.3} m → {v:.2} (nearest 0.5: {nearest:.1}, rounded up: {up:.1}; the paper: {:.1})",
                p.max_abs_error_m, p.instrument_class
            )
        })
        .collect();
    let _ = writeln!(
        md,
        "\nEq. 17 with the full scale at the farthest point (1.4 m), on the paper's own largest errors: {}. \
         The paper says it rounds to the nearest 0.5; its classes are those rounded up.\n",
        classes.join("; ")
    );
    for c in &m.cameras {
        let _ = writeln!(
            md,
            "## `{}` ({}, {} frames)\n\n| point, m | shots | mean truth, m | mean reading, m | mean corrected, m | \
             2Δ (one foot's shots), m | u = Δ/√3, m | U (k = 2), m | largest error, m |{}\n|---|---|---|---|---|---|---|---|---|{}",
            c.camera,
            match c.method {
                Method::FootBox => "seed 003's estimator on the foot boxes",
                Method::Depth => "median depth over the foot",
            },
            c.frames,
            if c.method == Method::FootBox { " seed 003 2Δ (Table 2), m |" } else { "" },
            if c.method == Method::FootBox { "---|" } else { "" },
        );
        for p in &c.characterisation.points {
            let paper = PAPER_TABLE_2
                .iter()
                .find(|(d, _)| (d - p.nominal_m).abs() < 1e-9)
                .map_or("—".to_string(), |(_, v)| format!("{v:.3}"));
            let _ = writeln!(
                md,
                "| {:.3} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |{}",
                p.nominal_m,
                p.shots,
                p.mean_reference_m,
                p.mean_uncorrected_m,
                p.mean_corrected_m,
                p.two_delta_m,
                p.standard_uncertainty_m,
                p.expanded_uncertainty_m,
                p.max_abs_error_m,
                if c.method == Method::FootBox {
                    format!(" {paper} |")
                } else {
                    String::new()
                }
            );
        }
        if let Some(o) = &c.off_points {
            let _ = writeln!(
                md,
                "\nOn-ground feet away from the points, corrected: {} readings, RMSE {:.4} m, largest error \
                 {:.4} m.",
                o.shots, o.rmse_m, o.max_abs_error_m
            );
        }
        let png = format!("calibration_{}.png", c.camera);
        let _ = writeln!(md, "\n![calibration curve of `{}`]({png})\n", c.camera);
        calibration_plot(&dir.join(&png), c)?;
    }
    super::eval::write_summary(dir, &md)?;
    Ok(())
}

/// The calibration curve before and after correction with the ideal line, as the paper's Figs. 6 and 7:
/// mean reading per calibration point against its mean true distance.
fn calibration_plot(path: &Path, c: &CameraFigures) -> anyhow::Result<()> {
    let points = &c.characterisation.points;
    let truth: Vec<f64> = points.iter().map(|p| p.mean_reference_m).collect();
    let lo = truth.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = truth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let ideal = Line {
        name: "ideal (reading = truth)".to_string(),
        points: vec![(lo, lo), (hi, hi)],
        color: PALETTE[2],
        markers: false,
    };
    let before = Line {
        name: "before correction".to_string(),
        points: points
            .iter()
            .map(|p| (p.mean_reference_m, p.mean_uncorrected_m))
            .collect(),
        color: PALETTE[1],
        markers: true,
    };
    let after = Line {
        name: "after correction".to_string(),
        points: points
            .iter()
            .map(|p| (p.mean_reference_m, p.mean_corrected_m))
            .collect(),
        color: PALETTE[0],
        markers: true,
    };
    let ys = [&before, &after, &ideal]
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
    let pad = 0.05 * (ys.1 - ys.0).max(0.1);
    line_chart(
        path,
        &format!("Calibration curve of `{}`", c.camera),
        ("true distance (m)", "reading (m)"),
        &[ideal, before, after],
        Some((ys.0 - pad, ys.1 + pad)),
    )
}
