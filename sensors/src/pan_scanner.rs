//! A planar scanner standing vertically on a pan mount, with mirrors folding part of its scan: seed 002's
//! device. One *scan* is one revolution of the scanner's internal mirror (25 ms for the UTM-30LX); every
//! step is cast with the pan angle and the sensor pose at its own instant, so a slow swing over a walking
//! person distorts the contour as the paper describes.
//!
//! Frames (REP-103, metres):
//! - the *device frame* is the mount's (`world_from_device` from the [`SensorTrack`]); its +z is the pan
//!   axis and it does not turn. Points are reported here.
//! - the *head frame* is the device frame turned by the pan angle about +z. Mirrors and device parts are
//!   fixed in it (see [`crate::mirror`]).
//! - the *scanner frame* is the head frame rolled +90° about x: the scanner's own x–y scan plane is the
//!   head's x–z plane, its +y the head's +z (up).

use glam::{Affine3A, Quat, Vec2, Vec3};
use rayon::prelude::*;
use serde::Deserialize;

use bodyscan_sim::geometry::{Aabb, Ray};
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{CastScene, PosedPerson, World};

use crate::mirror::{trace_beam, BeamExit, DevicePart, Mirror};
use crate::mount::SensorTrack;
use crate::pan::{PanLimits, PanTrajectory};
use crate::pose_windows::{PoseRequest, PoseWindows, WindowCut};
use crate::profile::{parse_toml, BuiltInProfile, ProfileError, RotatingLidarProfile};
use crate::range::RangeMeasurement;
use crate::rotating::{LidarSettings, RotatingLidar};

/// One mirror of a device profile, in the head frame's x–z plane; millimetres and degrees as drawn.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MirrorSpec {
    /// Name, e.g. `upper`.
    pub name: String,
    /// Centre `(x, z)`, mm.
    pub centre_mm: [f32; 2],
    /// Elevation of the reflecting side's normal above +x, degrees.
    pub normal_deg: f32,
    /// Length in the scan plane, mm.
    pub length_mm: f32,
    /// Width across the scan plane, mm.
    pub width_mm: f32,
    /// Fraction of the power reflected, (0, 1].
    pub reflectance: f32,
}

/// One solid box of a device profile, head frame, mm.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// Name, e.g. `scanner_housing`.
    pub name: String,
    /// Smallest corner, mm.
    pub min_mm: [f32; 3],
    /// Largest corner, mm.
    pub max_mm: [f32; 3],
    /// Whether beams straight from the scanner can meet it.
    pub blocks_direct: bool,
}

/// A pan-mounted vertical scanner with mirrors, as built: read from `assets/sensors/*.toml`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanScannerProfile {
    /// Key used in scenarios.
    pub name: String,
    /// What it is.
    pub model: String,
    /// Built-in planar scanner profile, e.g. `hokuyo_utm30lx`.
    pub scanner: String,
    /// Fastest pan turn, degrees per second.
    pub pan_max_rate_deg_s: f32,
    /// Largest pan acceleration, degrees per second².
    pub pan_max_accel_deg_s2: f32,
    /// Mirrors; a point's `mirror` is its 1-based index here.
    #[serde(default)]
    pub mirrors: Vec<MirrorSpec>,
    /// Solid parts.
    #[serde(default)]
    pub parts: Vec<PartSpec>,
}

const BUILT_IN: [(&str, &str); 2] = [
    (
        "seed002_pan_mirrors",
        include_str!("../../assets/sensors/seed002_pan_mirrors.toml"),
    ),
    (
        "seed002_pan_mirrors_wide",
        include_str!("../../assets/sensors/seed002_pan_mirrors_wide.toml"),
    ),
];

impl BuiltInProfile for PanScannerProfile {
    const BUILT_IN: &'static [(&'static str, &'static str)] = &BUILT_IN;

    /// Parses and validates a device profile; `origin` names it in errors.
    fn from_toml(text: &str, origin: &str) -> Result<PanScannerProfile, ProfileError> {
        let p: PanScannerProfile = parse_toml(text, origin)?;
        let invalid = |message: String| ProfileError::Invalid {
            origin: origin.to_string(),
            message,
        };
        if !(p.pan_max_rate_deg_s > 0.0 && p.pan_max_accel_deg_s2 > 0.0) {
            return Err(invalid(
                "pan_max_rate_deg_s and pan_max_accel_deg_s2 must be > 0".into(),
            ));
        }
        if p.mirrors.len() > 254 {
            return Err(invalid("at most 254 mirrors".into()));
        }
        for m in &p.mirrors {
            let sized = m.length_mm > 0.0 && m.width_mm > 0.0;
            if !(sized && m.reflectance > 0.0 && m.reflectance <= 1.0) {
                return Err(invalid(format!(
                    "mirror `{}`: length_mm and width_mm must be > 0 and reflectance in (0, 1]",
                    m.name
                )));
            }
        }
        for part in &p.parts {
            if (0..3).any(|i| part.min_mm[i] >= part.max_mm[i]) {
                return Err(invalid(format!(
                    "part `{}`: min_mm must be below max_mm on every axis",
                    part.name
                )));
            }
        }
        Ok(p)
    }
}

/// Run settings of one pan scanner.
#[derive(Clone, Debug, PartialEq)]
pub struct PanScannerSettings {
    /// Range noise and dropout on.
    pub noise: bool,
    /// Mirrors fitted; off, their beams go on as if the mirrors were not there.
    pub mirrors: bool,
    /// Scenario seed.
    pub seed: u64,
    /// Keys the noise stream apart from other sensors'.
    pub sensor_index: u64,
    /// Largest allowed gap between a step's time and the pose of the people it sees, ns.
    pub max_pose_error_nanos: SimDuration,
}

/// The device: scanner, mirrors, parts and pan drive.
#[derive(Clone, Debug)]
pub struct PanScanner {
    profile: PanScannerProfile,
    scanner: RotatingLidar,
    mirrors: Vec<Mirror>,
    parts: Vec<DevicePart>,
    /// Columns of the scanner's revolution that it reports (its steps, in order).
    steps: Vec<usize>,
}

impl PanScanner {
    /// Builds the device from its profile; `settings.mirrors = false` leaves the mirrors out.
    pub fn new(
        profile: PanScannerProfile,
        settings: &PanScannerSettings,
    ) -> Result<PanScanner, ProfileError> {
        let scanner_profile = RotatingLidarProfile::built_in(&profile.scanner)?;
        if scanner_profile.elevation_deg.len() != 1 {
            return Err(ProfileError::Invalid {
                origin: profile.name.clone(),
                message: format!(
                    "scanner `{}` has {} lasers; a pan scanner needs a planar (one-beam) scanner such as hokuyo_utm30lx",
                    profile.scanner,
                    scanner_profile.elevation_deg.len()
                ),
            });
        }
        let rate_hz = scanner_profile.rates_hz[0];
        let scanner = RotatingLidar::new(
            scanner_profile,
            &LidarSettings {
                rate_hz,
                columns: None,
                noise: settings.noise,
            },
        )?;
        let mirrors = if settings.mirrors {
            profile
                .mirrors
                .iter()
                .map(|m| {
                    Mirror::in_xz_plane(
                        Vec2::from(m.centre_mm) * 1e-3,
                        m.normal_deg.to_radians(),
                        m.length_mm * 1e-3,
                        m.width_mm * 1e-3,
                        m.reflectance,
                    )
                })
                .collect()
        } else {
            Vec::new()
        };
        let parts = profile
            .parts
            .iter()
            .map(|p| DevicePart {
                bounds: Aabb {
                    min: Vec3::from(p.min_mm) * 1e-3,
                    max: Vec3::from(p.max_mm) * 1e-3,
                },
                blocks_direct: p.blocks_direct,
            })
            .collect();
        let steps = scanner.columns_in_view();
        Ok(PanScanner {
            profile,
            scanner,
            mirrors,
            parts,
            steps,
        })
    }

    /// The device profile.
    pub fn profile(&self) -> &PanScannerProfile {
        &self.profile
    }

    /// The planar scanner (timing, beams, range limits).
    pub fn scanner(&self) -> &RotatingLidar {
        &self.scanner
    }

    /// The mirrors fitted, head frame (empty with mirrors off).
    pub fn mirrors(&self) -> &[Mirror] {
        &self.mirrors
    }

    /// The pan drive's limits.
    pub fn pan_limits(&self) -> PanLimits {
        PanLimits {
            max_rate_rad_s: self.profile.pan_max_rate_deg_s.to_radians(),
            max_accel_rad_s2: self.profile.pan_max_accel_deg_s2.to_radians(),
        }
    }

    /// Steps per scan.
    pub fn steps(&self) -> usize {
        self.steps.len()
    }

    /// Start of scan `k`, ns.
    pub fn scan_start(&self, k: u64) -> SimTime {
        self.scanner.sweep_start(k)
    }

    /// Scans that start within `duration`.
    pub fn scans_in(&self, duration: SimDuration) -> u64 {
        self.scanner.sweeps_in(duration)
    }

    /// Firing time of `step` of scan `k`, ns.
    pub fn step_time(&self, k: u64, step: usize) -> SimTime {
        self.scanner.column_start(k, self.steps[step])
    }

    /// The scanner's angle of `step` in its own plane, radians (URG convention: 0 = ahead, positive towards
    /// the scanner's +y, which is up here).
    pub fn step_angle_rad(&self, step: usize) -> f32 {
        self.scanner
            .head_angle_in_sweep(self.scanner.column_offset(self.steps[step]))
    }

    /// Direction of `step` in the head frame.
    pub fn step_direction(&self, step: usize) -> Vec3 {
        let (s, c) = self.step_angle_rad(step).sin_cos();
        // Scanner frame rolled +90° about x: its (cos, sin, 0) is the head's (cos, 0, sin).
        Vec3::new(c, 0.0, s)
    }

    /// `device_from_head` at pan angle `pan_rad`.
    pub fn device_from_head(pan_rad: f32) -> Affine3A {
        Affine3A::from_quat(Quat::from_rotation_z(pan_rad))
    }

    /// `head_from_scanner`: the fixed roll that stands the scanner up.
    pub fn head_from_scanner() -> Quat {
        Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)
    }
}

/// One step's measurement, device frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanPoint {
    /// Position in the device frame, metres (NaN for no return).
    pub position: Vec3,
    /// Measured range: the whole path, folds included, metres (NaN for no return).
    pub range_m: f32,
    /// Return strength (unitless): reflectance · cos(incidence) / path² · the mirrors' losses.
    pub intensity: f32,
    /// Step index within the scan (0 = the scanner's −135°).
    pub step: u16,
    /// Which mirror folded the beam: 1-based profile index, 0 = direct.
    pub mirror: u8,
    /// Pan angle at the step's instant, radians.
    pub pan_rad: f32,
    /// Time since the scan's start, seconds.
    pub time_s: f32,
    /// 0 = background or the device itself, else the person id.
    pub instance: u32,
    /// Body part, 0 = none.
    pub part: u16,
}

/// One vertical scan.
#[derive(Clone, Debug)]
pub struct PanScan {
    /// Scan index.
    pub index: u64,
    /// Scan start and end, ns.
    pub t_start: SimTime,
    /// End of the scan period, ns.
    pub t_end: SimTime,
    /// One point per step, in step order.
    pub points: Vec<PanPoint>,
    /// Pan at the first and last step, radians.
    pub pan_span_rad: (f32, f32),
    /// Per person (world order), points on them by mirror (index 0 = direct).
    pub points_per_person: Vec<Vec<u32>>,
}

/// Casts scans of one [`PanScanner`] against a world, keeping people's poses while they hold still.
pub struct PanScanCaster<'w> {
    device: &'w PanScanner,
    track: &'w SensorTrack,
    world: &'w World,
    settings: PanScannerSettings,
    range: RangeMeasurement,
    poses: PoseWindows,
}

impl<'w> PanScanCaster<'w> {
    /// A caster for `device` on `track` in `world`; it keeps poses between scans (see
    /// [`PanScanCaster::set_keep_work`]).
    pub fn new(
        device: &'w PanScanner,
        track: &'w SensorTrack,
        world: &'w World,
        settings: PanScannerSettings,
    ) -> PanScanCaster<'w> {
        PanScanCaster {
            device,
            track,
            world,
            settings,
            range: RangeMeasurement::new(device.scanner().profile(), device.scanner().noise()),
            poses: PoseWindows::new(world.people.len(), true),
        }
    }

    /// Keep what stays true between scans (a person whose state has not changed keeps their posed mesh);
    /// off poses everyone anew. The scans are the same either way.
    pub fn set_keep_work(&mut self, keep_work: bool) {
        self.poses.set_keep_work(keep_work);
    }

    /// Scan `k` with the head following `pan` (which must be known up to the scan's last step).
    pub fn scan(&mut self, k: u64, pan: &PanTrajectory) -> PanScan {
        let (device, world, settings) = (self.device, self.world, &self.settings);
        let t_start = device.scan_start(k);
        let t_end = device.scan_start(k + 1);
        let steps = device.steps();
        let first = device.step_time(k, 0);
        let last = device.step_time(k, steps - 1);

        // A step fires at its own instant (no firing sequence), so windows span the whole 2 · bound.
        let windows = WindowCut::new(
            first,
            last + SimDuration::from_nanos(1),
            settings.max_pose_error_nanos,
            SimDuration::ZERO,
            false,
        );
        let states = windows.states(world);
        let max_turn =
            device.pan_limits().max_rate_rad_s * windows.length_nanos().as_secs_f64() as f32;
        let mut requests = Vec::new();
        let mut window_of_request = Vec::new();
        for (w, window_states) in states.iter().enumerate() {
            let t = windows.pose_time(w);
            let world_from_head =
                self.track.world_from_sensor(t) * PanScanner::device_from_head(pan.angle_at(t));
            let origin = Vec3::from(world_from_head.translation);
            let plane_normal = world_from_head.transform_vector3(Vec3::Y);
            for (i, (person, state)) in world.people.iter().zip(window_states).enumerate() {
                // Every beam stays in the head's x–z plane; a person whose reach sphere is farther from
                // that plane (allowing for the head's turn within the window) cannot be hit.
                let offset = person.reach_center(state) - origin;
                let margin = offset.length() * max_turn + 1e-3;
                if offset.dot(plane_normal).abs() > person.reach_radius_m() + margin {
                    continue;
                }
                requests.push(PoseRequest {
                    person: i,
                    t_nanos: t,
                    state,
                });
                window_of_request.push(w);
            }
        }
        let (posed, _) = self.poses.pose(world, &requests);
        let mut people_of_window: Vec<Vec<&PosedPerson>> = vec![Vec::new(); windows.count()];
        for (pose, &w) in posed.iter().zip(&window_of_request) {
            people_of_window[w].push(pose);
        }
        let scenes: Vec<CastScene> = people_of_window
            .into_iter()
            .map(|people| CastScene::new(&world.statics, people))
            .collect();
        let range = &self.range;
        let points: Vec<PanPoint> = (0..steps)
            .into_par_iter()
            .map(|step| {
                let t = device.step_time(k, step);
                let pan_rad = pan.angle_at(t);
                let device_from_head = PanScanner::device_from_head(pan_rad);
                let world_from_head = self.track.world_from_sensor(t) * device_from_head;
                let window = windows.window_of(t);
                let mut point = PanPoint {
                    position: Vec3::NAN,
                    range_m: f32::NAN,
                    intensity: 0.0,
                    step: step as u16,
                    mirror: 0,
                    pan_rad,
                    time_s: (t - t_start).as_secs_f64() as f32,
                    instance: 0,
                    part: 0,
                };
                // One stream per step, drawn before the beam is traced: the mirrors on or off change
                // nothing but the folded beams.
                let draw = range
                    .stream(settings.seed, settings.sensor_index, k, step as u64)
                    .map(|mut rng| range.draw(&mut rng));
                let exit = trace_beam(
                    Vec3::ZERO,
                    device.step_direction(step),
                    range.max_range_m(),
                    &device.mirrors,
                    &device.parts,
                );
                // (last segment in the head frame, path before it, true path, reflectance, cos(incidence),
                // power left after the mirrors)
                let (segment, before, path, reflectance, cos_incidence, gain) = match exit {
                    BeamExit::Out {
                        ray,
                        travelled_m,
                        mirror,
                        gain,
                    } => {
                        point.mirror = mirror;
                        let world_ray = Ray::new(
                            world_from_head.transform_point3(ray.origin),
                            world_from_head.transform_vector3(ray.direction),
                            ray.t_max,
                        );
                        let Some(hit) = scenes[window].cast(&world_ray) else {
                            return point;
                        };
                        point.instance = hit.instance;
                        point.part = hit.part;
                        let path = travelled_m + hit.t;
                        (
                            ray,
                            travelled_m,
                            path,
                            hit.reflectance,
                            hit.cos_incidence,
                            gain,
                        )
                    }
                    BeamExit::Device {
                        range_m,
                        mirror,
                        point: end,
                        direction,
                    } => {
                        // The device's own surfaces return like any other (reflectance 0.5, head-on
                        // assumed).
                        point.mirror = mirror;
                        (
                            Ray::new(end, direction, 0.0),
                            range_m,
                            range_m,
                            0.5,
                            1.0,
                            1.0,
                        )
                    }
                };
                let Some(range_m) = range.report(path, draw) else {
                    point.instance = 0;
                    point.part = 0;
                    return point;
                };
                point.range_m = range_m;
                point.intensity =
                    RangeMeasurement::intensity(reflectance, cos_incidence, gain, path);
                point.position =
                    device_from_head.transform_point3(segment.at((range_m - before).max(0.0)));
                point
            })
            .collect();
        drop(scenes);
        for pose in posed {
            self.poses.recycle(pose);
        }

        let mut points_per_person = vec![vec![0u32; device.mirrors.len() + 1]; world.people.len()];
        for p in points.iter().filter(|p| p.instance != 0) {
            if let Some(i) = world.index_of_instance(p.instance) {
                points_per_person[i][p.mirror as usize] += 1;
            }
        }
        PanScan {
            index: k,
            t_start,
            t_end,
            pan_span_rad: (pan.angle_at(first), pan.angle_at(last)),
            points,
            points_per_person,
        }
    }
}
