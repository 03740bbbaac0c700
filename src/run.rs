//! `bodyscan run`: every sweep of every sensor, in time order, cast and written to one MCAP file.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context as _;
use glam::{Quat, Vec3};

use bodyscan_export::{
    CloudPoint, FrameTransformRecord, ImuMessage, PeopleLabels, PersonGeometry, PersonLabel,
    Recorder, RecorderOptions, WORLD_FRAME,
};
use bodyscan_sensors::{observe_people, LidarCaster, PersonObservation, ScanSettings, Sweep};
use bodyscan_sim::human::{Joint, JOINT_ANGLES};
use bodyscan_sim::time::{seconds_from_nanos, Nanos};
use bodyscan_sim::world::World;

use crate::scenario::LoadedScenario;
use crate::setup::{ImuSetup, SensorSetup, Setup};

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
}

/// One sweep to cast: (start time, sensor index, sweep index); sorting gives the file's time order.
fn schedule(setup: &Setup) -> Vec<(Nanos, usize, u64)> {
    let mut events: Vec<(Nanos, usize, u64)> = setup
        .sensors
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            (0..s.lidar.sweeps_in(setup.duration)).map(move |k| (s.lidar.sweep_start(k), i, k))
        })
        .collect();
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
    let bar = if progress {
        indicatif::ProgressBar::new(events.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} sweeps {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );

    let mut casters: Vec<LidarCaster> = setup
        .sensors
        .iter()
        .map(|sensor| {
            let settings = ScanSettings {
                max_pose_error_nanos: setup.max_pose_error_nanos,
                ..ScanSettings::new(setup.seed, sensor.index)
            };
            LidarCaster::new(&sensor.lidar, &sensor.track, &setup.world, settings)
        })
        .collect();
    let mut report = RunReport::default();
    let started = Instant::now();
    // IMUs carry their noise state; each run starts them afresh.
    let mut imus: Vec<ImuSetup> = setup.imus.clone();
    for &(t_sweep, si, k) in &events {
        if stop.load(Ordering::Relaxed) {
            report.interrupted = true;
            break;
        }
        write_imu_samples(&mut recorder, &setup.world, &mut imus, t_sweep, &mut report)?;
        let sensor = &setup.sensors[si];
        let sweep = casters[si].sweep(k);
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
    if !report.interrupted {
        write_imu_samples(
            &mut recorder,
            &setup.world,
            &mut imus,
            setup.duration + 1,
            &mut report,
        )?;
    }
    bar.finish_and_clear();
    report.wall_s = started.elapsed().as_secs_f64();
    let summary = recorder.finish()?;
    report.bytes = summary.bytes;
    Ok(report)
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
    let world_from_platform = sensor.track.platform.world_from_platform(t);
    let (_, q_wp, p_wp) = world_from_platform.to_scale_rotation_translation();
    let (_, q_ps, p_ps) = sensor
        .track
        .mount
        .platform_from_sensor
        .to_scale_rotation_translation();
    recorder.log_transforms(
        t,
        &[
            FrameTransformRecord {
                parent: WORLD_FRAME,
                child: PLATFORM_FRAME,
                translation: p_wp,
                rotation: q_wp,
            },
            FrameTransformRecord {
                parent: PLATFORM_FRAME,
                child: &sensor.name,
                translation: p_ps,
                rotation: q_ps,
            },
        ],
    )?;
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
