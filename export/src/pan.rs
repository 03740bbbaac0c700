//! What a pan-mounted vertical scanner with mirrors (seed 002's device) writes: its points with the step,
//! mirror and pan angle of each, each swing's points gathered into one cloud, and a label per scan line.
//!
//! Clouds are in the device frame (the mount's, which does not turn with the pan; REP-103, metres). The
//! packed record is 36 bytes, little-endian, each field at an offset that is a multiple of its size:
//!
//! | field       | offset | type    | unit / meaning                                         |
//! |-------------|--------|---------|--------------------------------------------------------|
//! | `x`,`y`,`z` | 0,4,8  | FLOAT32 | metres, device frame                                   |
//! | `intensity` | 12     | FLOAT32 | sensor-model return strength (unitless)                |
//! | `pan`       | 16     | FLOAT32 | pan angle at the step's instant, radians               |
//! | `time`      | 20     | FLOAT32 | seconds since the scan's start                         |
//! | `instance`  | 24     | UINT32  | 0 = background or the device, else person id           |
//! | `step`      | 28     | UINT16  | scanner step (0 = −135°, 540 = ahead)                  |
//! | `part`      | 30     | UINT16  | body part, 0 = none                                    |
//! | `mirror`    | 32     | UINT8   | 0 = direct, else the 1-based mirror that folded it     |
//!
//! (bytes 33–35 are padding). A scan's cloud is organised — one point per step, NaN positions for no
//! return; a swing's cloud holds returns only.

use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::PackedElementField;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use bodyscan_sensors::{PanPoint, ScanLineObservation};

use crate::recorder::Recorder;
use crate::ExportError;

/// Bytes between consecutive pan points.
pub const PAN_POINT_STRIDE_BYTES: u32 = 36;

/// `(name, byte offset, type)` of every packed pan-point field.
pub const PAN_POINT_FIELDS: [(&str, u32, NumericType); 11] = [
    ("x", 0, NumericType::Float32),
    ("y", 4, NumericType::Float32),
    ("z", 8, NumericType::Float32),
    ("intensity", 12, NumericType::Float32),
    ("pan", 16, NumericType::Float32),
    ("time", 20, NumericType::Float32),
    ("instance", 24, NumericType::Uint32),
    ("step", 28, NumericType::Uint16),
    ("part", 30, NumericType::Uint16),
    ("mirror", 32, NumericType::Uint8),
    // Not a field: keeps the stride a multiple of 4 so every record is aligned.
    ("", 33, NumericType::Unknown),
];

fn pan_fields() -> (u32, Vec<PackedElementField>) {
    let fields = PAN_POINT_FIELDS
        .iter()
        .filter(|(name, ..)| !name.is_empty())
        .map(|&(name, offset, ty)| PackedElementField {
            name: name.to_string(),
            offset,
            r#type: ty as i32,
        })
        .collect();
    (PAN_POINT_STRIDE_BYTES, fields)
}

fn pack(points: &[PanPoint]) -> Vec<u8> {
    let mut data = Vec::with_capacity(points.len() * PAN_POINT_STRIDE_BYTES as usize);
    for p in points {
        for v in [
            p.position.x,
            p.position.y,
            p.position.z,
            p.intensity,
            p.pan_rad,
            p.time_s,
        ] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&p.instance.to_le_bytes());
        data.extend_from_slice(&p.step.to_le_bytes());
        data.extend_from_slice(&p.part.to_le_bytes());
        data.extend_from_slice(&[p.mirror, 0, 0, 0]);
    }
    data
}

/// Who one vertical scan line crossed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanLinePerson {
    /// Person id (the `instance` of their points).
    pub id: u32,
    /// Posture at the scan's middle, e.g. `sitting_chair`.
    pub posture: String,
    /// Points on them, all mirrors.
    pub num_points: u32,
    /// Points on them per path: index 0 direct, then each mirror in profile order.
    pub points_by_mirror: Vec<u32>,
    /// Horizontal distance from the pan axis to the person's position point, metres.
    pub distance_m: f32,
    /// Bearing of the person in the device frame, radians (counter-clockwise from +x).
    pub bearing_rad: f32,
}

impl From<&ScanLineObservation> for ScanLinePerson {
    fn from(o: &ScanLineObservation) -> ScanLinePerson {
        ScanLinePerson {
            id: o.id.get(),
            posture: o.posture.to_string(),
            num_points: o.points_by_mirror.iter().sum(),
            points_by_mirror: o.points_by_mirror.clone(),
            distance_m: o.distance_m,
            bearing_rad: o.bearing_rad,
        }
    }
}

/// The label of one vertical scan line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanLineLabels {
    /// Device name.
    pub sensor: String,
    /// Scan index.
    pub scan: u64,
    /// Scan period, ns since the scenario start.
    pub t_start_ns: u64,
    /// End of the scan period, ns.
    pub t_end_ns: u64,
    /// Pan angle at the first and last step, radians.
    pub pan_start_rad: f32,
    /// Pan angle at the last step, radians.
    pub pan_end_rad: f32,
    /// Mirror names, in the order of `points_by_mirror[1..]`.
    pub mirrors: Vec<String>,
    /// Everyone the scan line has points on.
    pub people: Vec<ScanLinePerson>,
}

/// Schema name of `/sensors/<name>/scan_labels`.
pub const SCAN_LINE_LABELS_SCHEMA_NAME: &str = "bodyscan.ScanLineLabels";

/// JSON schema of [`ScanLineLabels`].
pub fn scan_line_labels_json_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SCAN_LINE_LABELS_SCHEMA_NAME,
        "description": "Ground truth of one vertical scan line of a pan scanner: who it crossed, in which posture, with how many points by path (direct or through each mirror).",
        "type": "object",
        "additionalProperties": false,
        "required": ["sensor", "scan", "t_start_ns", "t_end_ns", "pan_start_rad", "pan_end_rad", "mirrors", "people"],
        "properties": {
            "sensor": { "type": "string", "description": "Device name (unitless)." },
            "scan": { "type": "integer", "minimum": 0, "description": "Scan index (count)." },
            "t_start_ns": { "type": "integer", "minimum": 0, "description": "Start of the scan period, nanoseconds since the scenario start." },
            "t_end_ns": { "type": "integer", "minimum": 0, "description": "End of the scan period, nanoseconds since the scenario start." },
            "pan_start_rad": { "type": "number", "description": "Pan angle at the scan's first step, radians about the device's +z." },
            "pan_end_rad": { "type": "number", "description": "Pan angle at the scan's last step, radians." },
            "mirrors": { "type": "array", "items": { "type": "string" }, "description": "Mirror names; mirror k (1-based) is entry k-1." },
            "people": {
                "type": "array",
                "items": {
                    "type": "object",
                    "additionalProperties": false,
                    "required": ["id", "posture", "num_points", "points_by_mirror", "distance_m", "bearing_rad"],
                    "properties": {
                        "id": { "type": "integer", "minimum": 1, "description": "Person id; equals the instance field of their points." },
                        "posture": { "type": "string", "description": "Posture at the scan's middle (unitless), e.g. \"squatting\"." },
                        "num_points": { "type": "integer", "minimum": 0, "description": "Points on the person (count)." },
                        "points_by_mirror": { "type": "array", "items": { "type": "integer", "minimum": 0 }, "description": "Points on the person per path: [direct, mirror 1, mirror 2, ...] (count)." },
                        "distance_m": { "type": "number", "description": "Horizontal distance from the pan axis to the person's position point, metres." },
                        "bearing_rad": { "type": "number", "description": "Bearing of the person's position point in the device frame, radians counter-clockwise from +x." }
                    }
                }
            }
        }
    })
}

/// Which cloud of a pan scanner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PanCloud {
    /// One scan: a point per step.
    Scan,
    /// One swing: every return from one turn-back of the head to the next.
    Swing,
}

impl Recorder {
    /// Publishes pan-scanner points in `frame_id` (the device frame), in the layout of
    /// [`PAN_POINT_FIELDS`]: one scan, organised, on `/sensors/<sensor>/points` (timestamp = the scan's
    /// start), or one swing's returns on `/sensors/<sensor>/swing` (timestamp = the swing's last scan).
    pub fn log_pan_points(
        &mut self,
        sensor: &str,
        cloud: PanCloud,
        frame_id: &str,
        t_nanos: u64,
        points: &[PanPoint],
    ) -> Result<(), ExportError> {
        let topic = match cloud {
            PanCloud::Scan => crate::points_topic(sensor),
            PanCloud::Swing => format!("/sensors/{sensor}/swing"),
        };
        self.log_pan_cloud(&topic, frame_id, t_nanos, points)
    }

    fn log_pan_cloud(
        &mut self,
        topic: &str,
        frame_id: &str,
        t_nanos: u64,
        points: &[PanPoint],
    ) -> Result<(), ExportError> {
        self.log_packed_cloud(topic, frame_id, t_nanos, 1, pan_fields(), pack(points), &[])
    }

    /// Publishes a scan line's labels on `/sensors/<sensor>/scan_labels` (JSON, schema
    /// [`scan_line_labels_json_schema`]).
    pub fn log_scan_labels(
        &mut self,
        t_nanos: u64,
        labels: &ScanLineLabels,
    ) -> Result<(), ExportError> {
        let finite = labels.pan_start_rad.is_finite()
            && labels.pan_end_rad.is_finite()
            && labels
                .people
                .iter()
                .all(|p| p.distance_m.is_finite() && p.bearing_rad.is_finite());
        if !finite {
            return Err(ExportError::invalid(
                self.path(),
                format!("scan {} labels are not finite", labels.scan),
            ));
        }
        let topic = format!("/sensors/{}/scan_labels", labels.sensor);
        self.log_json(
            &topic,
            (
                SCAN_LINE_LABELS_SCHEMA_NAME,
                &scan_line_labels_json_schema(),
            ),
            t_nanos,
            labels,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_pan_points_are_aligned_and_in_place() {
        let mut end = 0;
        for &(name, offset, ty) in PAN_POINT_FIELDS.iter().filter(|f| !f.0.is_empty()) {
            let size = match ty {
                NumericType::Uint8 => 1,
                NumericType::Uint16 => 2,
                _ => 4,
            };
            assert_eq!(offset, end, "{name}");
            assert_eq!(offset % size, 0, "{name}");
            end = offset + size;
        }
        assert!(end <= PAN_POINT_STRIDE_BYTES && PAN_POINT_STRIDE_BYTES.is_multiple_of(4));
        let p = PanPoint {
            position: glam::Vec3::new(1.0, 2.0, 3.0),
            range_m: 3.7,
            intensity: 0.5,
            pan_rad: -0.25,
            time_s: 0.01,
            instance: 7,
            step: 1080,
            part: 3,
            mirror: 2,
        };
        let data = pack(&[p, p]);
        assert_eq!(data.len(), 72);
        let r = &data[36..];
        assert_eq!(f32::from_le_bytes([r[16], r[17], r[18], r[19]]), -0.25);
        assert_eq!(u32::from_le_bytes([r[24], r[25], r[26], r[27]]), 7);
        assert_eq!(u16::from_le_bytes([r[28], r[29]]), 1080);
        assert_eq!(u16::from_le_bytes([r[30], r[31]]), 3);
        assert_eq!(r[32], 2);
    }
}
