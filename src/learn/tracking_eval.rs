//! `bodyscan eval RECORDING.mcap --estimator seed002_tracking`: seed 002's hip tracker on the horizontal
//! scanner's lines (§3.2, §4.2) — the paper's particle filter beside the direct circle solve — scored
//! against the person's true pelvis, and against the head as the paper's motion capture measured it.
//!
//! The background is what a device records in advance, the empty room: here, along each step, the
//! farthest return of the whole recording (a person moves on, the room stays). Both trackers then see
//! only ranges; the labels are used for scoring alone.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use glam::{Vec2, Vec3};
use serde::Serialize;

use bodyscan_estimators::{
    HipParticleFilter, HipParticleFilterSettings, HipTracker, HipTrackerSettings, ScanReturn,
};
use bodyscan_export::{read_people_sweeps, read_scan_lines, Background, ScanLine};

use super::eval::{binned, mean, BinMetric};
use crate::plot::{line_chart, Line, PALETTE};

/// Seed 002's tracking error against motion capture of the head (§4.2, Fig. 14), millimetres.
pub const PAPER_MEAN_ERROR_MM: f64 = 272.0;

/// One scan's estimates.
#[derive(Clone, Debug, Serialize)]
pub struct TrackedScan {
    /// Scan time, seconds.
    pub t_s: f64,
    /// The person's true pelvis, scanner frame x, y, metres.
    pub pelvis_m: [f64; 2],
    /// Their head, scanner frame x, y, metres.
    pub head_m: [f64; 2],
    /// The direct solve's estimate.
    pub direct_m: Option<[f64; 2]>,
    /// The particle filter's estimate.
    pub particle_m: Option<[f64; 2]>,
}

/// One tracker's figures.
#[derive(Clone, Debug, Serialize)]
pub struct TrackerErrors {
    /// Scans with an estimate, of those scored.
    pub tracked: usize,
    /// Mean horizontal distance to the true pelvis, mm.
    pub mean_error_mm: f64,
    /// Root mean square of it, mm.
    pub rmse_mm: f64,
    /// Largest, mm.
    pub max_error_mm: f64,
    /// Mean horizontal distance to the true head, mm (the paper's reference).
    pub mean_error_to_head_mm: f64,
    /// Mean error to the pelvis per 0.5 m of distance from the scanner, mm.
    pub by_distance: Vec<BinMetric>,
}

/// `metrics.json` of a tracking evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct TrackingMetrics {
    /// The MCAP file.
    pub recording: String,
    /// The horizontal scanner.
    pub sensor: String,
    /// The person scored (the lowest id labelled).
    pub person: u32,
    /// Scans scored.
    pub scans: usize,
    /// The particle filter's settings: particles, λ and α (mm), T (s), seed.
    pub particles: usize,
    pub lambda_mm: f64,
    pub alpha_mm: f64,
    pub history_s: f64,
    pub seed: u64,
    /// The direct solve (`HipTracker`).
    pub direct: TrackerErrors,
    /// The particle filter (`HipParticleFilter`).
    pub particle_filter: TrackerErrors,
    /// The paper's mean error to the head, mm.
    pub paper_mean_error_mm: f64,
    /// Every scan.
    pub track: Vec<TrackedScan>,
}

fn xy(v: Vec2) -> [f64; 2] {
    [f64::from(v.x), f64::from(v.y)]
}

fn distance_mm(a: [f64; 2], b: [f64; 2]) -> f64 {
    1e3 * (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Each step's return with the empty room's range behind it: the farthest return along the step over
/// every line (+∞ where the room never returns).
fn scan_returns(line: &ScanLine, background: &[f32]) -> Vec<ScanReturn> {
    line.ranges_m
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let a = line.angle_rad(i) as f32;
            ScanReturn {
                point: Vec2::from_angle(a) * r,
                range_m: r,
                background_m: background[i],
            }
        })
        .collect()
}

/// Runs both trackers over the recording's horizontal scanner and writes the report.
pub fn eval_tracking(
    recording: &Path,
    output: &Path,
    settings: HipParticleFilterSettings,
) -> anyhow::Result<TrackingMetrics> {
    let context = || format!("reading {}", recording.display());
    let mut lines = read_scan_lines(recording).with_context(context)?;
    let sweeps = read_people_sweeps(recording, Background::Skip).with_context(context)?;
    // The planar scanner with people labels and the most lines (a pan scanner's lines have none).
    let Some((sensor, sweeps)) = sweeps
        .into_iter()
        .filter(|(name, _)| lines.contains_key(name))
        .max_by_key(|(_, s)| s.len())
    else {
        bail!(
            "{}: no planar scanner with people labels (record a scenario with a horizontal \
             scanner such as scenes/seed002_room.toml's utm_track)",
            recording.display()
        );
    };
    let lines = lines.remove(&sensor).unwrap_or_default();
    let steps = lines.first().map_or(0, |l| l.ranges_m.len());
    if lines.iter().any(|l| l.ranges_m.len() != steps) {
        bail!(
            "{}: `{sensor}`'s scan lines differ in length",
            recording.display()
        );
    }
    let mut background = vec![f32::NEG_INFINITY; steps];
    for line in &lines {
        for (b, &r) in background.iter_mut().zip(&line.ranges_m) {
            if r.is_finite() {
                *b = b.max(r);
            }
        }
    }
    for b in &mut background {
        if !b.is_finite() {
            *b = f32::INFINITY;
        }
    }
    let Some(person) = sweeps
        .iter()
        .flat_map(|s| s.labels.people.iter().map(|p| p.id))
        .min()
    else {
        bail!("{}: `{sensor}` labels nobody", recording.display());
    };

    let contour = HipTrackerSettings::default();
    let mut direct = HipTracker::new(contour);
    let mut particle = HipParticleFilter::new(settings, contour);
    let mut track = Vec::new();
    for sweep in &sweeps {
        let Some(line) = lines.get(sweep.labels.sweep as usize) else {
            bail!(
                "{}: `{sensor}` has labels for sweep {} but no scan line",
                recording.display(),
                sweep.labels.sweep
            );
        };
        let scan = scan_returns(line, &background);
        let t_s = line.t_ns as f64 * 1e-9;
        let d = direct.update(&scan);
        let p = particle.update(t_s, &scan);
        let Some(label) = sweep.labels.people.iter().find(|l| l.id == person) else {
            continue;
        };
        let sensor_from_world = sweep.world_from_sensor.inverse();
        let in_scanner = |joint: &str| {
            label.joints.get(joint).map(|j| {
                xy(sensor_from_world
                    .transform_point3(Vec3::from_array(*j))
                    .truncate())
            })
        };
        let (Some(pelvis_m), Some(head_m)) = (in_scanner("pelvis"), in_scanner("head")) else {
            bail!(
                "{}: person {person}'s labels lack the pelvis or head joint",
                recording.display()
            );
        };
        track.push(TrackedScan {
            t_s,
            pelvis_m,
            head_m,
            direct_m: d.map(xy),
            particle_m: p.map(xy),
        });
    }
    if track.is_empty() {
        bail!(
            "{}: person {person} is never labelled on `{sensor}`",
            recording.display()
        );
    }
    let errors = |estimate: fn(&TrackedScan) -> Option<[f64; 2]>| {
        let scored: Vec<(&TrackedScan, [f64; 2])> = track
            .iter()
            .filter_map(|s| estimate(s).map(|e| (s, e)))
            .collect();
        let to_pelvis: Vec<f64> = scored
            .iter()
            .map(|(s, e)| distance_mm(*e, s.pelvis_m))
            .collect();
        let to_head: Vec<f64> = scored
            .iter()
            .map(|(s, e)| distance_mm(*e, s.head_m))
            .collect();
        TrackerErrors {
            tracked: scored.len(),
            mean_error_mm: mean(&to_pelvis),
            rmse_mm: mean(&to_pelvis.iter().map(|e| e * e).collect::<Vec<_>>()).sqrt(),
            max_error_mm: to_pelvis.iter().copied().fold(0.0, f64::max),
            mean_error_to_head_mm: mean(&to_head),
            by_distance: binned(
                scored.len(),
                0.5,
                |i| scored[i].0.pelvis_m[0].hypot(scored[i].0.pelvis_m[1]),
                |i| to_pelvis[i],
            ),
        }
    };
    let metrics = TrackingMetrics {
        recording: recording.display().to_string(),
        sensor,
        person,
        scans: track.len(),
        particles: settings.particles,
        lambda_mm: f64::from(settings.lambda_mm),
        alpha_mm: f64::from(settings.alpha_mm),
        history_s: settings.history_s,
        seed: settings.seed,
        direct: errors(|s| s.direct_m),
        particle_filter: errors(|s| s.particle_m),
        paper_mean_error_mm: PAPER_MEAN_ERROR_MM,
        track,
    };
    write_report(output, &metrics)?;
    Ok(metrics)
}

fn write_report(dir: &Path, m: &TrackingMetrics) -> anyhow::Result<()> {
    super::eval::write_metrics(dir, m)?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Seed 002: tracking the hip on the horizontal scanner\n\n`{}`, scanner `{}`: person {} over {} \
         scans. Particle filter: {} particles, λ = {} mm, α = {} mm, T = {} s, seed {}.\n",
        m.recording,
        m.sensor,
        m.person,
        m.scans,
        m.particles,
        m.lambda_mm,
        m.alpha_mm,
        m.history_s,
        m.seed
    );
    let _ = writeln!(
        md,
        "| | direct circle solve | particle filter | seed 002 (§4.2) |\n|---|---|---|---|"
    );
    let (d, p) = (&m.direct, &m.particle_filter);
    let _ = writeln!(
        md,
        "| scans tracked | {} of {} | {} of {} | |",
        d.tracked, m.scans, p.tracked, m.scans
    );
    let _ = writeln!(
        md,
        "| mean error to the pelvis, mm | {:.0} | {:.0} | |\n| RMSE to the pelvis, mm | {:.0} | {:.0} | \
         |\n| largest error to the pelvis, mm | {:.0} | {:.0} | |\n| mean error to the head, mm | {:.0} | \
         {:.0} | {:.0} (against motion capture of the head) |",
        d.mean_error_mm,
        p.mean_error_mm,
        d.rmse_mm,
        p.rmse_mm,
        d.max_error_mm,
        p.max_error_mm,
        d.mean_error_to_head_mm,
        p.mean_error_to_head_mm,
        m.paper_mean_error_mm
    );
    let _ = writeln!(
        md,
        "\nBy distance from the scanner (mean error to the pelvis, mm):\n\n| distance, m | direct | n | \
         particle filter | n |\n|---|---|---|---|---|"
    );
    for b in &d.by_distance {
        let pf = p
            .by_distance
            .iter()
            .find(|q| q.lo == b.lo)
            .map_or(("—".to_string(), 0), |q| {
                (format!("{:.0}", q.value), q.count)
            });
        let _ = writeln!(
            md,
            "| {:.1} – {:.1} | {:.0} | {} | {} | {} |",
            b.lo, b.hi, b.value, b.count, pf.0, pf.1
        );
    }
    md.push_str("\n![tracks](tracks.png)\n\n![error over time](tracking_error.png)\n");
    super::eval::write_summary(dir, &md)?;

    let path_line = |name: &str, color: usize, f: &dyn Fn(&TrackedScan) -> Option<[f64; 2]>| Line {
        name: name.to_string(),
        points: m.track.iter().filter_map(f).map(|v| (v[0], v[1])).collect(),
        color: PALETTE[color],
        markers: false,
    };
    line_chart(
        &dir.join("tracks.png"),
        "Hip tracks (scanner frame)",
        ("x (m)", "y (m)"),
        &[
            path_line("true pelvis", 2, &|s| Some(s.pelvis_m)),
            path_line("direct solve", 1, &|s| s.direct_m),
            path_line("particle filter", 0, &|s| s.particle_m),
        ],
        None,
    )?;
    let error_line = |name: &str, color: usize, f: fn(&TrackedScan) -> Option<[f64; 2]>| Line {
        name: name.to_string(),
        points: m
            .track
            .iter()
            .filter_map(|s| f(s).map(|e| (s.t_s, distance_mm(e, s.pelvis_m))))
            .collect(),
        color: PALETTE[color],
        markers: false,
    };
    line_chart(
        &dir.join("tracking_error.png"),
        "Distance from the true pelvis",
        ("time (s)", "error (mm)"),
        &[
            error_line("direct solve", 1, |s| s.direct_m),
            error_line("particle filter", 0, |s| s.particle_m),
        ],
        None,
    )?;
    Ok(())
}
