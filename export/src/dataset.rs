//! Training-set shards: one MCAP file per shard of `bodyscan generate`, one message per sample on each of
//! three topics, all at the sample's log time (sample index × 100 ms, so Foxglove plays a shard at 10
//! samples a second):
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/sample/points` | `foxglove.PointCloud` (protobuf) | the sample's returns in the sensor frame `lidar`, packed as [`crate::POINT_FIELDS`]; `instance` 1 = the person, 2… = people in front, 0 = background; `time` = seconds from the instant the head faces the person |
//! | `/sample/labels` | [`SAMPLE_LABEL_SCHEMA_NAME`] (JSON) | [`SampleLabel`] |
//! | `/sample/depth_image` | `foxglove.RawImage` (protobuf, `32FC1`) | seed 001's depth image of the person, 30 × 15, values in [0, 1] (only when the spec asks for it) |

use serde::{Deserialize, Serialize};
use serde_json::json;

use bodyscan_sensors::SweepPoint;

use crate::cloud::{pack_points, packed_fields, POINT_STRIDE_BYTES};
use crate::recorder::{CameraImage, Recorder, RecorderOptions, RecordingSummary};
use crate::ExportError;

/// Topic of the samples' points.
pub const SAMPLE_POINTS_TOPIC: &str = "/sample/points";
/// Topic of the samples' labels.
pub const SAMPLE_LABELS_TOPIC: &str = "/sample/labels";
/// Topic of the samples' depth images.
pub const SAMPLE_DEPTH_TOPIC: &str = "/sample/depth_image";
/// Frame id of the samples' points and depth images: the LiDAR's frame (REP-103).
pub const SAMPLE_FRAME: &str = "lidar";
/// Schema name of [`SampleLabel`].
pub const SAMPLE_LABEL_SCHEMA_NAME: &str = "bodyscan.SampleLabel";
/// Log time step between consecutive samples, nanoseconds.
pub const SAMPLE_PERIOD_NS: u64 = 100_000_000;

/// The ground truth of one training sample. Frame: the LiDAR's (REP-103: x forward, y left, z up, origin
/// at the sensor, the floor at z = −`mount_height_m`); metres, radians.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SampleLabel {
    /// Sample index in the dataset, from 0.
    pub sample: u64,
    /// `train`, `val` or `test` (the identity's split).
    pub split: String,
    /// Identity (body) index in the dataset, from 0; never in two splits.
    pub identity: u32,
    /// `female` or `male`.
    pub sex: String,
    /// Age, years.
    pub age_years: f32,
    /// Standing height, metres.
    pub stature_m: f32,
    /// Body mass, kilograms.
    pub mass_kg: f32,
    /// `makehuman` or `procedural`.
    pub body_source: String,
    /// The population the identity was drawn from.
    pub population: String,
    /// Angle about +z from the line of sight (person to sensor) to the body's facing direction, radians in
    /// (−π, π]; 0 = facing the sensor.
    pub body_angle_rad: f32,
    /// Heading of the body's forward axis, radians counter-clockwise from the sensor's +x.
    pub yaw_rad: f32,
    /// The person's floor point (between the feet), sensor frame, metres.
    pub position_m: [f32; 3],
    /// 3D distance from the sensor origin to the floor point, metres.
    pub distance_m: f32,
    /// Horizontal distance from the sensor to the floor point, metres.
    pub ground_distance_m: f32,
    /// Bearing of the floor point, radians counter-clockwise from the sensor's +x.
    pub bearing_rad: f32,
    /// `standing`, `walking`, `sitting_floor`, `reaching`, `squatting` or `lying`.
    pub posture: String,
    /// Gait phase in [0, 1) while walking (0 = right heel strike), else `None`.
    pub gait_phase: Option<f32>,
    /// Walking speed, m/s (0 otherwise).
    pub speed_mps: f32,
    /// The 21 joint centres, sensor frame, metres, in [`bodyscan_human::Joint::ALL`] order.
    pub joints: Vec<[f32; 3]>,
    /// The 17 COCO keypoints, sensor frame, metres, in COCO order.
    pub keypoints_coco17: Vec<[f32; 3]>,
    /// Points on the person (instance 1).
    pub num_points: u32,
    /// Points on anything else kept within the background margin.
    pub num_background_points: u32,
    /// Share of the rays that meet the person when alone that see the person, [0, 1].
    pub visible_fraction: f32,
    /// People and boxes placed in front of the person.
    pub occluders: u32,
    /// A wall stands behind the person.
    pub wall: bool,
    /// The LiDAR profile.
    pub sensor_profile: String,
    /// Height of the sensor frame above the floor, metres.
    pub mount_height_m: f32,
    /// Speed of the platform carrying the sensor, m/s.
    pub platform_speed_mps: f32,
    /// Range noise and dropout were on.
    pub noise: bool,
    /// Rays cast for this sample.
    pub rays: u32,
}

/// One sample as written: its label, its returns, its depth image.
pub struct SampleRecord<'a> {
    /// The ground truth.
    pub label: &'a SampleLabel,
    /// The returns, sensor frame.
    pub points: &'a [SweepPoint],
    /// Row-major, top row first: `(width, height, pixels)`.
    pub depth_image: Option<(u32, u32, &'a [f32])>,
}

/// The JSON schema of [`SampleLabel`] (draft 2020-12).
pub fn sample_label_json_schema() -> serde_json::Value {
    let vec3 = |d: &str| json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": d });
    let joints: Vec<_> = bodyscan_human::Joint::ALL
        .iter()
        .map(|j| j.name())
        .collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SAMPLE_LABEL_SCHEMA_NAME,
        "description": "Ground truth of one training sample: one LiDAR measurement of one person. Frame: the LiDAR's (REP-103: x forward, y left, z up; origin at the sensor, the floor at z = -mount_height_m). Metres, radians.",
        "type": "object",
        "additionalProperties": false,
        "required": ["sample", "split", "identity", "sex", "age_years", "stature_m", "mass_kg", "body_source", "population",
            "body_angle_rad", "yaw_rad", "position_m", "distance_m", "ground_distance_m", "bearing_rad", "posture", "gait_phase",
            "speed_mps", "joints", "keypoints_coco17", "num_points", "num_background_points", "visible_fraction", "occluders",
            "wall", "sensor_profile", "mount_height_m", "platform_speed_mps", "noise", "rays"],
        "properties": {
            "sample": { "type": "integer", "minimum": 0, "description": "Sample index in the dataset, from 0; the message's log time is sample x 100 ms." },
            "split": { "type": "string", "enum": ["train", "val", "test"], "description": "The identity's split." },
            "identity": { "type": "integer", "minimum": 0, "description": "Body index in the dataset; an identity is in one split only." },
            "sex": { "type": "string", "enum": ["female", "male"] },
            "age_years": { "type": "number", "description": "Age, years." },
            "stature_m": { "type": "number", "description": "Standing height, metres." },
            "mass_kg": { "type": "number", "description": "Body mass, kilograms." },
            "body_source": { "type": "string", "enum": ["makehuman", "procedural"] },
            "population": { "type": "string", "description": "Population the identity was drawn from (ansur2, civilian, children)." },
            "body_angle_rad": { "type": "number", "description": "Angle about +z from the line of sight (person to sensor) to the body's facing direction, radians in (-pi, pi]; 0 = facing the sensor." },
            "yaw_rad": { "type": "number", "description": "Heading of the body's forward axis, radians counter-clockwise from the sensor's +x." },
            "position_m": vec3("The person's floor point between the feet [x, y, z], sensor frame, metres."),
            "distance_m": { "type": "number", "description": "3D distance from the sensor origin to the floor point, metres." },
            "ground_distance_m": { "type": "number", "description": "Horizontal distance from the sensor to the floor point, metres." },
            "bearing_rad": { "type": "number", "description": "Bearing of the floor point, radians counter-clockwise from the sensor's +x." },
            "posture": { "type": "string", "enum": ["standing", "walking", "sitting_floor", "reaching", "squatting", "lying"] },
            "gait_phase": { "type": ["number", "null"], "description": "Gait phase in [0, 1) while walking (0 = right heel strike); null otherwise." },
            "speed_mps": { "type": "number", "description": "Walking speed, m/s (0 otherwise)." },
            "joints": { "type": "array", "minItems": joints.len(), "maxItems": joints.len(), "items": vec3("Joint centre [x, y, z], sensor frame, metres."),
                "description": format!("Joint centres in this order: {}.", joints.join(", ")) },
            "keypoints_coco17": { "type": "array", "minItems": 17, "maxItems": 17, "items": vec3("Keypoint [x, y, z], sensor frame, metres."),
                "description": "COCO-17 keypoints in COCO order: nose, left_eye, right_eye, left_ear, right_ear, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee, right_knee, left_ankle, right_ankle." },
            "num_points": { "type": "integer", "minimum": 0, "description": "Points on the person (instance 1)." },
            "num_background_points": { "type": "integer", "minimum": 0, "description": "Points on anything else within the background margin (instance 0 or >= 2)." },
            "visible_fraction": { "type": "number", "minimum": 0, "maximum": 1, "description": "Of the rays that meet the person when cast at the person alone, the share on which the person is the closest hit (before noise and dropout)." },
            "occluders": { "type": "integer", "minimum": 0, "description": "People and boxes placed in front of the person." },
            "wall": { "type": "boolean", "description": "A wall stands behind the person." },
            "sensor_profile": { "type": "string", "description": "The LiDAR profile (see `bodyscan profiles`)." },
            "mount_height_m": { "type": "number", "description": "Height of the sensor frame above the floor, metres." },
            "platform_speed_mps": { "type": "number", "description": "Speed of the platform carrying the sensor, m/s." },
            "noise": { "type": "boolean", "description": "Range noise and dropout were on." },
            "rays": { "type": "integer", "minimum": 0, "description": "Rays cast for this sample." }
        }
    })
}

/// Writes one shard: its samples in index order, each at log time `sample × SAMPLE_PERIOD_NS`.
pub struct ShardWriter {
    recorder: Recorder,
    schema: serde_json::Value,
}

impl ShardWriter {
    /// Starts `path` (written as `path.partial`, renamed by [`ShardWriter::finish`]).
    pub fn create(path: &std::path::Path) -> Result<ShardWriter, ExportError> {
        // zstd's fastest level: a shard's points compress nearly as well (within a few per cent) at a
        // fraction of the default level's time, and writing runs beside the casting on the same cores.
        let options = RecorderOptions {
            compression: crate::recorder::ChunkCompression::Zstd { level: 1 },
            ..RecorderOptions::default()
        };
        Ok(ShardWriter {
            recorder: Recorder::create(path, &options)?,
            schema: sample_label_json_schema(),
        })
    }

    /// Writes one sample's messages.
    pub fn write(&mut self, sample: &SampleRecord) -> Result<(), ExportError> {
        let t = sample.label.sample * SAMPLE_PERIOD_NS;
        self.recorder.log_packed_cloud(
            SAMPLE_POINTS_TOPIC,
            SAMPLE_FRAME,
            t,
            1,
            (POINT_STRIDE_BYTES, packed_fields()),
            pack_points(sample.points),
            &[],
        )?;
        self.recorder.log_json(
            SAMPLE_LABELS_TOPIC,
            (SAMPLE_LABEL_SCHEMA_NAME, &self.schema),
            t,
            sample.label,
        )?;
        if let Some((width, height, pixels)) = sample.depth_image {
            self.recorder.log_image_on(
                SAMPLE_DEPTH_TOPIC,
                SAMPLE_FRAME,
                t,
                (width, height),
                CameraImage::Depth32F(pixels),
            )?;
        }
        Ok(())
    }

    /// Finishes the file and renames it into place.
    pub fn finish(self) -> Result<RecordingSummary, ExportError> {
        self.recorder.finish()
    }
}

/// One sample of a shard as [`read_shard`] returns it: its label and, when the dataset has them, its depth
/// image.
#[derive(Clone, Debug, PartialEq)]
pub struct ShardSample {
    /// The ground truth.
    pub label: SampleLabel,
    /// Seed 001's depth image: (width, height, pixels row-major top row first), values in [0, 1].
    pub depth_image: Option<(u32, u32, Vec<f32>)>,
}

/// Reads a shard's labels and depth images, in sample order. The points are left unread: training and
/// evaluation from depth images do not need them.
///
/// Fails naming the file on anything that does not read back as a shard `bodyscan generate` wrote: a
/// corrupt file, a label that does not parse, a depth image that is not `32FC1` or not `width · height`
/// values, or one whose log time matches no label.
pub fn read_shard(path: &std::path::Path) -> Result<Vec<ShardSample>, ExportError> {
    let mut labels = Vec::new();
    let mut images: std::collections::HashMap<u64, (u32, u32, Vec<f32>)> = Default::default();
    crate::mcap_read::for_each_message(path, |message| {
        match message.channel.topic.as_str() {
            SAMPLE_LABELS_TOPIC => {
                labels.push(crate::mcap_read::parse_json::<SampleLabel>(path, message)?)
            }
            SAMPLE_DEPTH_TOPIC => {
                let image: foxglove::messages::RawImage = crate::mcap_read::decode(path, message)?;
                let (w, h) = (image.width, image.height);
                if image.encoding != "32FC1" || image.data.len() != (w * h * 4) as usize {
                    return Err(ExportError::invalid(
                        path,
                        format!(
                            "the depth image at log time {} ns is {} bytes of {}, not {w}×{h} 32FC1",
                            message.log_time,
                            image.data.len(),
                            image.encoding
                        ),
                    ));
                }
                let pixels = image
                    .data
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                images.insert(message.log_time, (w, h, pixels));
            }
            _ => {}
        }
        Ok(())
    })?;
    labels.sort_by_key(|l| l.sample);
    let samples: Vec<ShardSample> = labels
        .into_iter()
        .map(|label| {
            let depth_image = images.remove(&(label.sample * SAMPLE_PERIOD_NS));
            ShardSample { label, depth_image }
        })
        .collect();
    if let Some(&t) = images.keys().min() {
        return Err(ExportError::invalid(
            path,
            format!("a depth image at log time {t} ns has no label"),
        ));
    }
    Ok(samples)
}
