//! Seed 002's device through a run: the pan head's drive and control, its vertical scanner's scans, the
//! swings they form, and — when the head follows the tracker — the horizontal tracking LiDAR and the hip
//! tracker, as one composite sensor.
//!
//! The head is steered by Algorithm 1 ([`PanControl::Swing`]) on a target: the followed person's true
//! position, or the tracker's latest estimate *known* at each instant (an estimate becomes known at the
//! end of the tracking scan it came from). So the tracking LiDAR's sweeps and the pan scans interleave in
//! time order inside this one sensor, and the head's trajectory is a pure function of what came before.

use glam::Vec3;

use bodyscan_estimators::{HipTracker, HipTrackerSettings, ScanReturn};
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{CastScene, PersonId, World};

use crate::lidar_sensor::{LidarSensor, SweepCapture, TrackerUpdate};
use crate::mount::SensorTrack;
use crate::pan::{PanControl, PanTarget, PanTrajectory, PAN_STEP_NANOS};
use crate::pan_scanner::{PanPoint, PanScan, PanScanCaster, PanScanner, PanScannerSettings};
use crate::sweep::Sweep;

/// How a pan head is aimed.
pub struct PanAim<'w> {
    /// The control law (fixed or Algorithm 1's swing).
    pub control: PanControl,
    /// Pan angle at t = 0, radians.
    pub start_rad: f32,
    /// The followed person (index into `World::people`): the target with ground-truth steering, what the
    /// tracker is scored against with tracker steering.
    pub person: Option<usize>,
    /// How often the controller reads its target, ns.
    pub target_period_nanos: SimDuration,
    /// Steer by the hip tracker on this planar LiDAR instead of the true position.
    pub tracker_lidar: Option<LidarSensor<'w>>,
}

/// The pan scanner, its head and (optionally) its tracker through a run.
pub struct PanSensor<'w> {
    name: &'w str,
    device: &'w PanScanner,
    track: &'w SensorTrack,
    control: PanControl,
    person: Option<usize>,
    target_period_nanos: SimDuration,
    trajectory: PanTrajectory,
    caster: PanScanCaster<'w>,
    tracker: Option<TrackerFeed<'w>>,
    swing: Swing,
    next: u64,
    scans: u64,
}

/// The hip tracker on its planar LiDAR, and what it has estimated so far.
struct TrackerFeed<'w> {
    lidar: LidarSensor<'w>,
    tracker: HipTracker,
    /// Estimates of the hip centre (world frame, floor height), each with the time it became known (the
    /// end of the scan it came from).
    estimates: Vec<(SimTime, Option<Vec3>)>,
    /// The empty room's range along each tracking ray, kept while the LiDAR is static.
    background: Option<Vec<f32>>,
}

/// The swing being gathered: its returns, its direction of turn (+1, −1, 0 = not yet known) and the
/// start of its latest scan.
#[derive(Default)]
struct Swing {
    points: Vec<PanPoint>,
    direction: f32,
    t_nanos: SimTime,
}

/// Who one scan line crossed.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanLineObservation {
    /// Index into `World::people`.
    pub person: usize,
    /// Person id (the `instance` of their points).
    pub id: PersonId,
    /// Posture at the scan's middle.
    pub posture: &'static str,
    /// Points on them per path: index 0 direct, then each mirror in profile order.
    pub points_by_mirror: Vec<u32>,
    /// Horizontal distance from the pan axis to the person's position point at the scan's middle, metres.
    pub distance_m: f32,
    /// Bearing of that point in the device frame, radians counter-clockwise from +x.
    pub bearing_rad: f32,
}

/// One scan and who it crossed.
pub struct PanCapture<'w> {
    /// Device name (the device frame's id; the scanner's frame is `<name>_scanner`).
    pub sensor: &'w str,
    /// The device.
    pub device: &'w PanScanner,
    /// Its mount and platform motion.
    pub track: &'w SensorTrack,
    /// The scan.
    pub scan: PanScan,
    /// Everyone with points on the scan line, in world order.
    pub crossed: Vec<ScanLineObservation>,
}

/// What one capture of the device produced.
pub enum PanOutput<'w> {
    /// A sweep of the tracking LiDAR (fed to the tracker).
    TrackingSweep(SweepCapture<'w>),
    /// A vertical scan.
    Scan(PanCapture<'w>),
    /// A finished swing.
    Swing(SwingCapture<'w>),
}

/// All returns of one swing.
pub struct SwingCapture<'w> {
    /// Device name.
    pub sensor: &'w str,
    /// Start of the swing's last scan, ns.
    pub t_nanos: SimTime,
    /// The returns, device frame, in scan and step order.
    pub points: Vec<PanPoint>,
}

impl<'w> PanSensor<'w> {
    /// The device named `name` on `track`, aimed by `aim`, scanning within `duration_nanos`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &'w str,
        device: &'w PanScanner,
        track: &'w SensorTrack,
        world: &'w World,
        settings: PanScannerSettings,
        aim: PanAim<'w>,
        duration_nanos: SimDuration,
    ) -> PanSensor<'w> {
        PanSensor {
            name,
            device,
            track,
            control: aim.control,
            person: aim.person,
            target_period_nanos: aim.target_period_nanos,
            trajectory: PanTrajectory::new(device.pan_limits(), aim.control, aim.start_rad),
            caster: PanScanCaster::new(device, track, world, settings),
            tracker: aim.tracker_lidar.map(|lidar| TrackerFeed {
                lidar,
                tracker: HipTracker::new(HipTrackerSettings::default()),
                estimates: Vec::new(),
                background: None,
            }),
            swing: Swing::default(),
            next: 0,
            scans: device.scans_in(duration_nanos),
        }
    }

    /// Start of the next capture (a tracking sweep or a scan), ns.
    pub fn next_capture(&self) -> Option<SimTime> {
        let scan = (self.next < self.scans).then(|| self.device.scan_start(self.next));
        let sweep = self.tracker.as_ref().and_then(|f| f.lidar.next_capture());
        scan.into_iter().chain(sweep).min()
    }

    /// Scans plus tracking sweeps in the run.
    pub fn progress_units(&self) -> u64 {
        self.scans + self.tracker.as_ref().map_or(0, |f| f.lidar.sweeps_in_run())
    }

    /// The next capture: a tracking sweep (first, at equal times: its estimate may steer the scan), or a
    /// scan and the swing it completes (and, with the last scan, the swing in progress).
    pub fn capture(&mut self, world: &'w World) -> Vec<PanOutput<'w>> {
        let t_scan = (self.next < self.scans).then(|| self.device.scan_start(self.next));
        if let Some(feed) = self.tracker.as_mut() {
            if let Some(t_sweep) = feed.lidar.next_capture() {
                if t_scan.is_none_or(|t| t_sweep <= t) {
                    let capture = feed.track(world, self.name, self.person);
                    return vec![PanOutput::TrackingSweep(capture)];
                }
            }
        }
        let k = self.next;
        self.next += 1;
        let scan = self.scan(world, k);
        let crossed = self.crossed(world, &scan);
        let mut out = Vec::new();
        let done = self.gather_swing(&scan);
        out.push(PanOutput::Scan(PanCapture {
            sensor: self.name,
            device: self.device,
            track: self.track,
            scan,
            crossed,
        }));
        out.extend(done.map(PanOutput::Swing));
        if self.next == self.scans {
            out.extend(self.finish().map(PanOutput::Swing));
        }
        out
    }

    /// The swing in progress, if it has any returns.
    pub fn finish(&mut self) -> Option<SwingCapture<'w>> {
        (!self.swing.points.is_empty()).then(|| SwingCapture {
            sensor: self.name,
            t_nanos: self.swing.t_nanos,
            points: std::mem::take(&mut self.swing.points),
        })
    }

    /// Runs the head up to the end of scan `k` (following the target known at each instant) and casts it.
    fn scan(&mut self, world: &World, k: u64) -> PanScan {
        let last = self.device.step_time(k, self.device.steps() - 1);
        let estimates = self.tracker.as_ref().map(|f| &f.estimates);
        let (person, track) = (self.person, self.track);
        self.trajectory
            .advance_to(last + PAN_STEP_NANOS, self.target_period_nanos, |t| {
                let target_world = match estimates {
                    Some(estimates) => {
                        let known = estimates.partition_point(|&(at, _)| at <= t);
                        estimates[..known].last()?.1?
                    }
                    None => world.people[person?].state_at(t).position,
                };
                let p = track
                    .world_from_sensor(t)
                    .inverse()
                    .transform_point3(target_world);
                Some(PanTarget {
                    bearing_rad: p.y.atan2(p.x),
                    distance_m: p.truncate().length(),
                })
            });
        self.caster.scan(k, &self.trajectory)
    }

    /// Who the scan line crossed, with their posture and place at the scan's middle.
    fn crossed(&self, world: &World, scan: &PanScan) -> Vec<ScanLineObservation> {
        let t_mid = scan.t_start + (scan.t_end - scan.t_start) / 2;
        let device_from_world = self.track.world_from_sensor(t_mid).inverse();
        scan.points_per_person
            .iter()
            .enumerate()
            .filter(|(_, counts)| counts.iter().sum::<u32>() > 0)
            .map(|(i, counts)| {
                let person = &world.people[i];
                let state = person.state_at(t_mid);
                let local = device_from_world.transform_point3(state.position);
                ScanLineObservation {
                    person: i,
                    id: person.id,
                    posture: state.posture.name(),
                    points_by_mirror: counts.clone(),
                    distance_m: local.truncate().length(),
                    bearing_rad: local.y.atan2(local.x),
                }
            })
            .collect()
    }

    /// Adds the scan's returns to the swing; a swing ends where the head turns back (a fixed head has no
    /// swings). Returns the swing the scan ended.
    fn gather_swing(&mut self, scan: &PanScan) -> Option<SwingCapture<'w>> {
        if !matches!(self.control, PanControl::Swing { .. }) {
            return None;
        }
        let turn = scan.pan_span_rad.1 - scan.pan_span_rad.0;
        let direction = if turn.abs() < 1e-6 {
            0.0
        } else {
            turn.signum()
        };
        let turned_back = self.swing.direction != 0.0 && direction != self.swing.direction;
        let ended = if direction != 0.0 && turned_back {
            self.finish()
        } else {
            None
        };
        let swing = &mut self.swing;
        if direction != 0.0 {
            swing.direction = direction;
        }
        swing
            .points
            .extend(scan.points.iter().filter(|p| p.position.x.is_finite()));
        swing.t_nanos = scan.t_start;
        ended
    }
}

impl<'w> TrackerFeed<'w> {
    /// Casts the tracking LiDAR's next sweep, feeds it to the tracker and scores the estimate against the
    /// followed person's true position.
    fn track(&mut self, world: &World, pan: &'w str, person: Option<usize>) -> SweepCapture<'w> {
        let sweep = self.lidar.cast_next();
        let track = self.lidar.track();
        // The background scan "captured in advance": the same rays against the static world alone.
        if self.background.is_none() || !track.is_static() {
            self.background = Some(empty_room_ranges(world, &sweep));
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
        let world_from_sensor = track.world_from_sensor(t_mid);
        let estimate = self.tracker.update(&scan).map(|c| {
            let w = world_from_sensor.transform_point3(c.extend(0.0));
            Vec3::new(w.x, w.y, 0.0)
        });
        self.estimates.push((sweep.t_end, estimate));
        let error_m = estimate.zip(person).map(|(e, i)| {
            let truth = world.people[i].state_at(t_mid).position;
            (e - truth).truncate().length()
        });
        self.lidar
            .observed(world, sweep, Some(TrackerUpdate { pan, error_m }))
    }
}

/// The range to the static world along each of the sweep's rays (+∞ where it meets nothing), ring-major.
fn empty_room_ranges(world: &World, sweep: &Sweep) -> Vec<f32> {
    let empty_room = CastScene::new(&world.statics, std::iter::empty());
    sweep
        .rays
        .iter()
        .map(|r| empty_room.cast(r).map_or(f32::INFINITY, |h| h.t))
        .collect()
}
