//! A rotating LiDAR or planar scanner through a run: its sweeps in order, each cast and observed.

use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::World;

use crate::mount::SensorTrack;
use crate::observe::{observe_people, PersonObservation};
use crate::rotating::RotatingLidar;
use crate::sweep::{LidarCaster, ScanSettings, Sweep};

/// One tracking sweep's estimate against the truth.
#[derive(Clone, Copy, Debug)]
pub struct TrackerUpdate<'w> {
    /// The pan scanner the tracker steers.
    pub pan: &'w str,
    /// Horizontal distance from the estimate to the followed person's true position at the sweep's
    /// middle, metres; `None` when the tracker has no estimate (or no person is followed).
    pub error_m: Option<f32>,
}

/// A rotating LiDAR or planar scanner through a run.
pub struct LidarSensor<'w> {
    name: &'w str,
    lidar: &'w RotatingLidar,
    track: &'w SensorTrack,
    caster: LidarCaster<'w>,
    next: u64,
    pub(crate) sweeps: u64,
}

/// One sweep and who it saw.
pub struct SweepCapture<'w> {
    /// Sensor name (its frame id).
    pub sensor: &'w str,
    /// Its mount and platform motion.
    pub track: &'w SensorTrack,
    /// The sweep.
    pub sweep: Sweep,
    /// Every person in the world as this sweep sees them, in world order.
    pub seen: Vec<PersonObservation>,
    /// When the sweep fed a pan scanner's tracker: its estimate against the truth.
    pub tracking: Option<TrackerUpdate<'w>>,
}

impl<'w> LidarSensor<'w> {
    /// `lidar` named `name` on `track`, casting the sweeps that start within `duration_nanos`.
    pub fn new(
        name: &'w str,
        lidar: &'w RotatingLidar,
        track: &'w SensorTrack,
        world: &'w World,
        settings: ScanSettings,
        duration_nanos: SimDuration,
    ) -> LidarSensor<'w> {
        LidarSensor {
            name,
            lidar,
            track,
            caster: LidarCaster::new(lidar, track, world, settings),
            next: 0,
            sweeps: lidar.sweeps_in(duration_nanos),
        }
    }

    /// Its mount and platform motion.
    pub fn track(&self) -> &'w SensorTrack {
        self.track
    }

    /// Start of the next sweep, ns, if any is left.
    pub fn next_capture(&self) -> Option<SimTime> {
        (self.next < self.sweeps).then(|| self.lidar.sweep_start(self.next))
    }

    /// Sweeps in the run.
    pub fn sweeps_in_run(&self) -> u64 {
        self.sweeps
    }

    /// Casts the next sweep (no observations yet).
    pub(crate) fn cast_next(&mut self) -> Sweep {
        let sweep = self.caster.sweep(self.next);
        self.next += 1;
        sweep
    }

    /// The capture of `sweep`, with everyone observed.
    pub(crate) fn observed(
        &self,
        world: &World,
        sweep: Sweep,
        tracking: Option<TrackerUpdate<'w>>,
    ) -> SweepCapture<'w> {
        let seen = observe_people(self.lidar, self.track, world, &sweep);
        SweepCapture {
            sensor: self.name,
            track: self.track,
            sweep,
            seen,
            tracking,
        }
    }

    /// Casts and observes the next sweep.
    pub(crate) fn capture(&mut self, world: &World) -> SweepCapture<'w> {
        let sweep = self.cast_next();
        self.observed(world, sweep, None)
    }
}
