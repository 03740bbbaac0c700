//! Reading a `bodyscan run` recording back for scoring estimators: each LiDAR sweep's people labels,
//! per person the points of that sweep that carry their instance id, and the sensor's pose then; and
//! every IMU's samples; every pan scanner's scan lines, each with its labels and its people's points.

use std::collections::BTreeMap;

use glam::{Affine3A, DAffine3, DQuat, DVec3, Vec3};

use crate::labels::PeopleLabels;
use crate::mcap_read::{decode, for_each_message, parse_json};
use crate::pan::ScanLineLabels;
use crate::{ExportError, ImuMessage};

/// One sweep of one LiDAR: its labels, each labelled person's points and the rest (sensor frame,
/// metres).
#[derive(Clone, Debug, PartialEq)]
pub struct PeopleSweep {
    /// `/labels/people` of the sweep.
    pub labels: PeopleLabels,
    /// Points by person id (the points' `instance`), in the cloud's order.
    pub points: BTreeMap<u32, Vec<Vec3>>,
    /// The points on no person (`instance` 0: floor, walls, props), in the cloud's order; empty unless
    /// read with [`Background::Keep`].
    pub background: Vec<Vec3>,
    /// `world_from_sensor` when the sweep's cloud was written: the chain `world → … → <sensor>` of the
    /// latest `/tf` transforms before it.
    pub world_from_sensor: Affine3A,
}

/// Whether [`read_people_sweeps`] keeps each sweep's background points: most estimators need only the
/// people's, and a long recording's background is most of its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Background {
    /// Keep them in [`PeopleSweep::background`].
    Keep,
    /// Leave [`PeopleSweep::background`] empty.
    Skip,
}

/// Every LiDAR's sweeps that have people labels, by sensor name, in sweep order. A cloud is matched to
/// the labels of the same sensor and sweep index (the k-th cloud on `/sensors/<name>/points` is sweep k).
pub fn read_people_sweeps(
    path: &std::path::Path,
    background: Background,
) -> Result<BTreeMap<String, Vec<PeopleSweep>>, ExportError> {
    let mut clouds: BTreeMap<String, Vec<SplitCloud>> = BTreeMap::new();
    let mut labels: BTreeMap<String, BTreeMap<u64, PeopleLabels>> = BTreeMap::new();
    let mut frames = FrameTree::default();
    for_each_message(path, |message| {
        let topic = message.channel.topic.as_str();
        if let Some(sensor) = topic
            .strip_prefix("/sensors/")
            .and_then(|t| t.strip_suffix("/points"))
        {
            let cloud: foxglove::messages::PointCloud = decode(path, message)?;
            let mut split = points_by_instance(&cloud, background)
                .map_err(|m| ExportError::invalid(path, m))?;
            let pose = frames.world_from(sensor).ok_or_else(|| {
                ExportError::invalid(
                    path,
                    format!("no /tf chain from `world` to `{sensor}` before its cloud on {topic}"),
                )
            })?;
            split.world_from_sensor =
                Affine3A::from_mat3_translation(pose.matrix3.as_mat3(), pose.translation.as_vec3());
            clouds.entry(sensor.to_string()).or_default().push(split);
        } else if topic == crate::recorder::TF_TOPIC {
            frames.take(&decode(path, message)?);
        } else if topic == crate::recorder::PEOPLE_TOPIC {
            let l: PeopleLabels = parse_json(path, message)?;
            labels
                .entry(l.sensor.clone())
                .or_default()
                .insert(l.sweep, l);
        }
        Ok::<_, ExportError>(())
    })?;
    Ok(clouds
        .into_iter()
        .filter_map(|(sensor, sweeps)| {
            let mut by_sweep = labels.remove(&sensor)?;
            let sweeps = sweeps
                .into_iter()
                .enumerate()
                .filter_map(|(k, points)| {
                    by_sweep.remove(&(k as u64)).map(|labels| PeopleSweep {
                        labels,
                        points: points.people,
                        background: points.background,
                        world_from_sensor: points.world_from_sensor,
                    })
                })
                .collect();
            Some((sensor, sweeps))
        })
        .collect())
}

/// A cloud's points split by `instance`: the people's, by id, and the rest; and where its sensor was.
struct SplitCloud {
    people: BTreeMap<u32, Vec<Vec3>>,
    background: Vec<Vec3>,
    world_from_sensor: Affine3A,
}

/// The latest `/tf` transform of each child frame, as a reader meets them in the file: each child's parent
/// and `parent_from_child`, in double precision so that long chains lose nothing.
#[derive(Default)]
pub(crate) struct FrameTree {
    parents: BTreeMap<String, (String, DAffine3)>,
}

impl FrameTree {
    /// Takes one `/tf` message: each transform replaces its child's last.
    pub(crate) fn take(&mut self, message: &foxglove::messages::FrameTransforms) {
        for t in &message.transforms {
            let p = t.translation.unwrap_or_default();
            let q = t.rotation.unwrap_or_default();
            self.insert(
                &t.child_frame_id,
                &t.parent_frame_id,
                DAffine3::from_rotation_translation(
                    DQuat::from_xyzw(q.x, q.y, q.z, q.w).normalize(),
                    DVec3::new(p.x, p.y, p.z),
                ),
            );
        }
    }

    fn insert(&mut self, child: &str, parent: &str, parent_from_child: DAffine3) {
        self.parents
            .insert(child.to_string(), (parent.to_string(), parent_from_child));
    }

    /// `world_from_frame`, following parents up to `world`; `None` if the chain breaks (or loops).
    pub(crate) fn world_from(&self, frame: &str) -> Option<DAffine3> {
        let mut pose = DAffine3::IDENTITY;
        let mut at = frame;
        // A chain longer than the tree has frames has a loop.
        for _ in 0..=self.parents.len() {
            if at == crate::WORLD_FRAME {
                return Some(pose);
            }
            let (parent, parent_from_at) = self.parents.get(at)?;
            pose = *parent_from_at * pose;
            at = parent;
        }
        None
    }
}

/// One planar scan line as `/sensors/<scanner>/scan` carries it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanLine {
    /// Scan time, nanoseconds since the scenario start.
    pub t_ns: u64,
    /// Angle of the first and the last step, counter-clockwise about the scanner's z from its +x, radians.
    pub angle_span_rad: (f64, f64),
    /// Range of each step at equal angles across the span, metres; NaN where nothing returned.
    pub ranges_m: Vec<f32>,
}

impl ScanLine {
    /// Angle of step `i`, radians.
    pub fn angle_rad(&self, i: usize) -> f64 {
        let (a, b) = self.angle_span_rad;
        let steps = self.ranges_m.len().saturating_sub(1).max(1) as f64;
        a + (b - a) * i as f64 / steps
    }
}

/// Every planar scanner's scan lines (`/sensors/<scanner>/scan`, `foxglove.LaserScan`), by scanner name,
/// in recording order: a planar LiDAR's k-th line is its sweep k (a pan scanner's lines are its steps'
/// scans, one per scan).
pub fn read_scan_lines(
    path: &std::path::Path,
) -> Result<BTreeMap<String, Vec<ScanLine>>, ExportError> {
    let mut lines: BTreeMap<String, Vec<ScanLine>> = BTreeMap::new();
    for_each_message(path, |message| {
        let topic = message.channel.topic.as_str();
        let Some(name) = topic
            .strip_prefix("/sensors/")
            .and_then(|t| t.strip_suffix("/scan"))
        else {
            return Ok(());
        };
        if message.channel.message_encoding != "protobuf" {
            return Err(ExportError::invalid(
                path,
                format!(
                    "{topic} is `{}`, not foxglove.LaserScan: record with the default output profile \
                     (foxglove) to score scan lines",
                    message.channel.message_encoding
                ),
            ));
        }
        let scan: foxglove::messages::LaserScan = decode(path, message)?;
        lines.entry(name.to_string()).or_default().push(ScanLine {
            t_ns: message.log_time,
            angle_span_rad: (scan.start_angle, scan.end_angle),
            ranges_m: scan.ranges.iter().map(|&r| r as f32).collect(),
        });
        Ok(())
    })?;
    Ok(lines)
}

/// One return of a pan scanner on a person (device frame, metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanReturn {
    /// Position, device frame (on the pan axis, not turning), metres.
    pub position: Vec3,
    /// 0 = direct, else the 1-based mirror that folded the beam.
    pub mirror: u8,
}

/// One vertical scan line of a pan scanner: its labels and each labelled person's returns.
#[derive(Clone, Debug, PartialEq)]
pub struct PanScan {
    /// `/sensors/<name>/scan_labels` of the scan.
    pub labels: ScanLineLabels,
    /// Returns by person id (the points' `instance`), in step order.
    pub people: BTreeMap<u32, Vec<PanReturn>>,
}

/// Every pan scanner's scan lines that have labels, by device name, in scan order. The k-th cloud on
/// `/sensors/<name>/points` of a device that writes `/sensors/<name>/scan_labels` is its scan k; the
/// swings (`/sensors/<name>/swing`) are the same returns gathered and are not read.
pub fn read_pan_scans(
    path: &std::path::Path,
) -> Result<BTreeMap<String, Vec<PanScan>>, ExportError> {
    let mut clouds: BTreeMap<String, Vec<BTreeMap<u32, Vec<PanReturn>>>> = BTreeMap::new();
    let mut labels: BTreeMap<String, BTreeMap<u64, ScanLineLabels>> = BTreeMap::new();
    for_each_message(path, |message| {
        let topic = message.channel.topic.as_str();
        let Some(rest) = topic.strip_prefix("/sensors/") else {
            return Ok(());
        };
        if let Some(sensor) = rest.strip_suffix("/scan_labels") {
            let l: ScanLineLabels = parse_json(path, message)?;
            labels
                .entry(sensor.to_string())
                .or_default()
                .insert(l.scan, l);
        } else if let Some(sensor) = rest.strip_suffix("/points") {
            if message.channel.message_encoding != "protobuf" {
                // A ros2 recording's clouds: the labels' absence below names the fix.
                return Ok(());
            }
            let cloud: foxglove::messages::PointCloud = decode(path, message)?;
            // Only pan scanners' clouds carry `mirror`; a LiDAR's are someone else's.
            if cloud.fields.iter().any(|f| f.name == "mirror") {
                let people =
                    pan_returns_by_instance(&cloud).map_err(|m| ExportError::invalid(path, m))?;
                clouds.entry(sensor.to_string()).or_default().push(people);
            }
        }
        Ok::<_, ExportError>(())
    })?;
    Ok(clouds
        .into_iter()
        .filter_map(|(sensor, scans)| {
            let mut by_scan = labels.remove(&sensor)?;
            let scans = scans
                .into_iter()
                .enumerate()
                .filter_map(|(k, people)| {
                    by_scan
                        .remove(&(k as u64))
                        .map(|labels| PanScan { labels, people })
                })
                .collect();
            Some((sensor, scans))
        })
        .collect())
}

/// A pan scanner's cloud: the returns on people (`instance` ≠ 0) by id, with their mirror.
fn pan_returns_by_instance(
    cloud: &foxglove::messages::PointCloud,
) -> Result<BTreeMap<u32, Vec<PanReturn>>, String> {
    let field = |name: &str| {
        cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.offset as usize)
            .ok_or_else(|| format!("a pan cloud has no `{name}` field: not a bodyscan recording?"))
    };
    let (x, y, z) = (field("x")?, field("y")?, field("z")?);
    let (instance, mirror) = (field("instance")?, field("mirror")?);
    let stride = cloud.point_stride as usize;
    if [x, y, z, instance].iter().any(|&o| o + 4 > stride) || mirror >= stride {
        return Err(format!(
            "a pan cloud's stride {stride} does not hold its fields"
        ));
    }
    let word = |p: &[u8], o: usize| [p[o], p[o + 1], p[o + 2], p[o + 3]];
    let mut people: BTreeMap<u32, Vec<PanReturn>> = BTreeMap::new();
    for p in cloud.data.chunks_exact(stride) {
        let id = u32::from_le_bytes(word(p, instance));
        if id == 0 {
            continue;
        }
        people.entry(id).or_default().push(PanReturn {
            position: Vec3::new(
                f32::from_le_bytes(word(p, x)),
                f32::from_le_bytes(word(p, y)),
                f32::from_le_bytes(word(p, z)),
            ),
            mirror: p[mirror],
        });
    }
    Ok(people)
}

/// Every IMU's samples (`/sensors/<imu>/imu`), by IMU name, in time order. Reads the Foxglove profile's
/// JSON messages; a `ros2` recording's `sensor_msgs/Imu` carries no person or segment and is refused.
pub fn read_imu_messages(
    path: &std::path::Path,
) -> Result<BTreeMap<String, Vec<ImuMessage>>, ExportError> {
    let mut imus: BTreeMap<String, Vec<ImuMessage>> = BTreeMap::new();
    for_each_message(path, |message| {
        let topic = message.channel.topic.as_str();
        let Some(name) = topic
            .strip_prefix("/sensors/")
            .and_then(|t| t.strip_suffix("/imu"))
        else {
            return Ok(());
        };
        if message.channel.message_encoding != "json" {
            return Err(ExportError::invalid(
                path,
                format!(
                    "{topic} is `{}`, not bodyscan's JSON IMU message: record with the default output \
                     profile (foxglove) to score IMUs",
                    message.channel.message_encoding
                ),
            ));
        }
        let sample: ImuMessage = parse_json(path, message)?;
        imus.entry(name.to_string()).or_default().push(sample);
        Ok(())
    })?;
    for samples in imus.values_mut() {
        samples.sort_by_key(|s| s.t_ns);
    }
    Ok(imus)
}

/// The points of a bodyscan cloud by `instance`: non-zero ones by person, zero ones as background (when
/// kept).
fn points_by_instance(
    cloud: &foxglove::messages::PointCloud,
    background: Background,
) -> Result<SplitCloud, String> {
    let field = |name: &str| {
        cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.offset as usize)
            .ok_or_else(|| format!("a cloud has no `{name}` field: not a bodyscan recording?"))
    };
    let (x, y, z, instance) = (field("x")?, field("y")?, field("z")?, field("instance")?);
    let stride = cloud.point_stride as usize;
    if stride < 4 || [x, y, z, instance].iter().any(|&o| o + 4 > stride) {
        return Err(format!(
            "a cloud's stride {stride} does not hold its fields"
        ));
    }
    let word = |p: &[u8], o: usize| [p[o], p[o + 1], p[o + 2], p[o + 3]];
    let mut split = SplitCloud {
        people: BTreeMap::new(),
        background: Vec::new(),
        world_from_sensor: Affine3A::IDENTITY,
    };
    for p in cloud.data.chunks_exact(stride) {
        let id = u32::from_le_bytes(word(p, instance));
        let point = Vec3::new(
            f32::from_le_bytes(word(p, x)),
            f32::from_le_bytes(word(p, y)),
            f32::from_le_bytes(word(p, z)),
        );
        if id != 0 {
            split.people.entry(id).or_default().push(point);
        } else if background == Background::Keep && point.is_finite() {
            // A miss (no return) is NaN, with instance 0: not background either.
            split.background.push(point);
        }
    }
    Ok(split)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_chain_up_to_the_world() {
        let mut tf = FrameTree::default();
        let shift = |x: f64| DAffine3::from_translation(DVec3::new(x, 0.0, 0.0));
        tf.insert("platform", "world", shift(1.0));
        tf.insert("cam", "platform", shift(0.5));
        tf.insert(
            "cam_optical",
            "cam",
            DAffine3::from_quat(DQuat::from_rotation_z(1.0)),
        );
        let pose = tf.world_from("cam_optical").unwrap();
        let p = pose.transform_point3(DVec3::X);
        let want = DVec3::new(1.5 + 1f64.cos(), 1f64.sin(), 0.0);
        assert!((p - want).length() < 1e-12, "{p}");
        assert!(tf.world_from("elsewhere").is_none());
        tf.insert("a", "b", shift(0.0));
        tf.insert("b", "a", shift(0.0));
        assert!(tf.world_from("a").is_none(), "a loop");
    }
}
