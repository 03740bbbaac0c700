//! `bodyscan run`: every sweep of every sensor, in time order, cast and written to one MCAP file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context as _;
use glam::{Quat, Vec3};

use bodyscan_estimators::{HipTracker, HipTrackerSettings, ScanReturn};
use bodyscan_export::{
    image, CameraCalibrationRecord, CameraImage, CameraLabels, CameraPersonLabel, CloudPoint,
    CocoDataset, FootLabel, FrameTransformRecord, ImuMessage, PanCloudPoint, PeopleLabels,
    PersonGeometry, PersonLabel, Recorder, RecorderOptions, ScanLineLabels, ScanLinePerson,
    WORLD_FRAME,
};
use bodyscan_human::{Joint, JOINT_ANGLES};
use bodyscan_sensors::camera::{body_from_optical, DepthKind, Visibility};
use bodyscan_sensors::{
    observe_people, CameraFrame, CameraRenderer, LidarCaster, PanControl, PanScan, PanScanCaster,
    PanScanner, PanTarget, PanTrajectory, PersonAnnotation, PersonObservation, ScanSettings,
    SensorTrack, Sweep, PAN_STEP_NANOS,
};
use bodyscan_sim::time::{seconds_from_nanos, Nanos};
use bodyscan_sim::world::{CastScene, World};

use crate::scenario::{CameraStream, LoadedScenario};
use crate::setup::{CameraSetup, ImuSetup, PanSetup, SensorSetup, Setup};

/// Frame of the platform that carries the sensors.
pub const PLATFORM_FRAME: &str = "platform";

/// What a run did.
#[derive(Debug, Default)]
pub struct RunReport {
    /// Sweeps written (all sensors).
    pub sweeps: u64,
    /// Rays cast.
    pub rays: u64,
    /// Points with a return.
    pub returns: u64,
    /// Points on people.
    pub person_points: u64,
    /// Wall time of the casting loop, seconds.
    pub wall_s: f64,
    /// Whether Ctrl-C stopped it early.
    pub interrupted: bool,
    /// Bytes written.
    pub bytes: u64,
    /// Largest pose-time error seen on a person hit, ns.
    pub max_pose_error_nanos: Nanos,
    /// IMU samples written.
    pub imu_samples: u64,
    /// Points on people seen by each pan scanner in each posture: `(scanner, posture)` → points per
    /// path (index 0 direct, then each mirror), and the scan lines that crossed someone in that posture.
    pub pan_points: BTreeMap<(String, String), (Vec<u64>, u64)>,
    /// Per pan scanner with a tracker: how well it followed the person.
    pub tracking: BTreeMap<String, TrackingScore>,
    /// Camera frames written (all cameras).
    pub camera_frames: u64,
}

/// How a pan scanner's tracker did against the truth.
#[derive(Debug, Default)]
pub struct TrackingScore {
    /// Tracker-sensor scans fed to it.
    pub scans: u64,
    /// Scans with an estimate.
    pub found: u64,
    /// Sum of horizontal errors from the followed person's true position, m.
    pub sum_error_m: f64,
    /// Largest error, m.
    pub max_error_m: f32,
}

/// What produces an event: a rotating/planar sensor or a pan scanner, by index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Source {
    Sensor(usize),
    Pan(usize),
}

/// One sweep or scan to cast: (start time, source, index); sorting gives the file's time order.
fn schedule(setup: &Setup) -> Vec<(Nanos, Source, u64)> {
    let mut events: Vec<(Nanos, Source, u64)> = setup
        .sensors
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            (0..s.lidar.sweeps_in(setup.duration))
                .map(move |k| (s.lidar.sweep_start(k), Source::Sensor(i), k))
        })
        .collect();
    for (j, p) in setup.pan_scanners.iter().enumerate() {
        events.extend(
            (0..p.device.scans_in(setup.duration))
                .map(|k| (p.device.scan_start(k), Source::Pan(j), k)),
        );
    }
    events.sort_unstable();
    events
}

/// Runs the scenario into `output`; `stop` (set by Ctrl-C) ends it after the current sweep with a finished
/// file. On an error nothing is left at `output` (the recorder removes its `.partial`).
pub fn run(
    loaded: &LoadedScenario,
    setup: &Setup,
    output: &Path,
    stop: &AtomicBool,
    progress: bool,
) -> anyhow::Result<RunReport> {
    let mut recorder = Recorder::create(output, &RecorderOptions::default())?;
    let mut meta = BTreeMap::new();
    meta.insert(
        "scenario_file".to_string(),
        loaded.file.display().to_string(),
    );
    meta.insert("scenario_toml".to_string(), loaded.effective_toml.clone());
    meta.insert("seed".to_string(), setup.seed.to_string());
    meta.insert(
        "bodyscan_version".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    recorder.write_metadata("bodyscan.scenario", meta)?;

    let events = schedule(setup);
    let camera_frames: u64 = setup
        .cameras
        .iter()
        .map(|c| c.camera.frames_in(setup.duration))
        .sum();
    let bar = if progress {
        indicatif::ProgressBar::new(events.len() as u64 + camera_frames)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(if camera_frames > 0 {
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} sweeps and camera frames {msg}"
        } else {
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} sweeps {msg}"
        })
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );

    let mut casters: Vec<LidarCaster> = setup
        .sensors
        .iter()
        .map(|sensor| {
            // A tracker needs the rays of its sensor, to know the empty room's range along each.
            let tracked_on = setup
                .pan_scanners
                .iter()
                .any(|p| p.tracker_sensor == Some(sensor.index as usize));
            let settings = ScanSettings {
                max_pose_error_nanos: setup.max_pose_error_nanos,
                keep_rays: tracked_on,
                ..ScanSettings::new(setup.seed, sensor.index)
            };
            LidarCaster::new(&sensor.lidar, &sensor.track, &setup.world, settings)
        })
        .collect();
    let mut pans: Vec<PanRun> = setup.pan_scanners.iter().map(PanRun::new(setup)).collect();
    let mut report = RunReport::default();
    let started = Instant::now();
    // IMUs carry their noise state; each run starts them afresh.
    let mut imus: Vec<ImuSetup> = setup.imus.clone();
    let mut cameras = CameraRuns::new(setup, output)?;
    for &(t_sweep, source, k) in &events {
        if stop.load(Ordering::Relaxed) {
            report.interrupted = true;
            break;
        }
        write_imu_samples(&mut recorder, &setup.world, &mut imus, t_sweep, &mut report)?;
        cameras.write_until(&mut recorder, setup, t_sweep, stop, &mut report, &bar)?;
        let si = match source {
            Source::Sensor(si) => si,
            Source::Pan(j) => {
                let scan = pans[j].scan(setup, k);
                write_pan_scan(&mut recorder, setup, &mut pans[j], &scan, &mut report)
                    .with_context(|| format!("writing {}", output.display()))?;
                bar.set_message(format!("t = {:.2} s", seconds_from_nanos(scan.t_end)));
                bar.inc(1);
                continue;
            }
        };
        let sensor = &setup.sensors[si];
        let sweep = casters[si].sweep(k);
        for pan in pans.iter_mut() {
            if pan.setup.tracker_sensor == Some(si) {
                pan.track_on(setup, sensor, &sweep, &mut report);
            }
        }
        let seen = observe_people(&sensor.lidar, &sensor.track, &setup.world, &sweep);
        write_sweep(&mut recorder, setup, sensor, &sweep, &seen, si == 0)
            .with_context(|| format!("writing {}", output.display()))?;
        report.sweeps += 1;
        report.rays += sweep.stats.rays;
        report.returns += sweep.stats.returns;
        report.person_points += sweep
            .points_per_person
            .iter()
            .map(|&n| n as u64)
            .sum::<u64>();
        report.max_pose_error_nanos = report
            .max_pose_error_nanos
            .max(sweep.stats.max_pose_error_nanos);
        bar.set_message(format!("t = {:.2} s", seconds_from_nanos(sweep.t_end)));
        bar.inc(1);
    }
    for pan in &mut pans {
        pan.flush_swing(&mut recorder)?;
    }
    if !report.interrupted {
        write_imu_samples(
            &mut recorder,
            &setup.world,
            &mut imus,
            setup.duration + 1,
            &mut report,
        )?;
        cameras.write_until(
            &mut recorder,
            setup,
            setup.duration + 1,
            stop,
            &mut report,
            &bar,
        )?;
        report.interrupted = stop.load(Ordering::Relaxed) && cameras.unfinished(setup);
    }
    cameras.finish()?;
    bar.finish_and_clear();
    report.wall_s = started.elapsed().as_secs_f64();
    let summary = recorder.finish()?;
    report.bytes = summary.bytes;
    Ok(report)
}

/// A pan scanner through a run: its head's trajectory, its caster and the swing being gathered.
struct PanRun<'s> {
    setup: &'s PanSetup,
    trajectory: PanTrajectory,
    caster: PanScanCaster<'s>,
    /// Returns of the swing so far, and its direction of turn (+1, −1, 0 = not yet known).
    swing: Vec<PanCloudPoint>,
    swing_direction: f32,
    swing_t: Nanos,
    /// With a tracker: the tracker, and its estimates of the hip centre (world frame, floor height) with the
    /// time each became known (the end of the scan it came from).
    tracker: Option<HipTracker>,
    estimates: Vec<(Nanos, Option<Vec3>)>,
    /// The empty room's range along each tracker-sensor ray, kept while the sensor is static.
    background: Option<Vec<f32>>,
}

impl<'s> PanRun<'s> {
    fn new(setup: &'s Setup) -> impl Fn(&'s PanSetup) -> PanRun<'s> {
        move |pan| PanRun {
            setup: pan,
            trajectory: PanTrajectory::new(pan.device.pan_limits(), pan.control, pan.start_rad),
            caster: PanScanCaster::new(&pan.device, &pan.track, &setup.world, pan.settings.clone()),
            swing: Vec::new(),
            swing_direction: 0.0,
            swing_t: 0,
            tracker: pan
                .tracker_sensor
                .map(|_| HipTracker::new(HipTrackerSettings::default())),
            estimates: Vec::new(),
            background: None,
        }
    }

    /// Runs the head up to the end of scan `k` (following the person's true position) and casts it.
    fn scan(&mut self, setup: &Setup, k: u64) -> PanScan {
        let pan = self.setup;
        let last = pan.device.step_time(k, pan.device.steps() - 1);
        let world = &setup.world;
        let (tracking, estimates) = (self.tracker.is_some(), &self.estimates);
        self.trajectory
            .advance_to(last + PAN_STEP_NANOS, pan.target_period, |t| {
                let target_world = if tracking {
                    // The latest estimate known at `t`.
                    let known = estimates.partition_point(|&(at, _)| at <= t);
                    estimates[..known].last()?.1?
                } else {
                    world.people[pan.person?].state_at(t).position
                };
                let device_from_world = pan.track.world_from_sensor(t).inverse();
                let p = device_from_world.transform_point3(target_world);
                Some(PanTarget {
                    bearing_rad: p.y.atan2(p.x),
                    distance_m: p.truncate().length(),
                })
            });
        self.caster.scan(k, &self.trajectory)
    }

    /// Feeds one sweep of the tracker's planar sensor to the tracker, and scores its estimate against the
    /// followed person's true position.
    fn track_on(
        &mut self,
        setup: &Setup,
        sensor: &SensorSetup,
        sweep: &Sweep,
        report: &mut RunReport,
    ) {
        let Some(tracker) = self.tracker.as_mut() else {
            return;
        };
        // The background scan "captured in advance": the same rays against the static world alone.
        let empty_room = CastScene::new(&setup.world.statics, std::iter::empty());
        let cast_background = || -> Vec<f32> {
            sweep
                .rays
                .iter()
                .map(|r| empty_room.cast(r).map_or(f32::INFINITY, |h| h.t))
                .collect()
        };
        if self.background.is_none() || !sensor.track.is_static() {
            self.background = Some(cast_background());
        }
        let background = self.background.as_deref().unwrap_or_default();
        let scan: Vec<ScanReturn> = sweep
            .points
            .iter()
            .zip(background)
            .map(|(p, &background_m)| ScanReturn {
                point: p.position.truncate(),
                range_m: p.range_m,
                background_m,
            })
            .collect();
        let t_mid = sweep.t_start + (sweep.t_end - sweep.t_start) / 2;
        let world_from_sensor = sensor.track.world_from_sensor(t_mid);
        let estimate = tracker.update(&scan).map(|c| {
            let w = world_from_sensor.transform_point3(c.extend(0.0));
            Vec3::new(w.x, w.y, 0.0)
        });
        self.estimates.push((sweep.t_end, estimate));
        let score = report.tracking.entry(self.setup.name.clone()).or_default();
        score.scans += 1;
        if let (Some(e), Some(i)) = (estimate, self.setup.person) {
            let truth = setup.world.people[i].state_at(t_mid).position;
            let error = (e - truth).truncate().length();
            score.found += 1;
            score.sum_error_m += f64::from(error);
            score.max_error_m = score.max_error_m.max(error);
        }
    }

    /// Writes the swing gathered so far, if any.
    fn flush_swing(&mut self, recorder: &mut Recorder) -> anyhow::Result<()> {
        if !self.swing.is_empty() {
            recorder.log_pan_swing(
                &self.setup.name,
                &self.setup.name,
                self.swing_t,
                &self.swing,
            )?;
            self.swing.clear();
        }
        Ok(())
    }
}

/// `world → platform → <sensor>` at `t`, and `extra` below the sensor if given, on `/tf`.
fn log_mount(
    recorder: &mut Recorder,
    track: &SensorTrack,
    sensor: &str,
    t: Nanos,
    extra: Option<FrameTransformRecord>,
) -> anyhow::Result<()> {
    let (_, q_wp, p_wp) = track
        .platform
        .world_from_platform(t)
        .to_scale_rotation_translation();
    let (_, q_ps, p_ps) = track
        .mount
        .platform_from_sensor
        .to_scale_rotation_translation();
    let mut transforms = vec![
        FrameTransformRecord {
            parent: WORLD_FRAME,
            child: PLATFORM_FRAME,
            translation: p_wp,
            rotation: q_wp,
        },
        FrameTransformRecord {
            parent: PLATFORM_FRAME,
            child: sensor,
            translation: p_ps,
            rotation: q_ps,
        },
    ];
    transforms.extend(extra);
    recorder.log_transforms(t, &transforms)?;
    Ok(())
}

fn write_pan_scan(
    recorder: &mut Recorder,
    setup: &Setup,
    pan: &mut PanRun,
    scan: &PanScan,
    report: &mut RunReport,
) -> anyhow::Result<()> {
    let device = &pan.setup.device;
    let name = &pan.setup.name;
    let t = scan.t_start;
    let track = &pan.setup.track;
    let middle_pan = 0.5 * (scan.pan_span_rad.0 + scan.pan_span_rad.1);
    let scanner_frame = format!("{name}_scanner");
    log_mount(
        recorder,
        track,
        name,
        t,
        Some(FrameTransformRecord {
            parent: name,
            child: &scanner_frame,
            translation: Vec3::ZERO,
            rotation: Quat::from_rotation_z(middle_pan) * PanScanner::head_from_scanner(),
        }),
    )?;
    let points: Vec<PanCloudPoint> = scan
        .points
        .iter()
        .map(|p| PanCloudPoint {
            position: p.position,
            intensity: p.intensity,
            pan_rad: p.pan_rad,
            time_s: p.time_s,
            instance: p.instance,
            step: p.step,
            part: p.part,
            mirror: p.mirror,
        })
        .collect();
    recorder.log_pan_points(name, name, t, &points)?;
    // The raw scan line as the scanner reports it: path lengths, folds not undone (in the scanner frame at
    // the scan's middle pan).
    let ranges: Vec<f32> = scan.points.iter().map(|p| p.range_m).collect();
    let intensities: Vec<f32> = scan.points.iter().map(|p| p.intensity).collect();
    recorder.log_laser_scan(
        name,
        &scanner_frame,
        t,
        (
            device.step_angle_rad(0),
            device.step_angle_rad(device.steps() - 1),
        ),
        &ranges,
        &intensities,
    )?;

    // Who the line crossed, and in which posture.
    let t_mid = t + (scan.t_end - t) / 2;
    let device_from_world = track.world_from_sensor(t_mid).inverse();
    let mut people = Vec::new();
    for (i, counts) in scan.points_per_person.iter().enumerate() {
        let total: u32 = counts.iter().sum();
        if total == 0 {
            continue;
        }
        let person = &setup.world.people[i];
        let state = person.state_at(t_mid);
        let local = device_from_world.transform_point3(state.position);
        let posture = state.posture.name().to_string();
        let entry = report
            .pan_points
            .entry((name.clone(), posture.clone()))
            .or_insert_with(|| (vec![0; counts.len()], 0));
        for (sum, &n) in entry.0.iter_mut().zip(counts) {
            *sum += u64::from(n);
        }
        entry.1 += 1;
        people.push(ScanLinePerson {
            id: person.id,
            posture,
            num_points: total,
            points_by_mirror: counts.clone(),
            distance_m: local.truncate().length(),
            bearing_rad: local.y.atan2(local.x),
        });
    }
    recorder.log_scan_labels(
        t,
        &ScanLineLabels {
            sensor: name.clone(),
            scan: scan.index,
            t_start_ns: scan.t_start,
            t_end_ns: scan.t_end,
            pan_start_rad: scan.pan_span_rad.0,
            pan_end_rad: scan.pan_span_rad.1,
            mirrors: device
                .profile()
                .mirrors
                .iter()
                .map(|m| m.name.clone())
                .collect(),
            people,
        },
    )?;

    // A swing ends where the head turns back; a fixed head has no swings.
    if matches!(pan.setup.control, PanControl::Swing { .. }) {
        let turn = scan.pan_span_rad.1 - scan.pan_span_rad.0;
        let direction = if turn.abs() < 1e-6 {
            0.0
        } else {
            turn.signum()
        };
        if direction != 0.0 && pan.swing_direction != 0.0 && direction != pan.swing_direction {
            pan.flush_swing(recorder)?;
        }
        if direction != 0.0 {
            pan.swing_direction = direction;
        }
        pan.swing
            .extend(points.iter().filter(|p| p.position.x.is_finite()));
        pan.swing_t = t;
    }

    report.sweeps += 1;
    report.rays += scan.points.len() as u64;
    report.returns += scan.points.iter().filter(|p| p.range_m.is_finite()).count() as u64;
    report.person_points += scan.points.iter().filter(|p| p.instance != 0).count() as u64;
    Ok(())
}

/// Every IMU sample before `until` (ns), in time order per IMU.
fn write_imu_samples(
    recorder: &mut Recorder,
    world: &World,
    imus: &mut [ImuSetup],
    until: Nanos,
    report: &mut RunReport,
) -> anyhow::Result<()> {
    for imu in imus.iter_mut() {
        while imu.imu.next_time() < until {
            let person = &world.people[imu.imu.person()];
            let s = imu.imu.sample(person);
            recorder.log_imu(&ImuMessage {
                t_ns: s.t_nanos,
                frame_id: imu.name.clone(),
                person_id: imu.person_id,
                segment: imu.imu.joint().name().to_string(),
                orientation_xyzw: s.orientation.to_array(),
                angular_velocity: s.angular_velocity.to_array(),
                linear_acceleration: s.specific_force.to_array(),
                true_angular_velocity: s.true_angular_velocity.to_array(),
                true_linear_acceleration: s.true_specific_force.to_array(),
            })?;
            report.imu_samples += 1;
        }
    }
    Ok(())
}

fn write_sweep(
    recorder: &mut Recorder,
    setup: &Setup,
    sensor: &SensorSetup,
    sweep: &Sweep,
    seen: &[PersonObservation],
    write_scene: bool,
) -> anyhow::Result<()> {
    let t = sweep.t_start;
    log_mount(recorder, &sensor.track, &sensor.name, t, None)?;
    let points: Vec<CloudPoint> = sweep
        .points
        .iter()
        .map(|p| CloudPoint {
            position: p.position,
            intensity: p.intensity,
            ring: p.ring,
            time_s: p.time_s,
            instance: p.instance,
            part: p.part,
        })
        .collect();
    recorder.log_point_cloud(&sensor.name, &sensor.name, t, &points)?;
    if sweep.rings == 1 {
        // A planar scanner: its scan line too, as Foxglove and ROS tools expect one.
        let ranges: Vec<f32> = sweep.points.iter().map(|p| p.range_m).collect();
        let intensities: Vec<f32> = sweep.points.iter().map(|p| p.intensity).collect();
        recorder.log_laser_scan(
            &sensor.name,
            &sensor.name,
            t,
            sweep.angle_span_rad,
            &ranges,
            &intensities,
        )?;
    }
    recorder.log_people(t, &people_labels(&setup.world, sensor, sweep, seen))?;
    if write_scene && setup.scene {
        let bones: Vec<(usize, usize)> = Joint::ALL
            .iter()
            .filter_map(|j| j.parent().map(|p| (p.index(), j.index())))
            .collect();
        let joints: Vec<Vec<(&str, Vec3)>> = seen
            .iter()
            .map(|o| {
                Joint::ALL
                    .iter()
                    .map(|j| (j.name(), o.joints_world[j.index()]))
                    .collect()
            })
            .collect();
        let geometry: Vec<PersonGeometry> = seen
            .iter()
            .zip(&joints)
            .map(|(o, joints)| {
                let stature = setup.world.people[o.person].body.phenotype.stature_m;
                let (size, centre) = body_box(o, stature);
                PersonGeometry {
                    id: o.id,
                    joints,
                    bones: &bones,
                    box_center: centre,
                    box_size: size,
                    yaw_rad: o.state.yaw_rad,
                }
            })
            .collect();
        recorder.log_scene(t, &geometry)?;
    }
    Ok(())
}

/// A box around a person's joints in the body's heading (10 cm of flesh around the joint centres), floor to
/// stature: size and world centre.
fn body_box(o: &PersonObservation, stature_m: f32) -> (Vec3, Vec3) {
    let body_from_world = Quat::from_rotation_z(-o.state.yaw_rad);
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for j in &o.joints_world {
        let local = body_from_world * (*j - o.position_world);
        lo = lo.min(local);
        hi = hi.max(local);
    }
    let margin = 0.1;
    let (lo, hi) = (
        Vec3::new(lo.x - margin, lo.y - margin, 0.0),
        Vec3::new(hi.x + margin, hi.y + margin, stature_m.max(hi.z)),
    );
    let centre_local = (lo + hi) * 0.5;
    (
        hi - lo,
        o.position_world + Quat::from_rotation_z(o.state.yaw_rad) * centre_local,
    )
}

fn people_labels(
    world: &World,
    sensor: &SensorSetup,
    sweep: &Sweep,
    seen: &[PersonObservation],
) -> PeopleLabels {
    let people = seen
        .iter()
        .map(|o| {
            let ph = &world.people[o.person].body.phenotype;
            PersonLabel {
                id: o.id,
                t_ns: o.t_nanos,
                sex: ph.sex.name().to_string(),
                age_years: ph.age_years,
                stature_m: ph.stature_m,
                mass_kg: ph.mass_kg,
                position_world: o.position_world.to_array(),
                position_sensor: o.position_sensor.to_array(),
                distance_m: o.distance_m,
                ground_distance_m: o.ground_distance_m,
                yaw_world_rad: o.state.yaw_rad,
                body_angle_rad: o.body_angle_rad,
                posture: o.state.posture.name().to_string(),
                num_points: o.num_points,
                joints: Joint::ALL
                    .iter()
                    .map(|j| (j.name().to_string(), o.joints_world[j.index()].to_array()))
                    .collect(),
                keypoints_coco17: o.keypoints_coco17.iter().map(|k| k.to_array()).collect(),
                joint_angles_deg: JOINT_ANGLES
                    .iter()
                    .zip(o.joint_angles_deg)
                    .map(|((name, ..), a)| (name.to_string(), a))
                    .collect(),
                foot_contact: [("left", o.foot_contact[0]), ("right", o.foot_contact[1])]
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v))
                    .collect(),
                speed_mps: o.state.speed_mps,
                torso_yaw_world_rad: o.torso_yaw_world_rad,
                head_yaw_world_rad: o.head_yaw_world_rad,
                exercise: o.exercise.map_or("none", |(name, _)| name).to_string(),
                exercise_commanded_deg: o.exercise.map_or(0.0, |(_, angle)| angle),
            }
        })
        .collect();
    PeopleLabels {
        sensor: sensor.name.clone(),
        sweep: sweep.index,
        t_start_ns: sweep.t_start,
        t_end_ns: sweep.t_end,
        people,
    }
}

// Cameras: every frame of every camera in time order, between the LiDAR sweeps.

/// The cameras of a run and where their outputs go.
struct CameraRuns<'a> {
    renderers: Vec<(&'a CameraSetup, CameraRenderer<'a>, u64)>,
    /// `OUT.coco.json`, the run's COCO dataset.
    coco_path: PathBuf,
    coco: CocoDataset,
    /// `OUT_frames/`: image files, when the scenario asks for them.
    frames_dir: Option<PathBuf>,
    /// How the COCO file names the frames folder (relative to the COCO file).
    frames_rel: String,
}

impl<'a> CameraRuns<'a> {
    fn new(setup: &'a Setup, output: &Path) -> anyhow::Result<CameraRuns<'a>> {
        let stem = output
            .file_stem()
            .map_or_else(|| "run".to_string(), |s| s.to_string_lossy().into_owned());
        let folder = output.parent().unwrap_or(Path::new(""));
        let frames_rel = format!("{stem}_frames");
        let frames_dir =
            (setup.camera_files && !setup.cameras.is_empty()).then(|| folder.join(&frames_rel));
        if let Some(dir) = &frames_dir {
            for c in &setup.cameras {
                let d = dir.join(&c.name);
                std::fs::create_dir_all(&d)
                    .with_context(|| format!("cannot create the frames folder {}", d.display()))?;
            }
        }
        Ok(CameraRuns {
            renderers: setup
                .cameras
                .iter()
                .map(|c| (c, CameraRenderer::new(&c.camera, &c.track, &setup.world), 0))
                .collect(),
            coco_path: folder.join(format!("{stem}.coco.json")),
            coco: CocoDataset::default(),
            frames_dir,
            frames_rel,
        })
    }

    /// Whether some camera has frames left in the scenario.
    fn unfinished(&self, setup: &Setup) -> bool {
        self.renderers
            .iter()
            .any(|(c, _, next)| *next < c.camera.frames_in(setup.duration))
    }

    /// Writes every frame that starts before `until` (ns), in time order over the cameras.
    fn write_until(
        &mut self,
        recorder: &mut Recorder,
        setup: &Setup,
        until: Nanos,
        stop: &AtomicBool,
        report: &mut RunReport,
        bar: &indicatif::ProgressBar,
    ) -> anyhow::Result<()> {
        loop {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            let next = self
                .renderers
                .iter()
                .enumerate()
                .filter(|(_, (c, _, k))| *k < c.camera.frames_in(setup.duration))
                .map(|(i, (c, _, k))| (c.camera.frame_start(*k), i))
                .min();
            let Some((t, i)) = next.filter(|&(t, _)| t < until) else {
                return Ok(());
            };
            let (cam, renderer, k) = &mut self.renderers[i];
            let frame = renderer.render(*k);
            let people = renderer.annotate(&frame);
            *k += 1;
            let labels = camera_labels(cam, &frame, &people);
            write_camera_frame(recorder, cam, t, &frame, &labels)
                .with_context(|| format!("writing camera {} frame {}", cam.name, frame.index))?;
            let rgb_name = format!(
                "{}/{}/{:06}_rgb.png",
                self.frames_rel, cam.name, frame.index
            );
            if let Some(dir) = &self.frames_dir {
                write_frame_files(&dir.join(&cam.name), cam, &frame)?;
            }
            self.coco
                .add_frame(&rgb_name, frame.width, frame.height, &labels);
            report.camera_frames += 1;
            bar.inc(1);
        }
    }

    /// Writes the COCO dataset (when the run had cameras).
    fn finish(self) -> anyhow::Result<()> {
        if self.renderers.is_empty() {
            return Ok(());
        }
        self.coco.write(&self.coco_path)?;
        Ok(())
    }
}

/// A frame's labels for export: people in view, pixel coordinates with the image's corner at (0, 0).
fn camera_labels(
    cam: &CameraSetup,
    frame: &CameraFrame,
    people: &[PersonAnnotation],
) -> CameraLabels {
    let xyz = |v: Vec3| v.to_array();
    CameraLabels {
        camera: cam.name.clone(),
        frame: frame.index,
        t_ns: frame.t_nanos,
        camera_height_m: frame.world_from_optical.translation.z,
        people: people
            .iter()
            .filter(|p| p.in_view())
            .map(|p| CameraPersonLabel {
                id: p.id,
                t_ns: p.t_nanos,
                bbox_xywh: p.bbox.map(|b| b.coco_xywh()),
                visible_pixels: p.visible_pixels,
                keypoints: p
                    .keypoints
                    .iter()
                    .map(|k| match k.visibility {
                        Visibility::Outside => [0.0, 0.0, 0.0],
                        v => [
                            (k.pixel.x + 0.5) as f32,
                            (k.pixel.y + 0.5) as f32,
                            v as u8 as f32,
                        ],
                    })
                    .collect(),
                keypoints_world: p.keypoints_world.iter().map(|&k| xyz(k)).collect(),
                ground_distance_m: p.ground_distance_m,
                feet: ["left", "right"]
                    .iter()
                    .zip(&p.feet)
                    .map(|(side, f)| FootLabel {
                        side: side.to_string(),
                        class: if f.on_ground { "on_ground" } else { "in_air" }.to_string(),
                        bbox_xywh: f.bbox.map(|b| b.coco_xywh()),
                        pixels: f.pixels,
                        lift_m: f.lift_m,
                        ground_distance_m: f.ground_distance_m,
                        position_world: xyz(f.position_world),
                    })
                    .collect(),
            })
            .collect(),
    }
}

fn write_camera_frame(
    recorder: &mut Recorder,
    cam: &CameraSetup,
    t: Nanos,
    frame: &CameraFrame,
    labels: &CameraLabels,
) -> anyhow::Result<()> {
    let optical = format!("{}_optical", cam.name);
    log_mount(
        recorder,
        &cam.track,
        &cam.name,
        t,
        Some(FrameTransformRecord {
            parent: &cam.name,
            child: &optical,
            translation: Vec3::ZERO,
            rotation: body_from_optical(),
        }),
    )?;
    let k = cam.camera.intrinsics();
    recorder.log_camera_calibration(
        &cam.name,
        &optical,
        t,
        &CameraCalibrationRecord {
            width: k.width_px,
            height: k.height_px,
            d: k.distortion.to_array(),
            k: k.k_matrix(),
            p: k.p_matrix(),
        },
    )?;
    let size = (frame.width, frame.height);
    // A depth camera publishes what its driver does: 16-bit millimetres, 0 = invalid (ROS `16UC1`); a
    // colour camera's depth is exact ground truth, float metres.
    let depth_mm: Vec<u16> = match cam.camera.profile().depth_kind() {
        DepthKind::Exact => Vec::new(),
        DepthKind::Tof(_) | DepthKind::Stereo(_) => frame
            .depth_m
            .iter()
            .map(|&d| {
                if d.is_finite() {
                    (d * 1000.0).round().clamp(0.0, 65535.0) as u16
                } else {
                    0
                }
            })
            .collect(),
    };
    for stream in &cam.streams {
        let (name, image) = match stream {
            CameraStream::Image => ("image", CameraImage::Rgb8(&frame.rgb)),
            CameraStream::Depth if !depth_mm.is_empty() => {
                ("depth", CameraImage::Mono16(&depth_mm))
            }
            CameraStream::Depth => ("depth", CameraImage::Depth32F(&frame.depth_m)),
            CameraStream::Instance => ("instance", CameraImage::Mono16(&frame.instance)),
            CameraStream::Part => ("part", CameraImage::Mono16(&frame.part)),
            CameraStream::Normals => continue,
        };
        recorder.log_camera_image(&cam.name, name, &optical, t, size, image)?;
    }
    if let Some(normals) = frame.normals.as_ref() {
        // As a viewer shows a normal map: (n + 1) / 2 per axis as 8-bit RGB, black where nothing is.
        let rgb: Vec<u8> = normals
            .iter()
            .map(|&n| {
                if n.is_finite() {
                    ((n + 1.0) * 127.5).round() as u8
                } else {
                    0
                }
            })
            .collect();
        recorder.log_camera_image(
            &cam.name,
            "normals",
            &optical,
            t,
            size,
            CameraImage::Rgb8(&rgb),
        )?;
    }
    recorder.log_image_annotations(t, labels)?;
    recorder.log_camera_labels(t, labels)?;
    Ok(())
}

/// `DIR/<frame>_rgb.png`, `_depth.exr`, `_instance.png`, `_part.png` for the camera's streams.
fn write_frame_files(dir: &Path, cam: &CameraSetup, frame: &CameraFrame) -> anyhow::Result<()> {
    let (w, h) = (frame.width, frame.height);
    let file = |suffix: &str| dir.join(format!("{:06}_{suffix}", frame.index));
    for stream in &cam.streams {
        match stream {
            CameraStream::Image => image::write_png_rgb8(&file("rgb.png"), w, h, &frame.rgb)?,
            CameraStream::Depth => {
                image::write_exr_depth(&file("depth.exr"), w, h, &frame.depth_m)?
            }
            CameraStream::Instance => {
                image::write_png_gray16(&file("instance.png"), w, h, &frame.instance)?
            }
            CameraStream::Part => image::write_png_gray16(&file("part.png"), w, h, &frame.part)?,
            CameraStream::Normals => {
                if let Some(n) = frame.normals.as_ref() {
                    image::write_exr_normals(&file("normals.exr"), w, h, n)?
                }
            }
        }
    }
    Ok(())
}
