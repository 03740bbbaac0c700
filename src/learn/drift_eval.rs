//! `bodyscan eval RECORDING.mcap --estimator seed004_drift`: seed 004's pelvis tracking (§3.3, §4.4) on a
//! recorded closed-loop walk — the IMUs alone against the IMUs corrected by the LiDAR — and the drift at
//! each return to the start, beside the paper's Table 2.
//!
//! The person wearing IMUs on the pelvis, both thighs and both shanks (segments `pelvis`, `left_hip`,
//! `left_knee`, `right_hip`, `right_knee`) is tracked from the first sweep that fixes their pelvis:
//! - **calibration**: their height is the highest top of their returns over the first second of sweeps
//!   (the floor is the world's z = 0, where the LiDAR's extrinsic calibration puts it), the leg lengths
//!   follow from it, the IMU-only pelvis starts at the first LiDAR fix, and each IMU's orientation at
//!   the first sample from then on is its calibration orientation;
//! - **IMU only**: [`LegOdometry`] on the gyro-integrated orientations;
//! - **multi-sensor**: [`PelvisFilter`], the odometry's steps corrected by every sweep's fix.
//!
//! A round ends where the true pelvis comes back nearest the start after leaving it by more than
//! [`ROUND_LEAVE_M`]; the drift of a round is the horizontal distance between the estimate and the true
//! pelvis there, as the paper reads its position at the start after each round. The segmentation is the
//! recording's own (each point's instance id), so this scores the tracking, not a detector.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use glam::{Quat, Vec2, Vec3};
use serde::Serialize;

use bodyscan_estimators::seed004::{
    pelvis_fix, GyroOrientation, LegOdometry, LegSegments, LowerBody, PelvisFilter,
    PelvisFilterSettings,
};
use bodyscan_export::{read_imu_messages, read_people_sweeps, Background, ImuMessage};

use super::eval::mean;
use crate::plot::{line_chart, Line, PALETTE};

/// The segments whose IMUs carry the pelvis, in [`LowerBody`]'s order: pelvis, left thigh, right thigh,
/// left shank, right shank.
pub const SEGMENTS: [&str; 5] = ["pelvis", "left_hip", "right_hip", "left_knee", "right_knee"];

/// The true pelvis must go this far from the start before a return to it ends a round, metres.
pub const ROUND_LEAVE_M: f64 = 2.0;

/// How long the height is read for at calibration, seconds.
pub const CALIBRATION_S: f64 = 1.0;

/// Seed 004's Table 2: drift after each round of its ~36 m loop, cm (IMU only, multi-sensor).
pub const PAPER_TABLE_2: [(f64, f64); 4] = [
    (6.4339, 9.1725),
    (13.9382, 12.5533),
    (43.0608, 11.6600),
    (45.4884, 9.1796),
];

/// The length of one round of the paper's loop, metres.
pub const PAPER_ROUND_M: f64 = 36.0;

/// One sweep of the track.
#[derive(Clone, Debug, Serialize)]
pub struct TrackPoint {
    /// Time, seconds since the scenario start (the person's observation instant in the sweep).
    pub t_s: f64,
    /// The true pelvis, world x, y, metres.
    pub truth_m: [f64; 2],
    /// The IMU-only estimate.
    pub imu_only_m: [f64; 2],
    /// The multi-sensor estimate (after this sweep's fix, if it had one).
    pub fused_m: [f64; 2],
    /// This sweep's LiDAR fix, if the person's hips were seen.
    pub fix_m: Option<[f64; 2]>,
}

/// The drift at the end of one round.
#[derive(Clone, Debug, Serialize)]
pub struct RoundDrift {
    /// Round number, from 1.
    pub round: usize,
    /// When it ended, seconds.
    pub t_s: f64,
    /// The true pelvis's path length since the start, metres.
    pub walked_m: f64,
    /// |IMU-only − truth|, horizontal, cm.
    pub imu_only_cm: f64,
    /// |multi-sensor − truth|, horizontal, cm.
    pub fused_cm: f64,
}

/// Position error over the whole track, cm.
#[derive(Clone, Debug, Serialize)]
pub struct TrackErrors {
    /// Root mean square of the horizontal error over every sweep.
    pub rmse_cm: f64,
    /// Largest horizontal error.
    pub max_cm: f64,
}

impl TrackErrors {
    fn of(errors: &[f64]) -> TrackErrors {
        TrackErrors {
            rmse_cm: mean(&errors.iter().map(|e| e * e).collect::<Vec<_>>()).sqrt(),
            max_cm: errors.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// `metrics.json` of a drift evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct DriftMetrics {
    /// The MCAP file.
    pub recording: String,
    /// The LiDAR whose fixes were used.
    pub sensor: String,
    /// The person tracked.
    pub person: u32,
    /// Their stature label, metres.
    pub stature_m: f64,
    /// The height calibration read from the LiDAR, metres.
    pub estimated_stature_m: f64,
    /// IMU samples per segment used.
    pub imu_samples: usize,
    /// Sweeps tracked.
    pub sweeps: usize,
    /// Sweeps whose returns fixed the pelvis.
    pub fixes: usize,
    /// The true pelvis's path length, metres.
    pub walked_m: f64,
    /// The filter's noise.
    pub odometry_sigma_per_m: f64,
    pub fix_sigma_m: f64,
    /// Drift at each return to the start.
    pub rounds: Vec<RoundDrift>,
    /// Root mean square of the rounds' drifts, cm (the paper's "RMSE drift"): IMU only, multi-sensor.
    pub rmse_drift_imu_only_cm: f64,
    pub rmse_drift_fused_cm: f64,
    /// The paper's, from its Table 2.
    pub paper_rmse_drift_imu_only_cm: f64,
    pub paper_rmse_drift_fused_cm: f64,
    /// Over every sweep.
    pub imu_only: TrackErrors,
    pub fused: TrackErrors,
    /// The track, one point per sweep.
    pub track: Vec<TrackPoint>,
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.map(|x| x * x).collect();
    mean(&v).sqrt()
}

fn xy(v: Vec2) -> [f64; 2] {
    [f64::from(v.x), f64::from(v.y)]
}

fn horizontal(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// One IMU frame of the five segments.
struct Frame<'a> {
    t_ns: u64,
    samples: [&'a ImuMessage; 5],
}

/// The person wearing all of [`SEGMENTS`], and their five IMUs' samples as frames at common times.
fn imu_frames<'a>(
    recording: &Path,
    imus: &'a BTreeMap<String, Vec<ImuMessage>>,
) -> anyhow::Result<(u32, Vec<Frame<'a>>)> {
    let mut worn: BTreeMap<u32, [Option<&'a Vec<ImuMessage>>; 5]> = BTreeMap::new();
    for samples in imus.values() {
        let Some(first) = samples.first() else {
            continue;
        };
        if let Some(k) = SEGMENTS.iter().position(|s| *s == first.segment) {
            worn.entry(first.person_id).or_default()[k] = Some(samples);
        }
    }
    let Some((person, streams)) = worn.into_iter().find_map(|(id, worn)| match worn {
        [Some(a), Some(b), Some(c), Some(d), Some(e)] => Some((id, [a, b, c, d, e])),
        _ => None,
    }) else {
        bail!(
            "{}: nobody wears IMUs on all of {} (add `[[imu_sets]]` for the person to the scenario)",
            recording.display(),
            SEGMENTS.join(", ")
        );
    };
    let n = streams.iter().map(|s| s.len()).min().unwrap_or(0);
    let mut frames = Vec::with_capacity(n);
    for k in 0..n {
        let samples = streams.map(|stream| &stream[k]);
        let t_ns = samples[0].t_ns;
        if samples.iter().any(|s| s.t_ns != t_ns) {
            bail!(
                "{}: person {person}'s IMUs on {} do not sample together (sample {k}); give them one rate",
                recording.display(),
                SEGMENTS.join(", ")
            );
        }
        frames.push(Frame { t_ns, samples });
    }
    Ok((person, frames))
}

fn quat(q: [f32; 4]) -> Quat {
    Quat::from_array(q).normalize()
}

fn vec3(v: [f32; 3]) -> Vec3 {
    Vec3::from_array(v)
}

fn lower_body(o: &[Quat; 5]) -> LowerBody {
    LowerBody {
        pelvis: o[0],
        thighs: [o[1], o[2]],
        shanks: [o[3], o[4]],
    }
}

/// Tracks the person with the lower-body IMUs through the recording and writes the report.
pub fn eval_drift(
    recording: &Path,
    output: &Path,
    settings: PelvisFilterSettings,
) -> anyhow::Result<DriftMetrics> {
    let imus =
        read_imu_messages(recording).with_context(|| format!("reading {}", recording.display()))?;
    let (person, frames) = imu_frames(recording, &imus)?;
    let sweeps = read_people_sweeps(recording, Background::Skip)
        .with_context(|| format!("reading {}", recording.display()))?;
    let Some((sensor, sweeps)) = sweeps.into_iter().max_by_key(|(_, s)| s.len()) else {
        bail!(
            "{}: no LiDAR sweeps with people labels (record a scenario with a LiDAR and people)",
            recording.display()
        );
    };

    // Each sweep the person is labelled in: time, truth, returns in the world frame, sensor position.
    struct Seen {
        t_s: f64,
        truth: [f64; 2],
        stature_m: f64,
        points: Vec<Vec3>,
        sensor: Vec3,
    }
    let mut seen = Vec::new();
    for sweep in &sweeps {
        let Some(label) = sweep.labels.people.iter().find(|p| p.id == person) else {
            continue;
        };
        let Some(pelvis) = label.joints.get("pelvis") else {
            bail!(
                "{}: person {person}'s labels have no pelvis joint",
                recording.display()
            );
        };
        let pose = sweep.world_from_sensor;
        seen.push(Seen {
            t_s: label.t_ns as f64 * 1e-9,
            truth: [f64::from(pelvis[0]), f64::from(pelvis[1])],
            stature_m: f64::from(label.stature_m),
            points: sweep
                .points
                .get(&person)
                .map(|p| p.iter().map(|&q| pose.transform_point3(q)).collect())
                .unwrap_or_default(),
            sensor: pose.translation.into(),
        });
    }
    let top = |s: &Seen| {
        s.points
            .iter()
            .map(|p| p.z)
            .fold(f32::NEG_INFINITY, f32::max)
    };
    let Some(first) = seen.iter().position(|s| !s.points.is_empty()) else {
        bail!(
            "{}: `{sensor}` never sees person {person}",
            recording.display()
        );
    };
    let estimated_stature = seen[first..]
        .iter()
        .take_while(|s| s.t_s <= seen[first].t_s + CALIBRATION_S)
        .map(top)
        .fold(f32::NEG_INFINITY, f32::max);
    let legs = LegSegments::from_stature(estimated_stature);
    let fix = |s: &Seen| pelvis_fix(&s.points, estimated_stature, s.sensor);
    let Some(start) = seen[first..].iter().position(|s| fix(s).is_some()) else {
        bail!(
            "{}: `{sensor}` never sees person {person}'s hips",
            recording.display()
        );
    };
    let seen = &seen[first + start..];
    let start_fix = fix(&seen[0]).unwrap_or_else(|| unreachable!());
    let t0_ns = (seen[0].t_s * 1e9).round() as u64;
    let Some(k0) = frames.iter().position(|f| f.t_ns >= t0_ns) else {
        bail!(
            "{}: no IMU samples after the first LiDAR fix at {:.2} s",
            recording.display(),
            seen[0].t_s
        );
    };

    // Calibration: the IMUs' orientations now, the pelvis at the fix.
    let frames = &frames[k0..];
    let t_of = |f: &Frame| f.t_ns as f64 * 1e-9;
    let mut gyros = frames[0]
        .samples
        .map(|s| GyroOrientation::new(quat(s.orientation_xyzw), t_of(&frames[0])));
    // The odometry compares its ankles' heights and never uses its own: it starts at the floor's.
    let mut odometry = LegOdometry::new(
        legs,
        start_fix.extend(0.0),
        &lower_body(&gyros.map(|g| g.orientation())),
    );
    let mut filter = PelvisFilter::new(start_fix, settings.fix_sigma_m, settings);

    let mut track = Vec::with_capacity(seen.len());
    let mut fixes = 0;
    let mut next = 0;
    let mut previous = odometry.pelvis();
    for (k, frame) in frames.iter().enumerate() {
        if k > 0 {
            let before = &frames[k - 1];
            let t = t_of(frame);
            let orientations: [Quat; 5] = std::array::from_fn(|i| {
                // The mean of the interval's two measured rates.
                let omega = 0.5
                    * (vec3(before.samples[i].angular_velocity)
                        + vec3(frame.samples[i].angular_velocity));
                gyros[i].advance(t, omega)
            });
            let pelvis = odometry.update(&lower_body(&orientations));
            filter.predict((pelvis - previous).truncate());
            previous = pelvis;
        }
        // The sweeps whose instant has come by this frame.
        let until = frames.get(k + 1).map_or(f64::INFINITY, t_of);
        while next < seen.len() && seen[next].t_s < until {
            let s = &seen[next];
            let f = fix(s);
            if let Some(f) = f {
                filter.update(f);
                fixes += 1;
            }
            track.push(TrackPoint {
                t_s: s.t_s,
                truth_m: s.truth,
                imu_only_m: xy(odometry.pelvis().truncate()),
                fused_m: xy(filter.position()),
                fix_m: f.map(xy),
            });
            next += 1;
        }
    }
    if track.len() < 2 {
        bail!(
            "{}: person {person} was tracked over fewer than two sweeps",
            recording.display()
        );
    }

    // Rounds: each return nearest the start after going more than ROUND_LEAVE_M from it.
    let origin = track[0].truth_m;
    let mut walked = vec![0.0; track.len()];
    for i in 1..track.len() {
        walked[i] = walked[i - 1] + horizontal(track[i].truth_m, track[i - 1].truth_m);
    }
    let mut rounds = Vec::new();
    let mut away = false;
    let mut nearest: Option<usize> = None;
    for (i, p) in track.iter().enumerate() {
        let d = horizontal(p.truth_m, origin);
        if d > ROUND_LEAVE_M {
            // Leaving again: the return before this one is a round's end.
            rounds.extend(nearest.take());
            away = true;
        } else if away
            && d < 0.5 * ROUND_LEAVE_M
            && nearest.is_none_or(|j| d < horizontal(track[j].truth_m, origin))
        {
            nearest = Some(i);
        }
    }
    rounds.extend(nearest);
    let rounds: Vec<RoundDrift> = rounds
        .into_iter()
        .enumerate()
        .map(|(r, i)| RoundDrift {
            round: r + 1,
            t_s: track[i].t_s,
            walked_m: walked[i],
            imu_only_cm: 100.0 * horizontal(track[i].imu_only_m, track[i].truth_m),
            fused_cm: 100.0 * horizontal(track[i].fused_m, track[i].truth_m),
        })
        .collect();
    let errors = |f: fn(&TrackPoint) -> [f64; 2]| -> Vec<f64> {
        track
            .iter()
            .map(|p| 100.0 * horizontal(f(p), p.truth_m))
            .collect()
    };
    let metrics = DriftMetrics {
        recording: recording.display().to_string(),
        sensor,
        person,
        stature_m: seen[0].stature_m,
        estimated_stature_m: f64::from(estimated_stature),
        imu_samples: frames.len(),
        sweeps: track.len(),
        fixes,
        walked_m: walked[walked.len() - 1],
        odometry_sigma_per_m: f64::from(settings.odometry_sigma_per_m),
        fix_sigma_m: f64::from(settings.fix_sigma_m),
        rmse_drift_imu_only_cm: rms(rounds.iter().map(|r| r.imu_only_cm)),
        rmse_drift_fused_cm: rms(rounds.iter().map(|r| r.fused_cm)),
        paper_rmse_drift_imu_only_cm: rms(PAPER_TABLE_2.iter().map(|r| r.0)),
        paper_rmse_drift_fused_cm: rms(PAPER_TABLE_2.iter().map(|r| r.1)),
        rounds,
        imu_only: TrackErrors::of(&errors(|p| p.imu_only_m)),
        fused: TrackErrors::of(&errors(|p| p.fused_m)),
        track,
    };
    write_report(output, &metrics)?;
    Ok(metrics)
}

fn write_report(dir: &Path, m: &DriftMetrics) -> anyhow::Result<()> {
    super::eval::write_metrics(dir, m)?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Seed 004: pelvis drift on a closed loop, IMU only and with the LiDAR\n\n`{}`: person {} \
         (stature {:.3} m, {:.3} m from the LiDAR `{}` at calibration), {} IMU frames, {} sweeps ({} with a \
         pelvis fix), {:.1} m walked.\n",
        m.recording,
        m.person,
        m.stature_m,
        m.estimated_stature_m,
        m.sensor,
        m.imu_samples,
        m.sweeps,
        m.fixes,
        m.walked_m
    );
    let _ = writeln!(
        md,
        "Drift at each return to the start (horizontal |estimate − truth|, cm); the paper's rounds are \
         ~{PAPER_ROUND_M:.0} m each:\n\n\
         | round | walked, m | bodyscan IMU only | bodyscan multi-sensor | seed 004 IMU only | seed 004 \
         multi-sensor |\n|---|---|---|---|---|---|"
    );
    for r in &m.rounds {
        let paper = PAPER_TABLE_2
            .get(r.round - 1)
            .map_or(("—".to_string(), "—".to_string()), |p| {
                (format!("{:.2}", p.0), format!("{:.2}", p.1))
            });
        let _ = writeln!(
            md,
            "| {} | {:.1} | {:.2} | {:.2} | {} | {} |",
            r.round, r.walked_m, r.imu_only_cm, r.fused_cm, paper.0, paper.1
        );
    }
    let _ = writeln!(
        md,
        "| RMSE drift | | {:.2} | {:.2} | {:.2} | {:.2} |\n",
        m.rmse_drift_imu_only_cm,
        m.rmse_drift_fused_cm,
        m.paper_rmse_drift_imu_only_cm,
        m.paper_rmse_drift_fused_cm
    );
    let _ = writeln!(
        md,
        "Over every sweep: IMU only RMSE {:.2} cm (largest {:.2}), multi-sensor RMSE {:.2} cm (largest \
         {:.2}). Filter: odometry σ {:.3} m per m stepped, fix σ {:.3} m.\n",
        m.imu_only.rmse_cm, m.imu_only.max_cm, m.fused.rmse_cm, m.fused.max_cm,
        m.odometry_sigma_per_m, m.fix_sigma_m
    );
    md.push_str("![trajectory](trajectory.png)\n\n![error over time](error_over_time.png)\n");
    super::eval::write_summary(dir, &md)?;

    let line = |name: &str, color: usize, f: fn(&TrackPoint) -> [f64; 2]| Line {
        name: name.to_string(),
        points: m
            .track
            .iter()
            .map(|p| {
                let v = f(p);
                (v[0], v[1])
            })
            .collect(),
        color: PALETTE[color],
        markers: false,
    };
    line_chart(
        &dir.join("trajectory.png"),
        "Pelvis trajectory (world frame)",
        ("x (m)", "y (m)"),
        &[
            line("truth", 2, |p| p.truth_m),
            line("IMU only", 1, |p| p.imu_only_m),
            line("IMU + LiDAR", 0, |p| p.fused_m),
        ],
        None,
    )?;
    let error = |name: &str, color: usize, f: fn(&TrackPoint) -> [f64; 2]| Line {
        name: name.to_string(),
        points: m
            .track
            .iter()
            .map(|p| (p.t_s, 100.0 * horizontal(f(p), p.truth_m)))
            .collect(),
        color: PALETTE[color],
        markers: false,
    };
    line_chart(
        &dir.join("error_over_time.png"),
        "Horizontal pelvis error",
        ("time (s)", "error (cm)"),
        &[
            error("IMU only", 1, |p| p.imu_only_m),
            error("IMU + LiDAR", 0, |p| p.fused_m),
        ],
        None,
    )?;
    Ok(())
}
