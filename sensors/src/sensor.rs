//! Every sensor of a run as one closed set, and what each capture produces.
//!
//! A [`Sensor`] knows when its next capture starts ([`Sensor::next_capture`]) and makes it
//! ([`Sensor::capture`]): a LiDAR sweep with its people observations, a pan scan with its scan-line labels,
//! a camera frame with its 2D ground truth, or an IMU sample. The [`crate::Scheduler`] runs captures of all
//! sensors in time order; export turns each [`Capture`] into records. Captures are pure functions of the
//! scenario and seed: a sensor's state (noise streams, kept poses, the pan head's trajectory) advances only
//! through its own captures.
//!
//! This module is the registry of sensor kinds: each kind's run state lives beside its model
//! (`lidar_sensor`, `pan_sensor`, `camera::sensor`, `imu_sensor`). Adding a kind: its module, a variant
//! here and in [`Capture`] (with its [`CaptureTally`] and progress), the scenario keys that build it, and its
//! records in export.

use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::World;

use crate::camera::{CameraSensor, FrameCapture};
use crate::imu_sensor::{ImuCapture, ImuSensor};
use crate::lidar_sensor::{LidarSensor, SweepCapture};
use crate::pan_sensor::{PanCapture, PanOutput, PanSensor, SwingCapture};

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
            Sensor::Pan(s) => s
                .capture(world)
                .into_iter()
                .map(|out| match out {
                    PanOutput::TrackingSweep(c) => Capture::Sweep(c),
                    PanOutput::Scan(c) => Capture::PanScan(c),
                    PanOutput::Swing(c) => Capture::Swing(c),
                })
                .collect(),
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

    /// When the progress bar counts this capture: the simulated time reached after it. Sweeps, scans and
    /// camera frames count; swings and IMU samples (too cheap) do not.
    pub fn progress_time(&self) -> Option<SimTime> {
        match self {
            Capture::Sweep(c) => Some(c.sweep.t_end),
            Capture::PanScan(c) => Some(c.scan.t_end),
            Capture::Frame(c) => Some(c.frame.t_nanos),
            Capture::Swing(_) | Capture::Imu(_) => None,
        }
    }

    /// What the capture adds to a run's summary.
    pub fn tally(&self) -> CaptureTally {
        match self {
            Capture::Sweep(c) => {
                let sweep = &c.sweep;
                CaptureTally {
                    sweeps: 1,
                    rays: sweep.stats.rays,
                    returns: sweep.stats.returns,
                    person_points: sweep.points_per_person.iter().map(|&n| u64::from(n)).sum(),
                    max_pose_error: sweep.stats.max_pose_error_nanos,
                    ..CaptureTally::default()
                }
            }
            Capture::PanScan(c) => {
                let points = &c.scan.points;
                CaptureTally {
                    sweeps: 1,
                    rays: points.len() as u64,
                    returns: points.iter().filter(|p| p.range_m.is_finite()).count() as u64,
                    person_points: points.iter().filter(|p| p.instance != 0).count() as u64,
                    ..CaptureTally::default()
                }
            }
            Capture::Frame(_) => CaptureTally {
                camera_frames: 1,
                ..CaptureTally::default()
            },
            Capture::Imu(_) => CaptureTally {
                imu_samples: 1,
                ..CaptureTally::default()
            },
            Capture::Swing(_) => CaptureTally::default(),
        }
    }
}

/// Counts one capture adds to a run's summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CaptureTally {
    /// LiDAR sweeps and pan scans.
    pub sweeps: u64,
    /// Rays cast.
    pub rays: u64,
    /// Rays that returned a point.
    pub returns: u64,
    /// Points on people.
    pub person_points: u64,
    /// Largest |pose time − firing time| over rays that returned from a person.
    pub max_pose_error: SimDuration,
    /// Camera frames.
    pub camera_frames: u64,
    /// IMU samples.
    pub imu_samples: u64,
}
