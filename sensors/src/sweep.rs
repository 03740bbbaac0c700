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
//!
//! A [`LidarCaster`] keeps what stays true between sweeps, so the work is exactly what full casting gives:
//! a person whose state has not changed (standing still) keeps their posed mesh, and a static sensor, whose
//! rays repeat bit for bit every sweep, keeps each ray's hit on the static world.

use std::collections::BTreeMap;
use std::sync::Arc;

use glam::{Affine3A, Vec3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use bodyscan_sim::geometry::{wrap_angle, Ray};
use bodyscan_sim::rng::{stream, StreamPurpose};
use bodyscan_sim::time::{seconds_from_nanos, Nanos};
use bodyscan_sim::world::{CastScene, Hit, Motion, PosedPerson, World};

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
    /// Keep what stays true between sweeps (unchanged poses; a static sensor's rays and what they meet of
    /// the static world and of people standing still). Off casts everything anew; the result is the same.
    pub keep_work: bool,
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
            keep_work: true,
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

/// Wall time of each phase of one sweep, seconds (for benchmarks; never part of any output).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SweepTimings {
    /// Deciding which columns can reach whom.
    pub plan_s: f64,
    /// Posing people and refitting their BVHs.
    pub pose_s: f64,
    /// Casting the rays (and, on a static sensor's first sweep, recording its rays and background hits).
    pub cast_s: f64,
    /// Assembling the organised cloud and its counts.
    pub assemble_s: f64,
}

/// A whole sweep: the organised cloud, ring-major (`points[ring * columns + column]`), over the columns in
/// the sensor's field of view (every column of a spinning LiDAR; a planar scanner's reported steps).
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
    /// Columns (in the field of view).
    pub columns: usize,
    /// Head angle of the first and of the last column at its start, sensor frame, radians.
    pub angle_span_rad: (f32, f32),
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
    /// Phase times.
    pub timings: SweepTimings,
}

/// Where a person's reach circle lies from the sensor: azimuth and angular half-width (sensor frame), or
/// `near` when the sensor is inside it (every azimuth can reach).
#[derive(Clone, Copy)]
struct Wedge {
    azimuth: f32,
    half_width: f32,
    near: bool,
}

impl Wedge {
    fn new(sensor_from_world: &Affine3A, centre: Vec3, radius: f32, spread: f32) -> Wedge {
        let p = sensor_from_world.transform_point3(centre);
        let d = p.truncate().length();
        Wedge {
            azimuth: p.y.atan2(p.x),
            half_width: if d > radius {
                (radius / d).asin() + spread
            } else {
                0.0
            },
            near: d <= radius,
        }
    }

    #[inline]
    fn contains(&self, head: f32) -> bool {
        self.near || wrap_angle(self.azimuth - head).abs() <= self.half_width
    }
}

/// What one column needs: its time, the sensor pose, and the people its rays can reach.
struct ColumnPlan {
    /// Column index within the revolution.
    column: usize,
    t_nanos: Nanos,
    world_from_sensor: Affine3A,
    sensor_from_world: Affine3A,
    window: usize,
    /// Indices into `World::people`.
    reachable: Vec<usize>,
}

/// One ray's outcome, in firing order within its column.
#[derive(Clone, Copy)]
struct RayOutcome {
    point: SweepPoint,
    hit_distance_m: f32,
}

/// What a static sensor's rays meet of the static world; the same every sweep.
struct StaticRays {
    /// Every ray, world frame, column-major in firing order.
    rays: Vec<Ray>,
    /// Each ray's hit on the static world.
    background: Vec<Option<Hit>>,
    /// Each ray's outcome from the static world alone, when there is no noise (it is then the same every
    /// sweep).
    outcomes: Option<Vec<RayOutcome>>,
}

/// Counters one column contributes.
#[derive(Clone, Copy, Default)]
struct ColumnCounts {
    near_people: u64,
    max_pose_error: Nanos,
}

/// Casts the sweeps of one rotating LiDAR, keeping what stays true from one sweep to the next.
pub struct LidarCaster<'w> {
    lidar: &'w RotatingLidar,
    track: &'w SensorTrack,
    world: &'w World,
    settings: ScanSettings,
    /// A static sensor's rays and their hits on the static world, from its first sweep on.
    static_rays: Option<StaticRays>,
    /// The latest pose of each person; reused while their state stays the same.
    poses: Vec<Option<Arc<PosedPerson>>>,
    /// Poses no longer needed, whose buffers the next new poses reuse.
    spare_poses: Vec<PosedPerson>,
    /// Per-ray results of the sweep being cast (kept to save reallocating megabytes every sweep).
    outcomes: Vec<RayOutcome>,
}

impl<'w> LidarCaster<'w> {
    /// A caster for `lidar` moving along `track` through `world`.
    pub fn new(
        lidar: &'w RotatingLidar,
        track: &'w SensorTrack,
        world: &'w World,
        settings: ScanSettings,
    ) -> LidarCaster<'w> {
        LidarCaster {
            lidar,
            track,
            world,
            settings,
            static_rays: None,
            poses: vec![None; world.people.len()],
            spare_poses: Vec::new(),
            outcomes: Vec::new(),
        }
    }

    /// Casts sweep `sweep`.
    pub fn sweep(&mut self, sweep: u64) -> Sweep {
        let clock = std::time::Instant::now();
        let mut lap = {
            let mut last = 0.0;
            move || {
                let now = clock.elapsed().as_secs_f64();
                let dt = now - last;
                last = now;
                dt
            }
        };
        let (lidar, track, world) = (self.lidar, self.track, self.world);
        let settings = &self.settings;
        let t_start = lidar.sweep_start(sweep);
        let t_end = lidar.sweep_start(sweep + 1);
        // Only the columns the sensor reports (all, or a planar scanner's field of view) are cast.
        let view = lidar.columns_in_view();
        let columns = view.len();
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
        let states: Vec<Vec<bodyscan_sim::world::PersonState>> = (0..window_count)
            .map(|w| {
                world
                    .people
                    .iter()
                    .map(|p| p.state_at(pose_time(w)))
                    .collect()
            })
            .collect();

        // Reach spheres per window (radius inflated by the beam origins' offset from the spin axis), and the
        // azimuth the rays of one column span around the head angle at its start: the lasers' azimuth offsets,
        // the head's turn during the firing sequence, and a margin for rounding.
        let beam_radius = lidar.profile().beam_origin_radius_m;
        let reach: Vec<Vec<(Vec3, f32)>> = states
            .iter()
            .map(|window| {
                world
                    .people
                    .iter()
                    .zip(window)
                    .map(|(p, state)| (p.reach_center(state), p.reach_radius_m() + beam_radius))
                    .collect()
            })
            .collect();
        let spin_during_firing =
            (std::f64::consts::TAU * lidar.rate_hz() * seconds_from_nanos(max_fire)) as f32;
        let spread = lidar.max_abs_azimuth_offset_rad() + spin_during_firing + 1e-4;
        // A static sensor sees each reach sphere under one wedge per window.
        let static_pose = track.is_static().then(|| {
            let pose = track.world_from_sensor(t_start);
            (pose, pose.inverse())
        });
        let static_wedges: Option<Vec<Vec<Wedge>>> = static_pose.map(|(_, sensor_from_world)| {
            reach
                .iter()
                .map(|w| {
                    w.iter()
                        .map(|&(c, r)| Wedge::new(&sensor_from_world, c, r, spread))
                        .collect()
                })
                .collect()
        });

        // What a static sensor sees of the static world and of people standing still is cast once.
        let keep_static = settings.keep_work && track.is_static();
        // A static sensor casts people who stand still once, with the static world (they are part of its
        // background from then on); everyone else is cast per window.
        let standing: Vec<bool> = world
            .people
            .iter()
            .map(|p| keep_static && matches!(p.motion, Motion::Standing { .. }))
            .collect();
        let plans: Vec<ColumnPlan> = view
            .par_iter()
            .map(|&c| {
                let t = lidar.column_start(sweep, c);
                let window = (((t - t_start) / window_nanos) as usize).min(window_count - 1);
                let head = lidar.head_angle_in_sweep(t - t_start);
                let (world_from_sensor, sensor_from_world, reachable) =
                    match (&static_wedges, static_pose) {
                        (Some(wedges), Some((pose, inverse))) => (
                            pose,
                            inverse,
                            (0..world.people.len())
                                .filter(|&i| !standing[i] && wedges[window][i].contains(head))
                                .collect(),
                        ),
                        _ => {
                            let world_from_sensor = track.world_from_sensor(t);
                            let sensor_from_world = world_from_sensor.inverse();
                            let reachable = reach[window]
                                .iter()
                                .enumerate()
                                .filter(|(_, &(centre, radius))| {
                                    Wedge::new(&sensor_from_world, centre, radius, spread)
                                        .contains(head)
                                })
                                .map(|(i, _)| i)
                                .collect();
                            (world_from_sensor, sensor_from_world, reachable)
                        }
                    };
                ColumnPlan {
                    column: c,
                    t_nanos: t,
                    world_from_sensor,
                    sensor_from_world,
                    window,
                    reachable,
                }
            })
            .collect();

        let plan_s = lap();
        // Pose everyone some column can reach, once per pose time; keep a pose while the state is unchanged.
        let mut slots: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        for plan in &plans {
            for &p in &plan.reachable {
                let next = slots.len();
                slots.entry((plan.window, p)).or_insert(next);
            }
        }
        let mut jobs: Vec<((usize, usize), usize)> = slots.iter().map(|(&k, &v)| (k, v)).collect();
        jobs.sort_by_key(|&(_, slot)| slot);
        // Each new pose gets the buffers of a pose no longer needed, if there is one.
        let mut spares: Vec<Option<PosedPerson>> = jobs
            .iter()
            .map(|&((w, p), _)| {
                let kept = self.poses[p]
                    .as_ref()
                    .is_some_and(|cached| settings.keep_work && cached.state == states[w][p]);
                if kept {
                    None
                } else {
                    self.spare_poses.pop()
                }
            })
            .collect();
        let posed: Vec<Arc<PosedPerson>> = jobs
            .par_iter()
            .zip(spares.par_iter_mut())
            .map(|(&((w, p), _), spare)| {
                let state = &states[w][p];
                match &self.poses[p] {
                    Some(cached) if settings.keep_work && cached.state == *state => {
                        Arc::clone(cached)
                    }
                    _ => Arc::new(PosedPerson::from_state_reusing(
                        p,
                        &world.people[p],
                        pose_time(w),
                        state.clone(),
                        spare.take(),
                    )),
                }
            })
            .collect();
        // Spares not needed after all go back.
        self.spare_poses.extend(spares.into_iter().flatten());
        let poses_built = posed
            .iter()
            .zip(&jobs)
            .filter(|(pose, ((_, p), _))| {
                !self.poses[*p]
                    .as_ref()
                    .is_some_and(|cached| Arc::ptr_eq(cached, pose))
            })
            .count() as u64;
        // The latest window's pose of each person is the one the next sweep may reuse.
        for (pose, ((_, p), _)) in posed.iter().zip(&jobs) {
            let newer = self.poses[*p]
                .as_ref()
                .is_none_or(|cached| cached.t_nanos <= pose.t_nanos);
            if newer {
                if let Some(old) = self.poses[*p].replace(Arc::clone(pose)) {
                    recycle(&mut self.spare_poses, old);
                }
            }
        }

        // Posed meshes are much smaller than reach spheres: a column tests only the people whose posed
        // footprint (the circle around their box's floor plan) its rays can reach.
        let footprints: Vec<(Vec3, f32)> = posed
            .iter()
            .map(|pp| {
                let b = pp.bounds();
                let half = (b.max - b.min).truncate() * 0.5;
                (b.center(), half.length() + beam_radius)
            })
            .collect();
        let static_footprint_wedges: Option<Vec<Wedge>> =
            static_pose.map(|(_, sensor_from_world)| {
                footprints
                    .iter()
                    .map(|&(c, r)| Wedge::new(&sensor_from_world, c, r, spread))
                    .collect()
            });
        let plan_slots: Vec<Vec<usize>> = plans
            .iter()
            .map(|plan| {
                plan.reachable
                    .iter()
                    .map(|&p| slots[&(plan.window, p)])
                    .collect()
            })
            .collect();

        let pose_s = lap();
        let profile = lidar.profile();
        let noise = lidar.noise();
        let resolution = profile.range_resolution_m;
        let (min_range, max_range) = (profile.min_range_m, profile.max_range_m);
        let normal = Normal::new(0.0f32, profile.range_noise_sigma_m.max(0.0)).ok();
        let lasers = lidar.lasers();
        let ray_of = |plan: &ColumnPlan, laser: &crate::profile::Laser| -> Ray {
            let t_fire = plan.t_nanos + laser.firing_offset_nanos;
            let (origin, direction) =
                lidar.beam(laser, lidar.head_angle_in_sweep(t_fire - t_start));
            Ray::new(
                plan.world_from_sensor.transform_point3(origin),
                plan.world_from_sensor.transform_vector3(direction),
                max_range,
            )
        };
        // The ray's outcome before any hit: a miss stamped with its ring and firing time.
        let unhit = |plan: &ColumnPlan, laser: &crate::profile::Laser| RayOutcome {
            point: SweepPoint {
                position: Vec3::NAN,
                range_m: f32::NAN,
                intensity: 0.0,
                time_s: seconds_from_nanos(plan.t_nanos + laser.firing_offset_nanos - t_start)
                    as f32,
                instance: 0,
                part: 0,
                ring: laser.ring,
            },
            hit_distance_m: f32::INFINITY,
        };
        // What the sensor reports for `hit` measured at `range` (noise already added): quantised, gated by
        // the range limits, in the sensor frame at the firing instant. `None` = no return.
        let measure =
            |out: &mut RayOutcome, hit: &Hit, range: f32, ray: &Ray, plan: &ColumnPlan| -> bool {
                out.hit_distance_m = hit.t;
                let range = if resolution > 0.0 {
                    (range / resolution).round() * resolution
                } else {
                    range
                };
                if !(min_range..=max_range).contains(&range) {
                    return false;
                }
                out.point = SweepPoint {
                    position: plan.sensor_from_world.transform_point3(ray.at(range)),
                    range_m: range,
                    intensity: hit.reflectance * hit.cos_incidence / (hit.t * hit.t),
                    instance: hit.instance,
                    part: hit.part,
                    ..out.point
                };
                true
            };
        let mut background_poses = 0;
        // A static sensor's first sweep records its rays and their static hits for all later sweeps, and
        // without noise also each ray's whole background outcome.
        if keep_static && self.static_rays.is_none() {
            let rays: Vec<Ray> = plans
                .par_iter()
                .flat_map_iter(|plan| lasers.iter().map(move |l| ray_of(plan, l)))
                .collect();
            // Standing people never change pose: posed once, they are as static as the walls.
            let still: Vec<PosedPerson> = world
                .people
                .par_iter()
                .enumerate()
                .filter(|&(i, _)| standing[i])
                .map(|(i, p)| PosedPerson::new(i, p, t_start))
                .collect();
            background_poses = still.len() as u64;
            let scene = CastScene::new(&world.statics, &still);
            let background: Vec<Option<Hit>> = rays.par_iter().map(|r| scene.cast(r)).collect();
            let outcomes = (!noise).then(|| {
                plans
                    .par_iter()
                    .enumerate()
                    .flat_map_iter(|(c, plan)| {
                        let (rays, background) = (&rays, &background);
                        lasers.iter().enumerate().map(move |(i, laser)| {
                            let mut out = unhit(plan, laser);
                            if let Some(hit) = &background[c * rings + i] {
                                measure(&mut out, hit, hit.t, &rays[c * rings + i], plan);
                            }
                            out
                        })
                    })
                    .collect()
            });
            self.static_rays = Some(StaticRays {
                rays,
                background,
                outcomes,
            });
        }
        let static_rays = self.static_rays.as_ref().filter(|_| keep_static);

        self.outcomes.clear();
        self.outcomes.resize(
            rings * columns,
            RayOutcome {
                point: SweepPoint {
                    position: Vec3::NAN,
                    range_m: f32::NAN,
                    intensity: 0.0,
                    time_s: 0.0,
                    instance: 0,
                    part: 0,
                    ring: 0,
                },
                hit_distance_m: f32::INFINITY,
            },
        );
        let counts = self
            .outcomes
            .par_chunks_mut(rings)
            .zip(plans.par_iter().zip(&plan_slots))
            .enumerate()
            .map(|(c, (column, (plan, plan_slots)))| {
                let pose_t = pose_time(plan.window);
                let head = lidar.head_angle_in_sweep(plan.t_nanos - t_start);
                let scene = CastScene::new(
                    &world.statics,
                    plan_slots
                        .iter()
                        .filter(|&&slot| match &static_footprint_wedges {
                            Some(w) => w[slot].contains(head),
                            None => {
                                let (c, r) = footprints[slot];
                                Wedge::new(&plan.sensor_from_world, c, r, spread).contains(head)
                            }
                        })
                        .map(|&slot| &*posed[slot]),
                );
                let mut counts = ColumnCounts {
                    near_people: if plan.reachable.is_empty() {
                        0
                    } else {
                        rings as u64
                    },
                    max_pose_error: 0,
                };
                let range = c * rings..(c + 1) * rings;
                // Static and noiseless: the background outcome is known; only people can change it.
                if let Some((s, cached)) = static_rays.and_then(|s| Some((s, s.outcomes.as_ref()?)))
                {
                    column.copy_from_slice(&cached[range.clone()]);
                    if scene.has_people() {
                        for (i, (laser, out)) in lasers.iter().zip(column.iter_mut()).enumerate() {
                            let (ray, back) = (&s.rays[c * rings + i], s.background[c * rings + i]);
                            match scene.cast_people(ray, back) {
                                Some(hit) if is_new_person_hit(&hit, &back) => {
                                    *out = unhit(plan, laser);
                                    if measure(out, &hit, hit.t, ray, plan) {
                                        let t_fire = plan.t_nanos + laser.firing_offset_nanos;
                                        counts.max_pose_error =
                                            counts.max_pose_error.max(t_fire.abs_diff(pose_t));
                                    }
                                }
                                _ => {}
                            }
                        }
                    }
                    return counts;
                }
                let mut rng = noise.then(|| {
                    stream(
                        settings.seed,
                        StreamPurpose::RangeNoise,
                        [settings.sensor_index, sweep, plan.column as u64],
                    )
                });
                for (i, (laser, out)) in lasers.iter().zip(column.iter_mut()).enumerate() {
                    *out = unhit(plan, laser);
                    let (ray, back) = match static_rays {
                        Some(s) => (s.rays[c * rings + i], s.background[c * rings + i]),
                        None => {
                            let ray = ray_of(plan, laser);
                            (ray, scene.cast_background(&ray))
                        }
                    };
                    let Some(hit) = scene.cast_people(&ray, back) else {
                        continue;
                    };
                    let mut range = hit.t;
                    if let Some(rng) = rng.as_mut() {
                        // Draw both numbers whatever happens, so one ray's outcome never shifts the next's draws.
                        let lost = rng.random::<f32>() < profile.dropout_probability;
                        let error = normal.map_or(0.0, |n| n.sample(rng));
                        if lost {
                            out.hit_distance_m = hit.t;
                            continue;
                        }
                        range += error;
                    }
                    if measure(out, &hit, range, &ray, plan) && is_new_person_hit(&hit, &back) {
                        let t_fire = plan.t_nanos + laser.firing_offset_nanos;
                        counts.max_pose_error = counts.max_pose_error.max(t_fire.abs_diff(pose_t));
                    }
                }
                counts
            })
            .reduce(ColumnCounts::default, |a, b| ColumnCounts {
                near_people: a.near_people + b.near_people,
                max_pose_error: a.max_pose_error.max(b.max_pose_error),
            });

        let cast_s = lap();
        // Ring-major assembly, one ring per task; counts summed in a fixed order, whatever the thread count.
        let mut laser_of_ring = vec![0usize; rings];
        for (i, l) in lasers.iter().enumerate() {
            laser_of_ring[l.ring as usize] = i;
        }
        let outcomes = &self.outcomes;
        let mut points = vec![outcomes[0].point; rings * columns];
        let mut hit_distance_m = vec![f32::INFINITY; rings * columns];
        points
            .par_chunks_mut(columns)
            .zip(hit_distance_m.par_chunks_mut(columns))
            .enumerate()
            .for_each(|(ring, (row, distances))| {
                let i = laser_of_ring[ring];
                for (c, (p, d)) in row.iter_mut().zip(distances.iter_mut()).enumerate() {
                    let o = &outcomes[c * rings + i];
                    *p = o.point;
                    *d = o.hit_distance_m;
                }
            });
        let rays = if settings.keep_rays {
            laser_of_ring
                .iter()
                .flat_map(|&i| plans.iter().map(move |plan| ray_of(plan, &lasers[i])))
                .collect()
        } else {
            Vec::new()
        };
        // Person ids are small integers: a table beats a map in this per-point loop.
        let max_id = world.people.iter().map(|p| p.id).max().unwrap_or(0) as usize;
        let mut index_of_id = vec![usize::MAX; max_id + 1];
        for (i, p) in world.people.iter().enumerate() {
            index_of_id[p.id as usize] = i;
        }
        let mut points_per_person = vec![0u32; world.people.len()];
        let mut returns = 0;
        for p in &points {
            returns += u64::from(p.range_m.is_finite());
            if p.instance != 0 {
                if let Some(&i) = index_of_id
                    .get(p.instance as usize)
                    .filter(|&&i| i != usize::MAX)
                {
                    points_per_person[i] += 1;
                }
            }
        }
        for pose in posed {
            recycle(&mut self.spare_poses, pose);
        }
        let timings = SweepTimings {
            plan_s,
            pose_s,
            cast_s,
            assemble_s: lap(),
        };
        let angle_span_rad = (
            lidar.head_angle_in_sweep(plans[0].t_nanos - t_start),
            lidar.head_angle_in_sweep(plans[columns - 1].t_nanos - t_start),
        );
        Sweep {
            index: sweep,
            angle_span_rad,
            t_start,
            t_end,
            rings,
            columns,
            points,
            hit_distance_m,
            rays,
            points_per_person,
            stats: SweepStats {
                rays: (rings * columns) as u64,
                returns,
                rays_near_people: counts.near_people,
                poses_built: poses_built + background_poses,
                max_pose_error_nanos: counts.max_pose_error,
            },
            timings,
        }
    }
}

/// Whether `hit` is on a person cast in this window, not the ray's kept background (which may hold people
/// standing still, whose pose is exact at every instant).
fn is_new_person_hit(hit: &Hit, background: &Option<Hit>) -> bool {
    hit.instance != 0 && background.is_none_or(|b| b.instance != hit.instance || b.t != hit.t)
}

/// Most spare poses a caster keeps (each is about a megabyte).
const MAX_SPARE_POSES: usize = 64;

/// Keeps the buffers of a pose nobody else holds for the next new pose.
fn recycle(spares: &mut Vec<PosedPerson>, pose: Arc<PosedPerson>) {
    if spares.len() < MAX_SPARE_POSES {
        if let Ok(p) = Arc::try_unwrap(pose) {
            spares.push(p);
        }
    }
}

/// Casts sweep `sweep` of `lidar` moving along `track` through `world`, from scratch (a [`LidarCaster`]
/// keeps work between sweeps; the result is the same).
pub fn scan_sweep(
    lidar: &RotatingLidar,
    track: &SensorTrack,
    world: &World,
    sweep: u64,
    settings: &ScanSettings,
) -> Sweep {
    LidarCaster::new(lidar, track, world, settings.clone()).sweep(sweep)
}
