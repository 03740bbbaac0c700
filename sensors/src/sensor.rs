//! Every sensor of a run as one closed set, and what each capture produces.
//!
//! A [`Sensor`] knows when its next capture starts ([`Sensor::next_capture`]) and makes it
//! ([`Sensor::capture`]): a LiDAR sweep with its people observations, a pan scan with its scan-line labels,
//! a camera frame with its 2D ground truth, or an IMU sample. The [`crate::Scheduler`] runs captures of all
//! sensors in time order; export turns each [`Capture`] into records. Captures are pure functions of the
//! scenario and seed: a sensor's state (noise streams, kept poses, the pan head's trajectory) advances only
//! through its own captures.
//!
//! Adding a sensor kind: its module (the model and its caster), a variant here and in [`Capture`], the
//! scenario keys that build it, and its records in export.

use bodyscan_human::Joint;
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{Person, PersonId, World};

use crate::camera::{CameraFrame, CameraRenderer, PersonAnnotation, PinholeCamera};
use crate::imu::{ImuSample, SegmentImu};
use crate::mount::SensorTrack;
use crate::observe::{observe_people, PersonObservation};
use crate::pan_sensor::{PanCapture, PanSensor, SwingCapture, TrackerUpdate};
use crate::rotating::RotatingLidar;
use crate::sweep::{LidarCaster, ScanSettings, Sweep};

/// One sensor of a run, with its capture state.
pub enum Sensor<'w> {
    /// A rotating multi-layer LiDAR or a planar scanner.
    Lidar(LidarSensor<'w>),
    /// A vertical scanner on a pan mount (seed 002's device), steered by ground truth or by its own
    /// tracking LiDAR.
    Pan(Box<PanSensor<'w>>),
    /// A pinhole colour or depth camera.
    Camera(CameraSensor<'w>),
    /// An IMU on a body segment.
    Imu(Box<ImuSensor<'w>>),
}

/// What one capture produced.
pub enum Capture<'w> {
    /// A LiDAR sweep.
    Sweep(SweepCapture<'w>),
    /// One vertical scan of a pan scanner.
    PanScan(PanCapture<'w>),
    /// All returns of one swing of a pan head, from one turn-back to the next.
    Swing(SwingCapture<'w>),
    /// A camera frame.
    Frame(FrameCapture<'w>),
    /// An IMU sample.
    Imu(ImuCapture<'w>),
}

impl<'w> Sensor<'w> {
    /// Start of the next capture, ns; `None` once the sensor has made all of its captures.
    pub fn next_capture(&self) -> Option<SimTime> {
        match self {
            Sensor::Lidar(s) => s.next_capture(),
            Sensor::Pan(s) => s.next_capture(),
            Sensor::Camera(s) => s.next_capture(),
            Sensor::Imu(s) => s.next_capture(),
        }
    }

    /// Makes the next capture, at [`Sensor::next_capture`]; usually one product, a pan scan also the swing
    /// it completes. Call only while `next_capture` is `Some`.
    pub fn capture(&mut self, world: &'w World) -> Vec<Capture<'w>> {
        match self {
            Sensor::Lidar(s) => vec![Capture::Sweep(s.capture(world))],
            Sensor::Pan(s) => s.capture(world),
            Sensor::Camera(s) => vec![Capture::Frame(s.capture())],
            Sensor::Imu(s) => vec![Capture::Imu(s.capture())],
        }
    }

    /// What is still held when the run ends early or completely (a pan head's unfinished swing).
    pub fn finish(&mut self) -> Vec<Capture<'w>> {
        match self {
            Sensor::Pan(s) => s.finish().into_iter().map(Capture::Swing).collect(),
            _ => Vec::new(),
        }
    }

    /// Captures a progress bar counts for the whole run: sweeps (a pan scanner's own scans and its
    /// tracking LiDAR's sweeps) and camera frames; IMU samples are too cheap to count.
    pub fn progress_units(&self) -> u64 {
        match self {
            Sensor::Lidar(s) => s.sweeps,
            Sensor::Pan(s) => s.progress_units(),
            Sensor::Camera(s) => s.frames,
            Sensor::Imu(_) => 0,
        }
    }
}

impl Capture<'_> {
    /// The capture's start time, ns (the log time of its records).
    pub fn t_start(&self) -> SimTime {
        match self {
            Capture::Sweep(c) => c.sweep.t_start,
            Capture::PanScan(c) => c.scan.t_start,
            Capture::Swing(c) => c.t_nanos,
            Capture::Frame(c) => c.frame.t_nanos,
            Capture::Imu(c) => c.sample.t_nanos,
        }
    }

    /// The capture's name for messages, e.g. `sweep 12 of hdl32e`.
    pub fn describe(&self) -> String {
        match self {
            Capture::Sweep(c) => format!("sweep {} of {}", c.sweep.index, c.sensor),
            Capture::PanScan(c) => format!("scan {} of {}", c.scan.index, c.sensor),
            Capture::Swing(c) => format!("a swing of {}", c.sensor),
            Capture::Frame(c) => format!("camera {} frame {}", c.sensor, c.frame.index),
            Capture::Imu(c) => format!("IMU {} sample at {} ns", c.sensor, c.sample.t_nanos),
        }
    }
}

/// A rotating LiDAR or planar scanner through a run.
pub struct LidarSensor<'w> {
    name: &'w str,
    lidar: &'w RotatingLidar,
    track: &'w SensorTrack,
    caster: LidarCaster<'w>,
    next: u64,
    sweeps: u64,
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

    /// The sensor's name.
    pub fn name(&self) -> &'w str {
        self.name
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

    fn capture(&mut self, world: &World) -> SweepCapture<'w> {
        let sweep = self.cast_next();
        self.observed(world, sweep, None)
    }
}

/// A camera through a run.
pub struct CameraSensor<'w> {
    name: &'w str,
    camera: &'w PinholeCamera,
    track: &'w SensorTrack,
    renderer: CameraRenderer<'w>,
    next: u64,
    frames: u64,
}

/// One camera frame and its 2D ground truth.
pub struct FrameCapture<'w> {
    /// Camera name (its body frame id; the optical frame is `<name>_optical`).
    pub sensor: &'w str,
    /// The camera.
    pub camera: &'w PinholeCamera,
    /// Its mount and platform motion.
    pub track: &'w SensorTrack,
    /// The rendered frame.
    pub frame: CameraFrame,
    /// Every person's annotation in this frame, in world order.
    pub people: Vec<PersonAnnotation>,
}

impl<'w> CameraSensor<'w> {
    /// `camera` named `name` on `track`, rendering the frames that start within `duration_nanos`.
    pub fn new(
        name: &'w str,
        camera: &'w PinholeCamera,
        track: &'w SensorTrack,
        world: &'w World,
        duration_nanos: SimDuration,
    ) -> CameraSensor<'w> {
        CameraSensor {
            name,
            camera,
            track,
            renderer: CameraRenderer::new(camera, track, world),
            next: 0,
            frames: camera.frames_in(duration_nanos),
        }
    }

    fn next_capture(&self) -> Option<SimTime> {
        (self.next < self.frames).then(|| self.camera.frame_start(self.next))
    }

    fn capture(&mut self) -> FrameCapture<'w> {
        let frame = self.renderer.render(self.next);
        let people = self.renderer.annotate(&frame);
        self.next += 1;
        FrameCapture {
            sensor: self.name,
            camera: self.camera,
            track: self.track,
            frame,
            people,
        }
    }
}

/// An IMU through a run.
pub struct ImuSensor<'w> {
    name: &'w str,
    person_id: PersonId,
    person: &'w Person,
    imu: SegmentImu,
    duration_nanos: SimDuration,
}

/// One IMU sample.
pub struct ImuCapture<'w> {
    /// IMU name (its frame id).
    pub sensor: &'w str,
    /// Id of the person wearing it.
    pub person_id: PersonId,
    /// The segment: the joint that turns it.
    pub segment: Joint,
    /// The sample.
    pub sample: ImuSample,
}

impl<'w> ImuSensor<'w> {
    /// `imu` named `name`, on its person of `world`, sampling up to and including `duration_nanos`.
    pub fn new(
        name: &'w str,
        imu: SegmentImu,
        world: &'w World,
        duration_nanos: SimDuration,
    ) -> ImuSensor<'w> {
        let person = &world.people[imu.person()];
        ImuSensor {
            name,
            person_id: person.id,
            person,
            imu,
            duration_nanos,
        }
    }

    fn next_capture(&self) -> Option<SimTime> {
        Some(self.imu.next_time()).filter(|&t| t <= SimTime::START + self.duration_nanos)
    }

    fn capture(&mut self) -> ImuCapture<'w> {
        ImuCapture {
            sensor: self.name,
            person_id: self.person_id,
            segment: self.imu.joint(),
            sample: self.imu.sample(self.person),
        }
    }
}
