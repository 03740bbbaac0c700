//! One sweep of a rotating LiDAR cast against the world, every firing at its own time.
//!
//! Each column is cast with the sensor pose at the column's start and each laser with the head angle at its
//! own firing instant. People are posed per *window*: a sweep is cut into windows of at most
//! `2 · max_pose_error − (last firing offset)` and everyone a window's rays can reach is posed once, at the
//! window's middle, so no firing sees a pose more than `max_pose_error` away from its own time. The sensor
//! pose within one column is taken at the column's start (the firing sequence lasts < 60 µs: at 5 m/s that is
//! < 0.3 mm).
//!
//! Which people a column can reach is decided exactly, not guessed: every posed mesh lies inside its
//! person's reach sphere, a ray can only meet that sphere if its horizontal projection passes within the
//! radius of the sphere's centre, and the column's rays span a known azimuth range. People outside every
//! column of a window are never posed, and a column's rays test only the people it can reach.

use std::collections::BTreeMap;

use glam::{Affine3A, Vec3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use bodyscan_sim::geometry::{wrap_angle, Ray};
use bodyscan_sim::rng::{stream, StreamPurpose};
use bodyscan_sim::time::{seconds_from_nanos, Nanos};
use bodyscan_sim::world::{CastScene, PosedPerson, World};

use crate::mount::SensorTrack;
use crate::rotating::RotatingLidar;

/// Default bound on |pose time − firing time| for people, nanoseconds (5 ms).
pub const DEFAULT_MAX_POSE_ERROR_NANOS: Nanos = 5_000_000;

/// How a sweep is cast.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanSettings {
    /// Scenario seed (noise streams derive from it).
    pub seed: u64,
    /// This sensor's index in the scenario (keys its noise streams).
    pub sensor_index: u64,
    /// Largest allowed |pose time − firing time| for a ray that meets a person, nanoseconds.
    pub max_pose_error_nanos: Nanos,
    /// Pose every person once, at the sweep's start, for the whole sweep (the peer benchmark: what is
    /// cast is then exactly the world at one instant). Breaks the pose-error bound on purpose.
    pub freeze_people: bool,
    /// Keep each ray (world frame) in [`Sweep::rays`].
    pub keep_rays: bool,
}

impl ScanSettings {
    /// Defaults for `seed` and sensor `sensor_index`.
    pub fn new(seed: u64, sensor_index: u64) -> ScanSettings {
        ScanSettings {
            seed,
            sensor_index,
            max_pose_error_nanos: DEFAULT_MAX_POSE_ERROR_NANOS,
            freeze_people: false,
            keep_rays: false,
        }
    }
}

/// One return (or non-return) of the organised cloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPoint {
    /// Measured point in the sensor frame at its firing instant, metres; NaN where nothing returned.
    pub position: Vec3,
    /// Reported range (quantised, with noise if on), metres; NaN where nothing returned.
    pub range_m: f32,
    /// Relative intensity: reflectance · cos(incidence) / r² with r in metres; 0 where nothing returned.
    pub intensity: f32,
    /// Firing instant, seconds after the sweep's start.
    pub time_s: f32,
    /// 0 = background or no return, else the person id.
    pub instance: u32,
    /// Body part id, 0 for the background or no return.
    pub part: u16,
    /// Ring: 0 = lowest elevation.
    pub ring: u16,
}

/// Counters of one sweep.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SweepStats {
    /// Rays cast.
    pub rays: u64,
    /// Rays that returned a point.
    pub returns: u64,
    /// Rays that tested at least one person's BVH bounds.
    pub rays_near_people: u64,
    /// Person poses built (skinned mesh + BVH).
    pub poses_built: u64,
    /// Largest |pose time − firing time| over rays that returned from a person, nanoseconds.
    pub max_pose_error_nanos: Nanos,
}

/// A whole sweep: the organised cloud, ring-major (`points[ring * columns + column]`).
#[derive(Clone, Debug)]
pub struct Sweep {
    /// Sweep index (0 starts at t = 0).
    pub index: u64,
    /// Start of the sweep, ns.
    pub t_start: Nanos,
    /// End of the sweep (start of the next), ns.
    pub t_end: Nanos,
    /// Rows.
    pub rings: usize,
    /// Columns.
    pub columns: usize,
    /// `rings · columns` points, ring-major.
    pub points: Vec<SweepPoint>,
    /// Exact distance along each ray to the first surface within the sensor's maximum range (before
    /// noise, quantisation, dropout and the minimum range), +∞ if none; same order as `points`.
    pub hit_distance_m: Vec<f32>,
    /// Each ray in the world frame, same order as `points`; empty unless [`ScanSettings::keep_rays`].
    pub rays: Vec<Ray>,
    /// Points per person, indexed like `World::people`.
    pub points_per_person: Vec<u32>,
    /// Counters.
    pub stats: SweepStats,
}

/// What one column needs: its time, the sensor pose, and the people its rays can reach.
struct ColumnPlan {
    t_nanos: Nanos,
    world_from_sensor: Affine3A,
    window: usize,
    /// Indices into `World::people`.
    reachable: Vec<usize>,
}

/// Casts sweep `sweep` of `lidar` moving along `track` through `world`.
pub fn scan_sweep(
    lidar: &RotatingLidar,
    track: &SensorTrack,
    world: &World,
    sweep: u64,
    settings: &ScanSettings,
) -> Sweep {
    let t_start = lidar.sweep_start(sweep);
    let t_end = lidar.sweep_start(sweep + 1);
    let columns = lidar.columns();
    let rings = lidar.rings();
    let max_fire = lidar.max_firing_offset_nanos();

    // Windows: a firing at most `max_fire` after its column start stays within the bound of the middle.
    let window_nanos = (2 * settings.max_pose_error_nanos)
        .saturating_sub(2 * max_fire)
        .max(1);
    let window_count = (t_end - t_start).div_ceil(window_nanos).max(1) as usize;
    let pose_time = |w: usize| -> Nanos {
        if settings.freeze_people {
            t_start
        } else {
            let a = t_start + w as u64 * window_nanos;
            let b = (a + window_nanos).min(t_end);
            a + (b - a) / 2
        }
    };

    // Reach spheres per window (centre world frame, radius inflated by the beam origins' offset from the axis).
    let beam_radius = lidar.profile().beam_origin_radius_m;
    let reach: Vec<Vec<(Vec3, f32)>> = (0..window_count)
        .map(|w| {
            let t = pose_time(w);
            world
                .people
                .iter()
                .map(|p| {
                    let state = p.state_at(t);
                    (p.reach_center(&state), p.reach_radius_m() + beam_radius)
                })
                .collect()
        })
        .collect();

    // Azimuth the rays of one column can span around the head angle at its start: the lasers' azimuth
    // offsets, the head's turn during the firing sequence, and a margin for rounding.
    let spin_during_firing =
        (std::f64::consts::TAU * lidar.rate_hz() * seconds_from_nanos(max_fire)) as f32;
    let azimuth_spread = lidar.max_abs_azimuth_offset_rad() + spin_during_firing + 1e-4;

    let plans: Vec<ColumnPlan> = (0..columns)
        .into_par_iter()
        .map(|c| {
            let t = lidar.column_start(sweep, c);
            let window = (((t - t_start) / window_nanos) as usize).min(window_count - 1);
            let world_from_sensor = track.world_from_sensor(t);
            let sensor_from_world = world_from_sensor.inverse();
            let head = lidar.head_angle_rad(t);
            let reachable = reach[window]
                .iter()
                .enumerate()
                .filter(|(_, (center, radius))| {
                    let p = sensor_from_world.transform_point3(*center);
                    let d = p.truncate().length();
                    if d <= *radius {
                        return true;
                    }
                    let half_width = (radius / d).asin() + azimuth_spread;
                    wrap_angle(p.y.atan2(p.x) - head).abs() <= half_width
                })
                .map(|(i, _)| i)
                .collect();
            ColumnPlan {
                t_nanos: t,
                world_from_sensor,
                window,
                reachable,
            }
        })
        .collect();

    // Pose everyone some column can reach, once per pose time, in parallel.
    let mut jobs: BTreeMap<(Nanos, usize), usize> = BTreeMap::new();
    for plan in &plans {
        for &p in &plan.reachable {
            let key = (pose_time(plan.window), p);
            let next = jobs.len();
            jobs.entry(key).or_insert(next);
        }
    }
    let mut job_list: Vec<((Nanos, usize), usize)> = jobs.iter().map(|(&k, &v)| (k, v)).collect();
    job_list.sort_by_key(|&(_, slot)| slot);
    let posed: Vec<PosedPerson> = job_list
        .par_iter()
        .map(|&((t, p), _)| PosedPerson::new(p, &world.people[p], t))
        .collect();

    let profile = lidar.profile();
    let noise = lidar.noise();
    let sigma = profile.range_noise_sigma_m;
    let resolution = profile.range_resolution_m;
    let (min_range, max_range) = (profile.min_range_m, profile.max_range_m);
    let normal = Normal::new(0.0f32, sigma.max(0.0)).ok();

    struct ColumnResult {
        points: Vec<SweepPoint>,
        hit_distance_m: Vec<f32>,
        rays: Vec<Ray>,
        near_people: bool,
        max_pose_error: Nanos,
    }

    let results: Vec<ColumnResult> = plans
        .par_iter()
        .enumerate()
        .map(|(c, plan)| {
            let pose_t = pose_time(plan.window);
            let scene = CastScene::new(
                &world.statics,
                plan.reachable.iter().map(|&p| &posed[jobs[&(pose_t, p)]]),
            );
            let mut rng = noise.then(|| {
                stream(
                    settings.seed,
                    StreamPurpose::RangeNoise,
                    [settings.sensor_index, sweep, c as u64],
                )
            });
            let mut out = ColumnResult {
                points: vec![
                    SweepPoint {
                        position: Vec3::NAN,
                        range_m: f32::NAN,
                        intensity: 0.0,
                        time_s: 0.0,
                        instance: 0,
                        part: 0,
                        ring: 0,
                    };
                    rings
                ],
                hit_distance_m: vec![f32::INFINITY; rings],
                rays: Vec::new(),
                near_people: !plan.reachable.is_empty(),
                max_pose_error: 0,
            };
            for laser in lidar.lasers() {
                let t_fire = plan.t_nanos + laser.firing_offset_nanos;
                let (origin, direction) = lidar.beam(laser, lidar.head_angle_rad(t_fire));
                let ray = Ray::new(
                    plan.world_from_sensor.transform_point3(origin),
                    plan.world_from_sensor.transform_vector3(direction),
                    max_range,
                );
                let ring = laser.ring as usize;
                let point = &mut out.points[ring];
                point.ring = laser.ring;
                point.time_s = seconds_from_nanos(t_fire - t_start) as f32;
                if settings.keep_rays {
                    out.rays.push(ray);
                }
                let Some(hit) = scene.cast(&ray) else {
                    continue;
                };
                out.hit_distance_m[ring] = hit.t;
                let mut range = hit.t;
                if let Some(rng) = rng.as_mut() {
                    // Draw both numbers whatever happens, so one ray's outcome never shifts the next's draws.
                    let lost = rng.random::<f32>() < profile.dropout_probability;
                    let error = normal.map_or(0.0, |n| n.sample(rng));
                    if lost {
                        continue;
                    }
                    range += error;
                }
                if resolution > 0.0 {
                    range = (range / resolution).round() * resolution;
                }
                if !(min_range..=max_range).contains(&range) {
                    continue;
                }
                if hit.instance != 0 {
                    out.max_pose_error = out.max_pose_error.max(t_fire.abs_diff(pose_t));
                }
                *point = SweepPoint {
                    position: origin + direction * range,
                    range_m: range,
                    intensity: hit.reflectance * hit.cos_incidence / (hit.t * hit.t),
                    time_s: point.time_s,
                    instance: hit.instance,
                    part: hit.part,
                    ring: laser.ring,
                };
            }
            if settings.keep_rays {
                // Rays were pushed in firing order; the cloud is by ring.
                let mut by_ring = out.rays.clone();
                for (laser, ray) in lidar.lasers().iter().zip(&out.rays) {
                    by_ring[laser.ring as usize] = *ray;
                }
                out.rays = by_ring;
            }
            out
        })
        .collect();

    // Ring-major assembly and counters (sequential: the order is fixed, whatever the thread count).
    let mut points = vec![results[0].points[0]; rings * columns];
    let mut hit_distance_m = vec![f32::INFINITY; rings * columns];
    let mut rays = Vec::with_capacity(if settings.keep_rays {
        rings * columns
    } else {
        0
    });
    if settings.keep_rays {
        rays.resize(rings * columns, Ray::new(Vec3::ZERO, Vec3::X, 0.0));
    }
    let mut stats = SweepStats {
        rays: (rings * columns) as u64,
        poses_built: posed.len() as u64,
        ..SweepStats::default()
    };
    let mut points_per_person = vec![0u32; world.people.len()];
    // Person ids are small integers: a table beats a map in this per-point loop.
    let max_id = world.people.iter().map(|p| p.id).max().unwrap_or(0) as usize;
    let mut index_of_id = vec![usize::MAX; max_id + 1];
    for (i, p) in world.people.iter().enumerate() {
        index_of_id[p.id as usize] = i;
    }
    for (c, column) in results.iter().enumerate() {
        if column.near_people {
            stats.rays_near_people += rings as u64;
        }
        stats.max_pose_error_nanos = stats.max_pose_error_nanos.max(column.max_pose_error);
        for r in 0..rings {
            let p = column.points[r];
            points[r * columns + c] = p;
            hit_distance_m[r * columns + c] = column.hit_distance_m[r];
            if settings.keep_rays {
                rays[r * columns + c] = column.rays[r];
            }
            if p.range_m.is_finite() {
                stats.returns += 1;
            }
            if let Some(&i) = index_of_id
                .get(p.instance as usize)
                .filter(|_| p.instance != 0)
            {
                points_per_person[i] += 1;
            }
        }
    }
    Sweep {
        index: sweep,
        t_start,
        t_end,
        rings,
        columns,
        points,
        hit_distance_m,
        rays,
        points_per_person,
        stats,
    }
}
