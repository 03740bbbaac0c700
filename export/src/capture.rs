//! From sensor products to records: what each [`Capture`] of a run writes.
//!
//! | capture | records |
//! |---|---|
//! | LiDAR sweep | `/tf` (`world → platform → <sensor>`; in the ros2 profile the mount on `/tf_static`), `/sensors/<sensor>/points`, a planar scanner's `/sensors/<sensor>/scan`, `/labels/people`, and `/scene` on the scene sensor's sweeps |
//! | pan scan | `/tf` (… `→ <pan> → <pan>_scanner` at the scan's middle pan), `/sensors/<pan>/points`, `/sensors/<pan>/scan`, `/sensors/<pan>/scan_labels` |
//! | swing | `/sensors/<pan>/swing` |
//! | camera frame | `/tf` (… `→ <cam> → <cam>_optical`), calibration, the chosen image streams, annotations and labels; its COCO entry and, if asked, image files |
//! | IMU sample | `/sensors/<imu>/imu` |
//!
//! Records of one capture are written in the order of this table's rows, so the same captures give the
//! same file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use bodyscan_human::Joint;
use bodyscan_sensors::camera::{body_from_optical, DepthKind};
use bodyscan_sensors::{
    Capture, FrameCapture, PanCapture, PanScanner, PersonObservation, SensorTrack, SweepCapture,
    SwingCapture,
};
use bodyscan_sim::time::SimTime;
use bodyscan_sim::world::World;

use crate::camera::{CameraLabels, CameraStream, CocoDataset};
use crate::pan::PanCloud;
use crate::recorder::{
    CameraCalibrationRecord, CameraImage, FrameTransformRecord, LaserScanRecord, PersonGeometry,
    Recorder, RecordingSummary, WORLD_FRAME,
};
use crate::ros2::Profile;
use crate::{image, ExportError, ImuMessage, PeopleLabels, ScanLineLabels, ScanLinePerson};

/// Frame of the platform that carries the sensors.
pub const PLATFORM_FRAME: &str = "platform";

/// What a run writes besides each capture's own records.
#[derive(Clone, Debug, Default)]
pub struct CaptureOptions {
    /// The LiDAR whose sweeps also publish `/scene` (skeletons and boxes); `None` = no `/scene`.
    pub scene_sensor: Option<String>,
    /// The image streams of each camera, by camera name.
    pub camera_streams: BTreeMap<String, Vec<CameraStream>>,
    /// Also write each camera frame as PNG / EXR files in `OUT_frames/<camera>/`.
    pub camera_files: bool,
    /// Minimum and maximum range of each planar scanner and pan scanner, metres, by sensor name (the ros2
    /// profile's `LaserScan` states them; absent = 0 and +∞).
    pub scan_range_limits_m: BTreeMap<String, (f32, f32)>,
    /// Each IMU's per-sample noise, by IMU name (the ros2 profile's `Imu` states it; absent = unknown).
    pub imu_covariances: BTreeMap<String, crate::ImuCovariance>,
}

/// Writes the captures of one run to its MCAP file (and a camera run's COCO dataset and image files).
pub struct CaptureWriter<'w> {
    recorder: Recorder,
    world: &'w World,
    options: CaptureOptions,
    /// `OUT.coco.json`, when the run has cameras.
    coco: Option<(PathBuf, CocoDataset)>,
    /// `OUT_frames/`, when image files are asked for, and how the COCO file names it.
    frames_dir: Option<PathBuf>,
    frames_rel: String,
}

impl<'w> CaptureWriter<'w> {
    /// A writer into `recorder` for the people of `world`. With cameras, their COCO dataset goes to
    /// `OUT.coco.json` beside the recording and, with `camera_files`, the frames folder is made now.
    pub fn new(
        recorder: Recorder,
        world: &'w World,
        options: CaptureOptions,
    ) -> Result<CaptureWriter<'w>, ExportError> {
        let output = recorder.path().to_path_buf();
        let stem = output
            .file_stem()
            .map_or_else(|| "run".to_string(), |s| s.to_string_lossy().into_owned());
        let folder = output.parent().unwrap_or(Path::new(""));
        let frames_rel = format!("{stem}_frames");
        // Files beside a stream output (`/dev/null.coco.json`) would land in /dev or beside a FIFO:
        // a stream gets the MCAP only.
        let has_cameras =
            !options.camera_streams.is_empty() && recorder.output_kind() == crate::OutputKind::File;
        let frames_dir = (options.camera_files && has_cameras).then(|| folder.join(&frames_rel));
        if let Some(dir) = &frames_dir {
            for camera in options.camera_streams.keys() {
                let d = dir.join(camera);
                std::fs::create_dir_all(&d)
                    .map_err(|e| ExportError::io(&d, "create the frames folder", e))?;
            }
        }
        Ok(CaptureWriter {
            recorder,
            world,
            coco: has_cameras.then(|| {
                (
                    folder.join(format!("{stem}.coco.json")),
                    CocoDataset::default(),
                )
            }),
            options,
            frames_dir,
            frames_rel,
        })
    }

    /// Writes the records of one capture.
    pub fn write(&mut self, capture: &Capture) -> Result<(), ExportError> {
        match capture {
            Capture::Sweep(c) => self.write_sweep(c),
            Capture::PanScan(c) => self.write_pan_scan(c),
            Capture::Swing(c) => self.write_swing(c),
            Capture::Frame(c) => self.write_frame(c),
            Capture::Imu(c) => self.recorder.log_imu_with_covariance(
                &ImuMessage::new(c),
                self.options
                    .imu_covariances
                    .get(c.sensor)
                    .unwrap_or(&crate::ImuCovariance::default()),
            ),
        }
    }

    /// Writes the COCO dataset (when the run had cameras) and finishes the recording.
    pub fn finish(self) -> Result<RecordingSummary, ExportError> {
        if let Some((path, coco)) = &self.coco {
            coco.write(path)?;
        }
        self.recorder.finish()
    }

    fn write_sweep(&mut self, c: &SweepCapture) -> Result<(), ExportError> {
        let sweep = &c.sweep;
        let t = sweep.t_start;
        log_mount(&mut self.recorder, c.track, c.sensor, t, None)?;
        self.recorder.log_organised_cloud(
            c.sensor,
            c.sensor,
            t.as_nanos(),
            sweep.rings,
            &sweep.points,
        )?;
        if sweep.rings == 1 {
            // A planar scanner: its scan line too, as Foxglove and ROS tools expect one.
            let ranges: Vec<f32> = sweep.points.iter().map(|p| p.range_m).collect();
            let intensities: Vec<f32> = sweep.points.iter().map(|p| p.intensity).collect();
            self.recorder.log_laser_scan(
                c.sensor,
                c.sensor,
                t.as_nanos(),
                &LaserScanRecord {
                    angle_span_rad: sweep.angle_span_rad,
                    ranges_m: &ranges,
                    intensities: &intensities,
                    time_increment_s: time_increment(sweep.points.iter().map(|p| p.time_s)),
                    scan_time_s: (sweep.t_end - sweep.t_start).as_secs_f64() as f32,
                    range_limits_m: self.range_limits(c.sensor),
                },
            )?;
        }
        self.recorder
            .log_people(t.as_nanos(), &PeopleLabels::new(self.world, c))?;
        if self.options.scene_sensor.as_deref() == Some(c.sensor) {
            self.write_scene(t, &c.seen)?;
        }
        Ok(())
    }

    /// `/scene`: each person's skeleton and a box around them, as the sweep saw them.
    fn write_scene(&mut self, t: SimTime, seen: &[PersonObservation]) -> Result<(), ExportError> {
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
                let stature = self.world.people[o.person].body.phenotype.stature_m;
                let (size, centre) = body_box(o, stature);
                PersonGeometry {
                    id: o.id.get(),
                    joints,
                    bones: &bones,
                    box_center: centre,
                    box_size: size,
                    yaw_rad: o.state.yaw_rad,
                }
            })
            .collect();
        self.recorder.log_scene(t.as_nanos(), &geometry)
    }

    /// A scanner's range limits for `LaserScan`, metres.
    fn range_limits(&self, sensor: &str) -> (f32, f32) {
        self.options
            .scan_range_limits_m
            .get(sensor)
            .copied()
            .unwrap_or((0.0, f32::INFINITY))
    }

    fn write_pan_scan(&mut self, c: &PanCapture) -> Result<(), ExportError> {
        let (scan, device, name) = (&c.scan, c.device, c.sensor);
        let t = scan.t_start;
        let middle_pan = 0.5 * (scan.pan_span_rad.0 + scan.pan_span_rad.1);
        let scanner_frame = format!("{name}_scanner");
        log_mount(
            &mut self.recorder,
            c.track,
            name,
            t,
            Some(Turned {
                frame: &scanner_frame,
                rotation: Quat::from_rotation_z(middle_pan) * PanScanner::head_from_scanner(),
                fixed: false,
            }),
        )?;
        self.recorder
            .log_pan_points(name, PanCloud::Scan, name, t.as_nanos(), &scan.points)?;
        // The raw scan line as the scanner reports it: path lengths, folds not undone (in the scanner frame
        // at the scan's middle pan).
        let ranges: Vec<f32> = scan.points.iter().map(|p| p.range_m).collect();
        let intensities: Vec<f32> = scan.points.iter().map(|p| p.intensity).collect();
        self.recorder.log_laser_scan(
            name,
            &scanner_frame,
            t.as_nanos(),
            &LaserScanRecord {
                angle_span_rad: (
                    device.step_angle_rad(0),
                    device.step_angle_rad(device.steps() - 1),
                ),
                ranges_m: &ranges,
                intensities: &intensities,
                time_increment_s: time_increment(scan.points.iter().map(|p| p.time_s)),
                scan_time_s: (scan.t_end - scan.t_start).as_secs_f64() as f32,
                range_limits_m: self.range_limits(name),
            },
        )?;
        self.recorder.log_scan_labels(
            t.as_nanos(),
            &ScanLineLabels {
                sensor: name.to_string(),
                scan: scan.index,
                t_start_ns: scan.t_start.as_nanos(),
                t_end_ns: scan.t_end.as_nanos(),
                pan_start_rad: scan.pan_span_rad.0,
                pan_end_rad: scan.pan_span_rad.1,
                mirrors: device
                    .profile()
                    .mirrors
                    .iter()
                    .map(|m| m.name.clone())
                    .collect(),
                people: c.crossed.iter().map(ScanLinePerson::from).collect(),
            },
        )
    }

    fn write_swing(&mut self, c: &SwingCapture) -> Result<(), ExportError> {
        self.recorder.log_pan_points(
            c.sensor,
            PanCloud::Swing,
            c.sensor,
            c.t_nanos.as_nanos(),
            &c.points,
        )
    }

    fn write_frame(&mut self, c: &FrameCapture) -> Result<(), ExportError> {
        let (frame, camera, name) = (&c.frame, c.camera, c.sensor);
        let t = frame.t_nanos;
        let streams = self
            .options
            .camera_streams
            .get(name)
            .map_or(&[][..], Vec::as_slice);
        let labels = CameraLabels::new(c);
        let optical = format!("{name}_optical");
        log_mount(
            &mut self.recorder,
            c.track,
            name,
            t,
            Some(Turned {
                frame: &optical,
                rotation: body_from_optical(),
                fixed: true,
            }),
        )?;
        let k = camera.intrinsics();
        self.recorder.log_camera_calibration(
            name,
            &optical,
            t.as_nanos(),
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
        let depth_mm: Vec<u16> = match camera.profile().depth_kind() {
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
        for &stream in streams {
            let image = match stream {
                CameraStream::Image => CameraImage::Rgb8(&frame.rgb),
                CameraStream::Depth if !depth_mm.is_empty() => CameraImage::Mono16(&depth_mm),
                CameraStream::Depth => CameraImage::Depth32F(&frame.depth_m),
                CameraStream::Instance => CameraImage::Mono16(&frame.instance),
                CameraStream::Part => CameraImage::Mono16(&frame.part),
                CameraStream::Normals => continue,
            };
            self.recorder.log_camera_image(
                name,
                stream.name(),
                &optical,
                t.as_nanos(),
                size,
                image,
            )?;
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
            self.recorder.log_camera_image(
                name,
                CameraStream::Normals.name(),
                &optical,
                t.as_nanos(),
                size,
                CameraImage::Rgb8(&rgb),
            )?;
        }
        self.recorder.log_image_annotations(t.as_nanos(), &labels)?;
        self.recorder.log_camera_labels(t.as_nanos(), &labels)?;
        let rgb_name = format!("{}/{name}/{:06}_rgb.png", self.frames_rel, frame.index);
        if let Some(dir) = &self.frames_dir {
            write_frame_files(&dir.join(name), streams, c)?;
        }
        if let Some((_, coco)) = self.coco.as_mut() {
            coco.add_frame(&rgb_name, frame.width, frame.height, &labels);
        }
        Ok(())
    }
}

/// A frame below a sensor's that shares its origin and is only turned: a pan scanner's scanner frame (which
/// turns with the pan), a camera's optical frame (fixed).
struct Turned<'a> {
    frame: &'a str,
    /// `sensor_from_frame`.
    rotation: Quat,
    /// Whether it never changes (a static transform in the ros2 profile).
    fixed: bool,
}

/// `world → platform → <sensor>` at `t` on `/tf`, and below the sensor the `turned` frame if given. In the
/// ros2 profile what never changes (the mount, a fixed turned frame) goes to `/tf_static` instead, once.
fn log_mount(
    recorder: &mut Recorder,
    track: &SensorTrack,
    sensor: &str,
    t: SimTime,
    turned: Option<Turned>,
) -> Result<(), ExportError> {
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
    let turned = turned.map(|f| {
        let record = FrameTransformRecord {
            parent: sensor,
            child: f.frame,
            translation: Vec3::ZERO,
            rotation: f.rotation,
        };
        (record, f.fixed)
    });
    if recorder.profile() == Profile::Foxglove {
        transforms.extend(turned.map(|(record, _)| record));
        return recorder.log_transforms(t.as_nanos(), &transforms);
    }
    // The platform moves, its mount does not: `platform → sensor` (and a fixed turned frame) are static.
    let mut fixed = transforms.split_off(1);
    match turned {
        Some((record, true)) => fixed.push(record),
        Some((record, false)) => transforms.push(record),
        None => {}
    }
    recorder.log_static_transforms(t.as_nanos(), &fixed)?;
    recorder.log_transforms(t.as_nanos(), &transforms)
}

/// Seconds from one measurement of a scan line to the next, from the measurements' times (seconds since the
/// scan's start); 0 for a single measurement.
fn time_increment(times: impl ExactSizeIterator<Item = f32> + Clone) -> f32 {
    let n = times.len();
    match (times.clone().next(), times.last()) {
        (Some(first), Some(last)) if n > 1 => (last - first) / (n - 1) as f32,
        _ => 0.0,
    }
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

/// `DIR/<frame>_rgb.png`, `_depth.exr`, `_instance.png`, `_part.png`, `_normals.exr` for the camera's
/// streams.
fn write_frame_files(
    dir: &Path,
    streams: &[CameraStream],
    c: &FrameCapture,
) -> Result<(), ExportError> {
    let frame = &c.frame;
    let (w, h) = (frame.width, frame.height);
    let file = |suffix: &str| dir.join(format!("{:06}_{suffix}", frame.index));
    for stream in streams {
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
