//! One sweep of a rotating LiDAR cast against the world, every firing at its own time.
//!
//! Each column is cast with the sensor pose at the column's start and each laser with the head angle at its
//! own firing instant. People are posed per *window* ([`crate::pose_windows`]): a sweep is cut into windows
//! of at most `2 · (max_pose_error − last firing offset)` and everyone a window's rays can reach is posed
//! once, at the window's middle, so no firing sees a pose more than `max_pose_error` away from its own
//! time. The sensor pose within one column is taken at the column's start (the firing sequence lasts
//! < 60 µs: at 5 m/s that is < 0.3 mm).
//!
//! A sweep is cast in four phases, each timed in [`SweepTimings`]:
//! 1. *plan*: each column's time, sensor pose, window and the people it can reach. Which people a column
//!    can reach is decided exactly, not guessed: every posed mesh lies inside its person's reach sphere, a
//!    ray can only meet that sphere if its projection on the plane across the spin axis passes within the
//!    radius of the sphere's centre, and the column's rays span a known azimuth range ([`Wedge`]).
//! 2. *pose*: everyone some column of a window can reach, once per window; people outside every column of a
//!    window are never posed. Here only the poses kept from the sweep before are found; the others are
//!    built during the cast by the task that first needs them ([`SweepPoses`]), so that the pose is in that
//!    core's cache and the other core casts meanwhile.
//! 3. *cast*: every column's rays ([`Beams`]) against the static world and the people it can reach, in
//!    blocks of neighbouring columns ([`BLOCK_COLUMNS`]), and each hit through the range model
//!    ([`measure`]), straight into the ring-major organised cloud.
//! 4. *assemble*: the sweep from its cloud, and its counts.
//!
//! A [`LidarCaster`] keeps what stays true between sweeps, so the work is exactly what full casting gives:
//! a person whose state has not changed (standing still) keeps their posed mesh, and a static sensor, whose
//! rays repeat bit for bit every sweep, keeps each ray's hit on the static world.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, OnceLock};

use glam::{Affine3A, DVec2, Vec3};
use rayon::prelude::*;

use bodyscan_sim::geometry::Ray;
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{CastScene, Hit, Motion, PersonState, PosedPerson, World};

use crate::mount::SensorTrack;
use crate::pose_windows::{build, PoseRequest, PoseWindows, Prepared, WindowCut};
use crate::profile::Laser;
use crate::range::{RangeDraw, RangeMeasurement};
use crate::rotating::RotatingLidar;

/// Default bound on |pose time − firing time| for people, nanoseconds (5 ms).
pub const DEFAULT_MAX_POSE_ERROR_NANOS: SimDuration = SimDuration::from_nanos(5_000_000);

/// How a sweep is cast.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanSettings {
    /// Scenario seed (noise streams derive from it).
    pub seed: u64,
    /// This sensor's index in the scenario (keys its noise streams).
    pub sensor_index: u64,
    /// Largest allowed |pose time − firing time| for a ray that meets a person, nanoseconds.
    pub max_pose_error_nanos: SimDuration,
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
    pub max_pose_error_nanos: SimDuration,
}

/// Wall time of each phase of one sweep, seconds (for benchmarks; never part of any output).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SweepTimings {
    /// Deciding which columns can reach whom.
    pub plan_s: f64,
    /// Finding the poses kept from the sweep before.
    pub pose_s: f64,
    /// Posing the other people (skin and BVH refit, by the casting tasks) and casting the rays (and, on a
    /// static sensor's first sweep, recording its rays and background hits).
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
    pub t_start: SimTime,
    /// End of the sweep (start of the next), ns.
    pub t_end: SimTime,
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

/// The head directions from which a column's rays can reach a circle around a person on the sensor's x-y
/// plane (the plane across the spin axis; the floor plan for an upright sensor): those
/// within `asin(radius / distance) + spread` of the direction to its centre, every one when the sensor is
/// inside it. Kept as the direction to the centre scaled by its distance `d`, and `d` times the
/// half-width's cosine (f64, so that rounding stays far inside the spread's margin), so that a column
/// tests a person with a dot product, not an arctangent and an arcsine; and so that building one takes one
/// square root and no division (a moving sensor builds one per column and person).
#[derive(Clone, Copy)]
struct Wedge {
    /// Direction to the circle's centre times its distance `d`, sensor frame (x, y), metres.
    towards: DVec2,
    /// A head direction `h` is within when `h · towards ≥ d_cos_half_width`.
    d_cos_half_width: f64,
}

impl Wedge {
    /// The wedge of the circle of `radius` (m) around `centre` (world frame) seen from a sensor at
    /// `sensor_from_world`, widened by `spread` for the azimuths a column's rays span.
    fn new(sensor_from_world: &Affine3A, centre: Vec3, radius: f32, spread: Spread) -> Wedge {
        let p = sensor_from_world
            .transform_point3(centre)
            .truncate()
            .as_dvec2();
        let (d2, radius) = (p.length_squared(), f64::from(radius));
        // Past a quarter turn of spread the half-width could pass π, where its cosine stops falling.
        if d2 <= radius * radius || spread.rad >= std::f32::consts::FRAC_PI_2 {
            return Wedge {
                towards: DVec2::X,
                d_cos_half_width: f64::NEG_INFINITY,
            };
        }
        // d · cos(asin(radius / d) + spread), with d · cos(asin(radius / d)) = √(d² − radius²).
        Wedge {
            towards: p,
            d_cos_half_width: (d2 - radius * radius).sqrt() * spread.cos - radius * spread.sin,
        }
    }

    /// Whether a column whose head direction is `heading` (unit, sensor frame x, y) can reach the circle.
    #[inline]
    fn contains(&self, heading: DVec2) -> bool {
        self.towards.dot(heading) >= self.d_cos_half_width
    }
}

/// The azimuth a column's rays span around its head angle (rad), with its cosine and sine.
#[derive(Clone, Copy)]
struct Spread {
    rad: f32,
    cos: f64,
    sin: f64,
}

impl Spread {
    fn new(rad: f32) -> Spread {
        let (sin, cos) = f64::from(rad).sin_cos();
        Spread { rad, cos, sin }
    }
}

/// For each pose window of a moving sensor, the people (indices into `reach[window]`, each a reach circle's
/// world centre and radius, m) that some of the window's `columns` may reach: every one its columns'
/// [`Wedge`]s hold, and a few more. One test per window and person, so that a column builds wedges only
/// for these, not for everyone (that had been most of a moving sensor's plan).
///
/// For an upright sensor the test is in the floor plan, from the centre `o` of the box round the window's
/// sensor origins, `δ` from each of them (plus 1 mm). A column at `o_c` holds a circle (centre `c`,
/// radius `r`) in its wedge when a direction within `spread` of its head's meets the circle ahead of
/// `o_c`. The parallel ray from `o` passes within `r + δ` of `c`, and ahead of `o` where `|c − o| > r + 2δ`
/// (it runs at least `√(|c − o_c|² − r²) > δ` ahead of `o_c`); so the head lies within
/// `asin((r + δ) / |c − o|) + spread` of the direction from `o` to `c`. A person is kept when that many
/// radians (plus 1 mrad) from the arc the window's world head directions span, or nearer than `r + 2δ`.
/// The margins dwarf the wedges' rounding (their spread carries its own). A tilted sensor's windows, or
/// an arc of half a turn or more, keep everyone.
fn window_candidates(
    columns: &[ColumnPlan],
    reach: &[Vec<(Vec3, f32)>],
    spread: Spread,
    upright: bool,
) -> Vec<Vec<usize>> {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    const MARGIN_M: f64 = 1e-3;
    const MARGIN_RAD: f64 = 1e-3;
    let wrap = |a: f64| a - TAU * ((a + PI) / TAU).floor();
    /// A window's world head directions (rad, from its first column's, unwrapped) and sensor origins.
    #[derive(Clone, Copy)]
    struct HeadArc {
        first: f64,
        lo: f64,
        hi: f64,
        min: DVec2,
        max: DVec2,
    }
    let mut arcs: Vec<Option<HeadArc>> = vec![None; reach.len()];
    for column in columns {
        let pose = &column.world_from_sensor;
        let head = pose.transform_vector3(Vec3::new(
            column.heading.x as f32,
            column.heading.y as f32,
            0.0,
        ));
        let angle = f64::from(head.y).atan2(f64::from(head.x));
        let origin = DVec2::new(f64::from(pose.translation.x), f64::from(pose.translation.y));
        let arc = &mut arcs[column.window];
        match arc {
            None => {
                *arc = Some(HeadArc {
                    first: angle,
                    lo: 0.0,
                    hi: 0.0,
                    min: origin,
                    max: origin,
                })
            }
            Some(a) => {
                let turn = wrap(angle - a.first);
                a.lo = a.lo.min(turn);
                a.hi = a.hi.max(turn);
                a.min = a.min.min(origin);
                a.max = a.max.max(origin);
            }
        }
    }
    let spread_rad = f64::from(spread.rad);
    arcs.iter()
        .zip(reach)
        .map(|(arc, people)| {
            let Some(a) = arc else {
                return Vec::new();
            };
            let half_span = 0.5 * (a.hi - a.lo);
            if !upright || spread_rad >= FRAC_PI_2 || half_span >= FRAC_PI_2 {
                return (0..people.len()).collect();
            }
            let middle = a.first + 0.5 * (a.lo + a.hi);
            let o = 0.5 * (a.min + a.max);
            let delta = 0.5 * (a.max - a.min).length() + MARGIN_M;
            (people.iter().enumerate())
                .filter(|(_, &(centre, radius))| {
                    let to = DVec2::new(f64::from(centre.x), f64::from(centre.y)) - o;
                    let (d, r) = (to.length(), f64::from(radius) + delta);
                    if d <= r + delta {
                        return true;
                    }
                    let within = (r / d).asin() + spread_rad + MARGIN_RAD + half_span;
                    within >= PI || wrap(to.y.atan2(to.x) - middle).abs() <= within
                })
                .map(|(i, _)| i)
                .collect()
        })
        .collect()
}

/// The unit direction of head angle `head` (rad), sensor frame (x, y).
fn heading(head: f32) -> DVec2 {
    let (sin, cos) = f64::from(head).sin_cos();
    DVec2::new(cos, sin)
}

/// What one column needs: its time, the sensor pose, and the people its rays can reach.
struct ColumnPlan {
    /// Column index within the revolution.
    column: usize,
    /// Column start, ns.
    t_nanos: SimTime,
    world_from_sensor: Affine3A,
    sensor_from_world: Affine3A,
    /// Pose window of the column's start.
    window: usize,
    /// Unit direction of the head at the column's start, sensor frame (x, y).
    heading: DVec2,
    /// Indices into `World::people`.
    reachable: Vec<usize>,
}

/// The plan of one sweep: its windows and columns, and what casting needs to know about reach.
struct SweepPlan {
    sweep: u64,
    t_start: SimTime,
    t_end: SimTime,
    windows: WindowCut,
    /// `states[window][person]`.
    states: Vec<Vec<PersonState>>,
    /// Azimuth the rays of one column span around the head angle at its start, rad: the lasers' azimuth
    /// offsets, the head's turn during the firing sequence, and a margin for rounding.
    spread: Spread,
    /// Offset of the beam origins from the spin axis, m (inflates every reach circle).
    beam_radius: f32,
    /// A static sensor's `(world_from_sensor, sensor_from_world)`.
    static_pose: Option<(Affine3A, Affine3A)>,
    /// A static sensor keeping work: what it sees of the static world is cast once.
    keep_static: bool,
    /// People cast with the static world (standing still before a static sensor that keeps work).
    standing: Vec<bool>,
    /// Whether the spin axis is the world's vertical in every column (the plane the rays fan across is
    /// level).
    upright: bool,
    /// The columns in view, in order.
    columns: Vec<ColumnPlan>,
}

impl SweepPlan {
    /// Head angle of `column` at its start, sensor frame, rad.
    fn head(&self, lidar: &RotatingLidar, column: &ColumnPlan) -> f32 {
        lidar.head_angle_in_sweep(column.t_nanos - self.t_start)
    }
}

/// The people of one sweep, one pose per (window, person) some column reaches ("slots"), and which of
/// them each column tests. A pose not kept from the sweep before is built on first use
/// ([`SweepPoses::posed`]).
struct SweepPoses<'p> {
    slots: Vec<SlotPose<'p>>,
    /// Per column, the slots of the people it can reach.
    column_slots: Vec<Vec<usize>>,
    plan: &'p SweepPlan,
    /// A static sensor's `sensor_from_world`.
    sensor_from_world: Option<Affine3A>,
}

/// One slot of [`SweepPoses`]: what to pose, a spare pose's buffers to build it in, and the pose.
struct SlotPose<'p> {
    request: PoseRequest<'p>,
    spare: Mutex<Option<PosedPerson>>,
    posed: OnceLock<SlotPosed>,
}

/// A slot's pose, and its footprint: the circle (world centre, radius m) around its box's shadow on the
/// plane across the spin axis (see [`SlotPosed::of`]), inflated by the beam radius. Posed meshes are
/// much smaller than reach spheres, and a column tests only the people whose footprint its rays can
/// reach.
struct SlotPosed {
    pose: Arc<PosedPerson>,
    footprint: (Vec3, f32),
    /// A static sensor's wedge of the footprint.
    static_wedge: Option<Wedge>,
}

impl SlotPosed {
    fn of(
        pose: Arc<PosedPerson>,
        plan: &SweepPlan,
        sensor_from_world: Option<&Affine3A>,
    ) -> SlotPosed {
        let b = pose.bounds();
        // The circle must hold the box's shadow on the plane across the spin axis: for an upright
        // sensor that is the box's floor plan; for any other, the circle of the box's sphere.
        let half = (b.max - b.min) * 0.5;
        let radius = if plan.upright {
            half.truncate().length()
        } else {
            half.length()
        };
        let footprint = (b.center(), radius + plan.beam_radius);
        SlotPosed {
            pose,
            footprint,
            static_wedge: sensor_from_world
                .map(|s| Wedge::new(s, footprint.0, footprint.1, plan.spread)),
        }
    }

    /// Whether a column (sensor pose `sensor_from_world`, head direction `head`) can reach the footprint.
    fn reached_by(&self, sensor_from_world: &Affine3A, head: DVec2, spread: Spread) -> bool {
        match &self.static_wedge {
            Some(w) => w.contains(head),
            None => Wedge::new(
                sensor_from_world,
                self.footprint.0,
                self.footprint.1,
                spread,
            )
            .contains(head),
        }
    }
}

impl SweepPoses<'_> {
    /// Slot `slot`'s pose, built now if no task has built it yet (a task that asks meanwhile waits for
    /// it; building uses no other task, so none waits on itself).
    fn posed(&self, slot: usize, world: &World) -> &SlotPosed {
        let s = &self.slots[slot];
        s.posed.get_or_init(|| {
            let spare = s.spare.lock().unwrap_or_else(|e| e.into_inner()).take();
            let pose = Arc::new(build(world, &s.request, spare));
            SlotPosed::of(pose, self.plan, self.sensor_from_world.as_ref())
        })
    }

    /// Every slot's pose in slot order (building any no column asked for).
    fn into_posed(self, world: &World) -> Vec<Arc<PosedPerson>> {
        (0..self.slots.len()).for_each(|slot| {
            self.posed(slot, world);
        });
        self.slots
            .into_iter()
            .filter_map(|s| s.posed.into_inner().map(|p| p.pose))
            .collect()
    }
}

/// One ray's outcome, in firing order within its column.
#[derive(Clone, Copy)]
struct RayOutcome {
    point: SweepPoint,
    hit_distance_m: f32,
}

impl RayOutcome {
    /// No return and no time: what every outcome is overwritten from.
    const MISS: RayOutcome = RayOutcome {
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
    };

    /// Before any hit: a miss stamped with its laser's ring and its firing time after the sweep's start
    /// (s, [`Beams::fire_time_s`]).
    fn unhit(time_s: f32, ring: u16) -> RayOutcome {
        RayOutcome {
            point: SweepPoint {
                position: Vec3::NAN,
                range_m: f32::NAN,
                intensity: 0.0,
                time_s,
                instance: 0,
                part: 0,
                ring,
            },
            hit_distance_m: f32::INFINITY,
        }
    }
}

/// What a static sensor's rays meet of the static world; the same every sweep.
struct StaticRays {
    /// Every ray, world frame, column-major in firing order.
    rays: Vec<Ray>,
    /// Each ray's hit on the static world.
    background: Vec<Option<Hit>>,
    /// Each ray's outcome from the static world alone, when there is no noise (it is then the same every
    /// sweep): the organised cloud of the static world.
    outcomes: Option<Cloud>,
}

/// A sweep's organised cloud as it is cast: each ray's point and exact hit distance, ring-major
/// (`[ring * columns + column]`, as [`Sweep::points`]).
#[derive(Clone)]
struct Cloud {
    points: Vec<SweepPoint>,
    hit_distance_m: Vec<f32>,
}

impl Cloud {
    /// Writes ray `at`'s outcome (`ring * columns + column`).
    #[inline]
    fn set(&mut self, at: usize, outcome: &RayOutcome) {
        self.points[at] = outcome.point;
        self.hit_distance_m[at] = outcome.hit_distance_m;
    }

    /// Every ray a miss, filled by all cores (a sweep's cloud is two and a half megabytes).
    fn missed(rays: usize) -> Cloud {
        let mut cloud = Cloud {
            points: Vec::with_capacity(rays),
            hit_distance_m: Vec::with_capacity(rays),
        };
        cloud
            .points
            .par_extend(rayon::iter::repeat_n(RayOutcome::MISS.point, rays));
        cloud
            .hit_distance_m
            .par_extend(rayon::iter::repeat_n(f32::INFINITY, rays));
        cloud
    }

    /// A copy, made by all cores.
    fn par_clone(&self) -> Cloud {
        let mut cloud = Cloud {
            points: Vec::with_capacity(self.points.len()),
            hit_distance_m: Vec::with_capacity(self.points.len()),
        };
        cloud.points.par_extend(self.points.par_iter().copied());
        cloud
            .hit_distance_m
            .par_extend(self.hit_distance_m.par_iter().copied());
        cloud
    }

    /// The cloud cut into one [`BlockRows`] per block of columns (`blocks`: consecutive, covering all
    /// `columns`).
    fn blocks<'c>(
        &'c mut self,
        columns: usize,
        blocks: &[std::ops::Range<usize>],
    ) -> Vec<BlockRows<'c>> {
        let mut points: Vec<&mut [SweepPoint]> = self.points.chunks_mut(columns).collect();
        let mut distances: Vec<&mut [f32]> = self.hit_distance_m.chunks_mut(columns).collect();
        blocks
            .iter()
            .map(|block| BlockRows {
                points: cut_rows(&mut points, block.len()),
                distances: cut_rows(&mut distances, block.len()),
            })
            .collect()
    }
}

/// The first `width` items of each row in `rows`, which keep the rest.
fn cut_rows<'c, T>(rows: &mut [&'c mut [T]], width: usize) -> Vec<&'c mut [T]> {
    rows.iter_mut()
        .map(|row| {
            let (head, tail) = std::mem::take(row).split_at_mut(width);
            *row = tail;
            head
        })
        .collect()
}

/// One block of columns' part of a [`Cloud`]: per ring, the block's stretch of that row.
struct BlockRows<'c> {
    points: Vec<&'c mut [SweepPoint]>,
    distances: Vec<&'c mut [f32]>,
}

impl BlockRows<'_> {
    /// Writes the `k`-th column of the block at `ring`.
    #[inline]
    fn set(&mut self, ring: u16, k: usize, outcome: &RayOutcome) {
        self.points[ring as usize][k] = outcome.point;
        self.distances[ring as usize][k] = outcome.hit_distance_m;
    }
}

/// Counters one column contributes.
#[derive(Clone, Copy, Default)]
struct ColumnCounts {
    near_people: u64,
    max_pose_error: SimDuration,
}

impl ColumnCounts {
    fn merge(a: ColumnCounts, b: ColumnCounts) -> ColumnCounts {
        ColumnCounts {
            near_people: a.near_people + b.near_people,
            max_pose_error: a.max_pose_error.max(b.max_pose_error),
        }
    }
}

/// Every laser's beam in every column in view, sensor frame. A column's lasers fire at the same offsets from
/// their sweep's start in every sweep, so the beams (each from the head angle at its laser's own firing
/// instant) are the same sweep after sweep: computed once per caster instead of a sine and cosine per ray;
/// and so are the firing times and each column's head direction, which the plan tests people's reach with.
struct Beams {
    rings: usize,
    max_range_m: f32,
    /// `(origin, unit direction)`, column-major (columns in view, in order), lasers in firing order.
    beams: Vec<(Vec3, Vec3)>,
    /// Each beam's firing time after its sweep's start, s, as [`SweepPoint::time_s`] holds it; as `beams`.
    fire_times_s: Vec<f32>,
    /// Each column's head direction at its start ([`heading`]), columns in view in order.
    headings: Vec<DVec2>,
}

impl Beams {
    fn new(lidar: &RotatingLidar) -> Beams {
        let lasers = lidar.lasers();
        // A column starts `column_offset` after its sweep in every sweep (whole nanoseconds), so the
        // offset is the firing time less the sweep's start, exactly.
        let in_view = lidar.columns_in_view();
        let (beams, fire_times_s) = in_view
            .par_iter()
            .flat_map_iter(|&c| {
                let column_offset = lidar.column_offset(c);
                lasers.iter().map(move |l| {
                    let offset = column_offset + l.firing_offset_nanos;
                    (
                        lidar.beam(l, lidar.head_angle_in_sweep(offset)),
                        offset.as_secs_f64() as f32,
                    )
                })
            })
            .unzip();
        let headings = in_view
            .iter()
            .map(|&c| heading(lidar.head_angle_in_sweep(lidar.column_offset(c))))
            .collect();
        Beams {
            rings: lasers.len(),
            max_range_m: lidar.profile().max_range_m,
            beams,
            fire_times_s,
            headings,
        }
    }

    /// The firing time of laser `laser` (index in firing order) in the column at `position` in the view,
    /// s after its sweep's start.
    #[inline]
    fn fire_time_s(&self, position: usize, laser: usize) -> f32 {
        self.fire_times_s[position * self.rings + laser]
    }

    /// The beam of laser `laser` (index in firing order) in `column`, the column at `position` in the view,
    /// world frame: with the sensor pose at the column's start; cast up to the profile's maximum range (m).
    #[inline]
    fn ray(&self, position: usize, column: &ColumnPlan, laser: usize) -> Ray {
        let (origin, direction) = self.beams[position * self.rings + laser];
        Ray::new(
            column.world_from_sensor.transform_point3(origin),
            column.world_from_sensor.transform_vector3(direction),
            self.max_range_m,
        )
    }
}

/// What the LiDAR reports for `hit` on `ray` (fired in `column`), with `draw`'s noise: the range model's
/// report, placed along the ray and taken to the sensor frame at the column's start; intensity from the
/// true distance. Writes `out` and says whether the ray returned (a lost or gated return stays a miss, but
/// keeps its exact hit distance).
fn measure(
    range: &RangeMeasurement,
    out: &mut RayOutcome,
    hit: &Hit,
    draw: Option<RangeDraw>,
    ray: &Ray,
    column: &ColumnPlan,
) -> bool {
    out.hit_distance_m = hit.t;
    let Some(range_m) = range.report(hit.t, draw) else {
        return false;
    };
    out.point = SweepPoint {
        position: column.sensor_from_world.transform_point3(ray.at(range_m)),
        range_m,
        intensity: RangeMeasurement::intensity(hit.reflectance, hit.cos_incidence, 1.0, hit.t),
        instance: hit.instance,
        part: hit.part,
        ..out.point
    };
    true
}

/// Measures an elapsed wall time per phase.
struct PhaseClock {
    start: std::time::Instant,
    last: f64,
}

impl PhaseClock {
    fn start() -> PhaseClock {
        PhaseClock {
            start: std::time::Instant::now(),
            last: 0.0,
        }
    }

    /// Seconds since the last lap.
    fn lap(&mut self) -> f64 {
        let now = self.start.elapsed().as_secs_f64();
        let dt = now - self.last;
        self.last = now;
        dt
    }
}

/// Casts the sweeps of one rotating LiDAR, keeping what stays true from one sweep to the next.
pub struct LidarCaster<'w> {
    lidar: &'w RotatingLidar,
    track: &'w SensorTrack,
    world: &'w World,
    settings: ScanSettings,
    range: RangeMeasurement,
    /// Every beam of a revolution, sensor frame.
    beams: Beams,
    /// A static sensor's rays and their hits on the static world, from its first sweep on.
    static_rays: Option<StaticRays>,
    /// People's poses, kept while their state stays the same.
    poses: PoseWindows,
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
            range: RangeMeasurement::new(lidar.profile(), lidar.noise()),
            beams: Beams::new(lidar),
            poses: PoseWindows::new(world.people.len(), settings.keep_work),
            settings,
            static_rays: None,
        }
    }

    /// Casts sweep `sweep`.
    pub fn sweep(&mut self, sweep: u64) -> Sweep {
        let mut clock = PhaseClock::start();
        let plan = self.plan(sweep);
        let plan_s = clock.lap();
        let poses = self.pose(&plan);
        let pose_s = clock.lap();
        let (cloud, counts, background_poses) = self.cast(&plan, &poses);
        let posed = poses.into_posed(self.world);
        let built = self.poses.adopt(&posed);
        let cast_s = clock.lap();
        let mut result = self.assemble(&plan, cloud);
        result.stats.rays_near_people = counts.near_people;
        result.stats.max_pose_error_nanos = counts.max_pose_error;
        result.stats.poses_built = built + background_poses;
        for pose in posed {
            self.poses.recycle(pose);
        }
        result.timings = SweepTimings {
            plan_s,
            pose_s,
            cast_s,
            assemble_s: clock.lap(),
        };
        result
    }

    /// Phase 1: the windows, every person's state per window, and each column in view with its time,
    /// sensor pose and the people its rays can reach.
    fn plan(&self, sweep: u64) -> SweepPlan {
        let (lidar, track, world) = (self.lidar, self.track, self.world);
        let settings = &self.settings;
        let t_start = lidar.sweep_start(sweep);
        let t_end = lidar.sweep_start(sweep + 1);
        let max_fire = lidar.max_firing_offset_nanos();
        let windows = WindowCut::new(
            t_start,
            t_end,
            settings.max_pose_error_nanos,
            max_fire,
            settings.freeze_people,
        );
        let states = windows.states(world);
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
            (std::f64::consts::TAU * lidar.rate_hz() * max_fire.as_secs_f64()) as f32;
        let spread = Spread::new(lidar.max_abs_azimuth_offset_rad() + spin_during_firing + 1e-4);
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
        let keep_static = settings.keep_work && track.is_static();
        // A static sensor casts people who stand still once, with the static world (they are part of its
        // background from then on); everyone else is cast per window.
        let standing: Vec<bool> = world
            .people
            .iter()
            .map(|p| keep_static && matches!(p.motion, Motion::Standing { .. }))
            .collect();
        // Only the columns the sensor reports (all, or a planar scanner's field of view) are cast.
        let mut columns: Vec<ColumnPlan> = lidar
            .columns_in_view()
            .par_iter()
            .zip(&self.beams.headings)
            .map(|(&c, &head)| {
                let t = lidar.column_start(sweep, c);
                let (world_from_sensor, sensor_from_world) = static_pose.unwrap_or_else(|| {
                    let pose = track.world_from_sensor(t);
                    (pose, pose.inverse())
                });
                ColumnPlan {
                    column: c,
                    t_nanos: t,
                    world_from_sensor,
                    sensor_from_world,
                    window: windows.window_of(t),
                    heading: head,
                    reachable: Vec::new(),
                }
            })
            .collect();
        let upright = columns
            .iter()
            .all(|c| c.world_from_sensor.matrix3.z_axis == glam::Vec3A::Z);
        match &static_wedges {
            Some(wedges) => columns.par_iter_mut().for_each(|column| {
                let wedges = &wedges[column.window];
                column.reachable = (0..world.people.len())
                    .filter(|&i| !standing[i] && wedges[i].contains(column.heading))
                    .collect();
            }),
            None => {
                let candidates = window_candidates(&columns, &reach, spread, upright);
                columns.par_iter_mut().for_each(|column| {
                    let reach = &reach[column.window];
                    column.reachable = (candidates[column.window].iter().copied())
                        .filter(|&i| {
                            let (centre, radius) = reach[i];
                            Wedge::new(&column.sensor_from_world, centre, radius, spread)
                                .contains(column.heading)
                        })
                        .collect();
                });
            }
        }
        SweepPlan {
            sweep,
            t_start,
            t_end,
            windows,
            states,
            spread,
            beam_radius,
            static_pose,
            keep_static,
            standing,
            upright,
            columns,
        }
    }

    /// Phase 2: everyone some column can reach, one pose per window: kept while their state is unchanged,
    /// otherwise built by the casting task that first needs it (phase 3), which then finds the fresh
    /// mesh and tree in its own core's cache, while the other core goes on casting.
    fn pose<'p>(&mut self, plan: &'p SweepPlan) -> SweepPoses<'p> {
        // One slot per (window, person) some column reaches, numbered in the order the columns first
        // reach them.
        let mut index: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        for column in &plan.columns {
            for &p in &column.reachable {
                let next = index.len();
                index.entry((column.window, p)).or_insert(next);
            }
        }
        let mut jobs: Vec<((usize, usize), usize)> = index.iter().map(|(&k, &v)| (k, v)).collect();
        jobs.sort_by_key(|&(_, slot)| slot);
        let requests: Vec<PoseRequest> = jobs
            .iter()
            .map(|&((w, p), _)| PoseRequest {
                person: p,
                t_nanos: plan.windows.pose_time(w),
                state: &plan.states[w][p],
            })
            .collect();
        let prepared = self.poses.prepare(&requests);
        let sensor_from_world = plan
            .static_pose
            .map(|(_, sensor_from_world)| sensor_from_world);
        let slots = requests
            .into_iter()
            .zip(prepared)
            .map(|(request, prepared)| {
                let slot = SlotPose {
                    request,
                    spare: Mutex::new(None),
                    posed: OnceLock::new(),
                };
                match prepared {
                    Prepared::Kept(pose) => {
                        let posed = SlotPosed::of(pose, plan, sensor_from_world.as_ref());
                        // A fresh cell takes its first value.
                        let _ = slot.posed.set(posed);
                    }
                    Prepared::New(spare) => {
                        *slot.spare.lock().unwrap_or_else(|e| e.into_inner()) = spare;
                    }
                }
                slot
            })
            .collect();
        let column_slots = plan
            .columns
            .iter()
            .map(|column| {
                column
                    .reachable
                    .iter()
                    .map(|&p| index[&(column.window, p)])
                    .collect()
            })
            .collect();
        SweepPoses {
            slots,
            column_slots,
            plan,
            sensor_from_world,
        }
    }

    /// A static sensor's first sweep: records its rays and their hits on the static world (with the people
    /// standing still) for all later sweeps, and without noise also each ray's whole background outcome.
    /// Returns the poses built for it.
    fn record_static_rays(&mut self, plan: &SweepPlan) -> u64 {
        let (lidar, world, range, beams) = (self.lidar, self.world, &self.range, &self.beams);
        let lasers = lidar.lasers();
        let rings = lidar.rings();
        let rays: Vec<Ray> = plan
            .columns
            .par_iter()
            .enumerate()
            .flat_map_iter(|(c, column)| (0..rings).map(move |l| beams.ray(c, column, l)))
            .collect();
        // Standing people never change pose: posed once, they are as static as the walls.
        let still: Vec<PosedPerson> = world
            .people
            .par_iter()
            .enumerate()
            .filter(|&(i, _)| plan.standing[i])
            .map(|(i, p)| PosedPerson::new(i, p, plan.t_start))
            .collect();
        let scene = CastScene::new(&world.statics, &still);
        let background: Vec<Option<Hit>> = rays.par_iter().map(|r| scene.cast(r)).collect();
        let outcomes = (!range.noisy()).then(|| {
            let columns = plan.columns.len();
            let mut cloud = Cloud::missed(rings * columns);
            for (c, column) in plan.columns.iter().enumerate() {
                for (i, laser) in lasers.iter().enumerate() {
                    let mut out = RayOutcome::unhit(beams.fire_time_s(c, i), laser.ring);
                    if let Some(hit) = &background[c * rings + i] {
                        measure(range, &mut out, hit, None, &rays[c * rings + i], column);
                    }
                    cloud.set(laser.ring as usize * columns + c, &out);
                }
            }
            cloud
        });
        self.static_rays = Some(StaticRays {
            rays,
            background,
            outcomes,
        });
        still.len() as u64
    }

    /// Phase 3: every column's rays, straight into the sweep's organised cloud. Returns the cloud, the
    /// counters and the poses built for a static sensor's background.
    fn cast(&mut self, plan: &SweepPlan, poses: &SweepPoses) -> (Cloud, ColumnCounts, u64) {
        let background_poses = if plan.keep_static && self.static_rays.is_none() {
            self.record_static_rays(plan)
        } else {
            0
        };
        let rings = self.lidar.rings();
        let columns = plan.columns.len();
        let caster = ColumnCaster {
            lidar: self.lidar,
            world: self.world,
            settings: &self.settings,
            range: &self.range,
            beams: &self.beams,
            plan,
            poses,
            static_rays: self.static_rays.as_ref().filter(|_| plan.keep_static),
        };
        // Blocks of at most `BLOCK_COLUMNS` neighbouring columns in one pose window.
        let mut blocks: Vec<std::ops::Range<usize>> = Vec::new();
        let mut start = 0;
        while start < columns {
            let window = plan.columns[start].window;
            let end = (start..columns)
                .take(BLOCK_COLUMNS)
                .take_while(|&c| plan.columns[c].window == window)
                .last()
                .map_or(start + 1, |c| c + 1);
            blocks.push(start..end);
            start = end;
        }
        // A static noiseless sensor's rays start from their kept outcomes on the static world, which only
        // people change; every other ray's outcome is written by its block.
        let mut cloud = match caster.static_rays.and_then(|s| s.outcomes.as_ref()) {
            Some(kept) => kept.par_clone(),
            None => Cloud::missed(rings * columns),
        };
        let counts = blocks
            .iter()
            .cloned()
            .zip(cloud.blocks(columns, &blocks))
            .collect::<Vec<_>>()
            .into_par_iter()
            .map_init(BlockScratch::default, |scratch, (block, mut rows)| {
                caster.cast_block(block, &mut rows, scratch)
            })
            .reduce(ColumnCounts::default, ColumnCounts::merge);
        (cloud, counts, background_poses)
    }

    /// Phase 4: the sweep from its organised `cloud`, and its counts (the stats of the
    /// other phases and the timings are the caller's).
    fn assemble(&self, plan: &SweepPlan, cloud: Cloud) -> Sweep {
        let (lidar, world) = (self.lidar, self.world);
        let lasers = lidar.lasers();
        let rings = lidar.rings();
        let columns = plan.columns.len();
        let mut laser_of_ring = vec![0usize; rings];
        for (i, l) in lasers.iter().enumerate() {
            laser_of_ring[l.ring as usize] = i;
        }
        let Cloud {
            points,
            hit_distance_m,
        } = cloud;
        let rays = if self.settings.keep_rays {
            laser_of_ring
                .iter()
                .flat_map(|&i| {
                    plan.columns
                        .iter()
                        .enumerate()
                        .map(move |(c, column)| self.beams.ray(c, column, i))
                })
                .collect()
        } else {
            Vec::new()
        };
        let mut points_per_person = vec![0u32; world.people.len()];
        let mut returns = 0;
        for p in &points {
            returns += u64::from(p.range_m.is_finite());
            if let Some(i) = world.index_of_instance(p.instance) {
                points_per_person[i] += 1;
            }
        }
        // Every sensor has a column in view (checked when it is built).
        let head_of = |column: Option<&ColumnPlan>| column.map_or(0.0, |c| plan.head(lidar, c));
        Sweep {
            index: plan.sweep,
            angle_span_rad: (head_of(plan.columns.first()), head_of(plan.columns.last())),
            t_start: plan.t_start,
            t_end: plan.t_end,
            rings,
            columns,
            points,
            hit_distance_m,
            rays,
            points_per_person,
            stats: SweepStats {
                rays: (rings * columns) as u64,
                returns,
                ..SweepStats::default()
            },
            timings: SweepTimings::default(),
        }
    }
}

/// Columns cast together: a block's rays are ordered ring by ring, so that a packet holds one laser's
/// rays from neighbouring columns (a sixth of a degree apart on an HDL-32E), which meet nearly the same
/// nodes and triangles, rather than one column's lasers (degrees apart), which part after a few nodes.
const BLOCK_COLUMNS: usize = 8;

/// A block's rays and hits, ring-major (`rays[ring * width + k]` for the block's `k`-th column of
/// `width`), and its people, reused from block to block by each casting task.
#[derive(Default)]
struct BlockScratch {
    rays: Vec<Ray>,
    backgrounds: Vec<Option<Hit>>,
    hits: Vec<Option<Hit>>,
    /// Slots of the poses some column of the block can reach, in the people's order.
    people: Vec<usize>,
}

/// What casting a block reads: the sensor, the sweep's plan and poses, and a static sensor's kept rays.
struct ColumnCaster<'a> {
    lidar: &'a RotatingLidar,
    world: &'a World,
    settings: &'a ScanSettings,
    range: &'a RangeMeasurement,
    beams: &'a Beams,
    plan: &'a SweepPlan,
    poses: &'a SweepPoses<'a>,
    static_rays: Option<&'a StaticRays>,
}

impl ColumnCaster<'_> {
    /// Casts the plan's columns `columns` (neighbours in one pose window) into `out`, each column's
    /// outcomes one per laser in firing order.
    ///
    /// Every ray meets the people that any column of the block can reach, in the people's order. Those
    /// its own column cannot reach it cannot meet (a column's reach is decided exactly, see the module
    /// doc), so each ray's hit is the one its column alone would give, bit for bit.
    fn cast_block(
        &self,
        columns: std::ops::Range<usize>,
        out: &mut BlockRows,
        scratch: &mut BlockScratch,
    ) -> ColumnCounts {
        let (lidar, plan, poses) = (self.lidar, self.plan, self.poses);
        let lasers = lidar.lasers();
        let rings = lasers.len();
        let width = columns.len();
        let BlockScratch {
            rays,
            backgrounds,
            hits,
            people,
        } = scratch;
        people.clear();
        for c in columns.clone() {
            let column = &plan.columns[c];
            people.extend(poses.column_slots[c].iter().copied().filter(|&slot| {
                poses.posed(slot, self.world).reached_by(
                    &column.sensor_from_world,
                    column.heading,
                    plan.spread,
                )
            }));
        }
        // A window poses each person once, so ordering the slots by person orders the people.
        people.sort_unstable_by_key(|&slot| poses.slots[slot].request.person);
        people.dedup();
        let scene = CastScene::new(
            &self.world.statics,
            people
                .iter()
                .map(|&slot| &*poses.posed(slot, self.world).pose),
        );
        // Static and noiseless: `out` holds the background outcomes (see `cast`); only people can change
        // them.
        let known = self.static_rays.and_then(|s| s.outcomes.as_ref());
        if known.is_none() || scene.has_people() {
            rays.resize(rings * width, Ray::new(Vec3::ZERO, Vec3::X, 0.0));
            backgrounds.resize(rings * width, None);
            for (k, c) in columns.clone().enumerate() {
                for (i, laser) in lasers.iter().enumerate() {
                    let at = laser.ring as usize * width + k;
                    match self.static_rays {
                        Some(s) => {
                            rays[at] = s.rays[c * rings + i];
                            backgrounds[at] = s.background[c * rings + i];
                        }
                        None => rays[at] = self.beams.ray(c, &plan.columns[c], i),
                    }
                }
            }
            if self.static_rays.is_none() {
                scene.cast_background_each(rays, backgrounds);
            }
            if scene.has_people() {
                hits.clone_from(backgrounds);
                scene.cast_people_each(rays, hits);
            }
        }
        let cast = BlockCast {
            width,
            rays,
            backgrounds,
            // Without people the hits are the background's.
            hits: if scene.has_people() {
                hits
            } else {
                backgrounds
            },
            people_cast: scene.has_people(),
        };
        columns
            .enumerate()
            .map(|(k, c)| self.measure_column(c, k, &cast, known.is_some(), out))
            .fold(ColumnCounts::default(), ColumnCounts::merge)
    }

    /// Column `c` (the `k`-th of its block) into `out`, one outcome per laser, from the block's hits
    /// (`known`: `out` already holds the column's kept background outcomes).
    fn measure_column(
        &self,
        c: usize,
        k: usize,
        cast: &BlockCast,
        known: bool,
        out: &mut BlockRows,
    ) -> ColumnCounts {
        let (lidar, plan, range) = (self.lidar, self.plan, self.range);
        let column = &plan.columns[c];
        let lasers = lidar.lasers();
        let pose_t = plan.windows.pose_time(column.window);
        let mut counts = ColumnCounts {
            near_people: if column.reachable.is_empty() {
                0
            } else {
                lasers.len() as u64
            },
            max_pose_error: SimDuration::ZERO,
        };
        let mut note_pose_error = |laser: &Laser| {
            let t_fire = column.t_nanos + laser.firing_offset_nanos;
            counts.max_pose_error = counts.max_pose_error.max(t_fire.abs_diff(pose_t));
        };
        let at = |laser: &Laser| laser.ring as usize * cast.width + k;
        if known {
            if !cast.people_cast {
                return counts;
            }
            for (l, laser) in lasers.iter().enumerate() {
                let i = at(laser);
                match &cast.hits[i] {
                    Some(hit) if is_new_person_hit(hit, &cast.backgrounds[i]) => {
                        let mut outcome =
                            RayOutcome::unhit(self.beams.fire_time_s(c, l), laser.ring);
                        if measure(range, &mut outcome, hit, None, &cast.rays[i], column) {
                            note_pose_error(laser);
                        }
                        out.set(laser.ring, k, &outcome);
                    }
                    _ => {}
                }
            }
            return counts;
        }
        let settings = self.settings;
        let mut rng = range.stream(
            settings.seed,
            settings.sensor_index,
            plan.sweep,
            column.column as u64,
        );
        for (l, laser) in lasers.iter().enumerate() {
            let mut outcome = RayOutcome::unhit(self.beams.fire_time_s(c, l), laser.ring);
            let i = at(laser);
            if let Some(hit) = &cast.hits[i] {
                let draw = rng.as_mut().map(|rng| range.draw(rng));
                if measure(range, &mut outcome, hit, draw, &cast.rays[i], column)
                    && is_new_person_hit(hit, &cast.backgrounds[i])
                {
                    note_pose_error(laser);
                }
            }
            out.set(laser.ring, k, &outcome);
        }
        counts
    }
}

/// A block's rays and hits as [`ColumnCaster::cast_block`] cast them (see [`BlockScratch`]).
struct BlockCast<'s> {
    width: usize,
    rays: &'s [Ray],
    backgrounds: &'s [Option<Hit>],
    hits: &'s [Option<Hit>],
    /// Whether any person was cast on the block's rays.
    people_cast: bool,
}

/// Whether `hit` is on a person cast in this window, not the ray's kept background (which may hold people
/// standing still, whose pose is exact at every instant).
fn is_new_person_hit(hit: &Hit, background: &Option<Hit>) -> bool {
    hit.instance != 0 && background.is_none_or(|b| b.instance != hit.instance || b.t != hit.t)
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

#[cfg(test)]
mod tests {
    use super::*;
    use bodyscan_sim::geometry::wrap_angle;
    use rand::{Rng, SeedableRng};

    /// A wedge holds exactly the head angles within `asin(radius / distance) + spread` of the direction to
    /// the circle (away from the boundary, where rounding may go either way inside the spread's margin),
    /// and every head angle when the sensor is inside the circle.
    #[test]
    fn a_wedge_holds_the_head_angles_within_its_half_width() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        let sensor_from_world = Affine3A::from_rotation_translation(
            glam::Quat::from_rotation_z(0.7),
            Vec3::new(1.0, -2.0, -1.3),
        );
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..2_000 {
            let centre = Vec3::new(
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
                rng.random_range(0.0..2.0),
            );
            let radius = rng.random_range(0.2..1.5);
            let spread = rng.random_range(1e-4..0.1);
            let wedge = Wedge::new(&sensor_from_world, centre, radius, Spread::new(spread));
            let p = sensor_from_world.transform_point3(centre);
            let d = p.truncate().length();
            for _ in 0..50 {
                let head: f32 = rng.random_range(-4.0..4.0);
                if d <= radius {
                    assert!(wedge.contains(heading(head)));
                    continue;
                }
                let off = wrap_angle(p.y.atan2(p.x) - head).abs();
                let half_width = (radius / d).asin() + spread;
                if (off - half_width).abs() < 1e-5 {
                    continue;
                }
                assert_eq!(
                    wedge.contains(heading(head)),
                    off < half_width,
                    "head {head} rad, {off} rad off a circle of half-width {half_width} rad"
                );
                if off < half_width {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
        assert!(
            inside > 2_000 && outside > 50_000,
            "{inside} in, {outside} out"
        );
    }

    /// The per-window candidates hold every person a column's wedge holds, for a platform that drives,
    /// turns and passes people close by, while leaving out most of the others (or the test could not fail).
    #[test]
    fn a_window_keeps_everyone_its_columns_can_reach() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let spread = Spread::new(0.004);
        let (windows, per_window) = (40, 60);
        let (mut reached, mut kept, mut everyone) = (0, 0, 0);
        for trial in 0..20 {
            // 20 Hz spin, 5 ms windows; up to 3 m/s and 2 rad/s of turn.
            let speed = rng.random_range(0.0..3.0);
            let turn = rng.random_range(-2.0..2.0);
            let reach: Vec<Vec<(Vec3, f32)>> = (0..windows)
                .map(|_| {
                    (0..30)
                        .map(|_| {
                            let centre = Vec3::new(
                                rng.random_range(-8.0..8.0),
                                rng.random_range(-8.0..8.0),
                                rng.random_range(0.0..2.0),
                            );
                            (centre, rng.random_range(0.1..1.2))
                        })
                        .collect()
                })
                .collect();
            let columns: Vec<ColumnPlan> = (0..windows * per_window)
                .map(|k| {
                    let t = k as f64 * 5e-3 / per_window as f64;
                    let yaw = (turn * t + trial as f64) as f32;
                    let world_from_sensor = Affine3A::from_rotation_translation(
                        glam::Quat::from_rotation_z(yaw),
                        Vec3::new((speed * t) as f32 - 1.0, 0.3, 1.2),
                    );
                    let head = (std::f64::consts::TAU * 20.0 * t) as f32;
                    ColumnPlan {
                        column: k,
                        t_nanos: SimTime::from_nanos((t * 1e9) as u64),
                        world_from_sensor,
                        sensor_from_world: world_from_sensor.inverse(),
                        window: k / per_window,
                        heading: heading(wrap_angle(head)),
                        reachable: Vec::new(),
                    }
                })
                .collect();
            let candidates = window_candidates(&columns, &reach, spread, true);
            for (w, people) in reach.iter().enumerate() {
                everyone += people.len();
                kept += candidates[w].len();
                for column in columns.iter().filter(|c| c.window == w) {
                    for (i, &(centre, radius)) in people.iter().enumerate() {
                        let wedge = Wedge::new(&column.sensor_from_world, centre, radius, spread);
                        if wedge.contains(column.heading) {
                            reached += 1;
                            assert!(
                                candidates[w].contains(&i),
                                "trial {trial}, window {w}: person {i} at {centre} (r {radius} m) left out"
                            );
                        }
                    }
                }
            }
        }
        assert!(reached > 10_000, "{reached} column-person pairs reached");
        assert!(kept * 2 < everyone, "{kept} of {everyone} kept");
        // A tilted sensor's windows keep everyone.
        let tilted = [ColumnPlan {
            column: 0,
            t_nanos: SimTime::START,
            world_from_sensor: Affine3A::from_rotation_x(1.0),
            sensor_from_world: Affine3A::from_rotation_x(-1.0),
            window: 0,
            heading: heading(0.0),
            reachable: Vec::new(),
        }];
        let reach = vec![vec![(Vec3::new(-5.0, 0.0, 1.0), 0.5); 3]];
        assert_eq!(
            window_candidates(&tilted, &reach, spread, false),
            vec![vec![0, 1, 2]]
        );
    }
}
