//! Camera ground truth: one [`CameraLabels`] message per frame on `/sensors/<camera>/labels` (JSON,
//! schema [`camera_labels_json_schema`]), and the COCO-format dataset of a run ([`CocoDataset`]).
//!
//! Pixel coordinates here have the image's top-left *corner* at (0, 0) (COCO's and Foxglove's
//! convention: pixel column `u` spans `[u, u + 1)`), x right, y down. Boxes are `[x, y, width,
//! height]` in those coordinates. Distances are metres; `_world` points are in the `world` frame.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use bodyscan_sensors::camera::Visibility;
use bodyscan_sensors::FrameCapture;

use crate::ExportError;

/// What a camera writes.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum CameraStream {
    /// Colour (`/sensors/<name>/image`).
    Image,
    /// Metric depth (`/sensors/<name>/depth`).
    Depth,
    /// Person ids (`/sensors/<name>/instance`).
    Instance,
    /// Body part ids (`/sensors/<name>/part`).
    Part,
    /// Surface normals in the optical frame (`/sensors/<name>/normals`); not written by default.
    Normals,
}

impl CameraStream {
    /// The last component of its topic, `/sensors/<name>/<stream>`.
    pub fn name(self) -> &'static str {
        match self {
            CameraStream::Image => "image",
            CameraStream::Depth => "depth",
            CameraStream::Instance => "instance",
            CameraStream::Part => "part",
            CameraStream::Normals => "normals",
        }
    }
}

/// Name of the JSON schema of [`CameraLabels`].
pub const CAMERA_LABELS_SCHEMA_NAME: &str = "bodyscan.CameraLabels";

/// COCO category ids bodyscan writes: a person with 17 keypoints, and seed 003's two foot classes.
pub const COCO_PERSON: u32 = 1;
/// A foot resting on the ground (seed 003's class 0).
pub const COCO_FOOT_ON_GROUND: u32 = 2;
/// A foot in the air (seed 003's class 1).
pub const COCO_FOOT_IN_AIR: u32 = 3;

/// COCO-17 keypoint names in order (the simulator's own list, so labels and keypoints cannot disagree).
pub const COCO17_KEYPOINT_NAMES: [&str; 17] = bodyscan_human::COCO17_NAMES;

/// COCO's person skeleton: 1-based keypoint index pairs.
pub const COCO17_SKELETON: [[u32; 2]; 19] = [
    [16, 14],
    [14, 12],
    [17, 15],
    [15, 13],
    [12, 13],
    [6, 12],
    [7, 13],
    [6, 7],
    [6, 8],
    [7, 9],
    [8, 10],
    [9, 11],
    [2, 3],
    [1, 2],
    [1, 3],
    [2, 4],
    [3, 5],
    [4, 6],
    [5, 7],
];

/// One foot in one frame.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FootLabel {
    /// `"left"` or `"right"`.
    pub side: String,
    /// `"on_ground"` (seed 003 class 0) or `"in_air"` (class 1).
    pub class: String,
    /// Box around the foot's visible pixels, `[x, y, w, h]` px; `None` when no pixel shows it.
    pub bbox_xywh: Option<[f32; 4]>,
    /// Visible pixels of the foot.
    pub pixels: u32,
    /// Lift of the foot: the lower of ankle and toe above their standing height, metres.
    pub lift_m: f32,
    /// Horizontal distance from the camera's optical centre to the foot, metres.
    pub ground_distance_m: f32,
    /// Midpoint of ankle and toe, world frame, metres.
    pub position_world: [f32; 3],
}

/// One person in one frame.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CameraPersonLabel {
    /// Person id (the value of their pixels in the instance image).
    pub id: u32,
    /// Instant the label describes (a rolling shutter's row time at the person), ns since the start.
    pub t_ns: u64,
    /// Box around the person's visible pixels, `[x, y, w, h]` px; `None` when none shows them.
    pub bbox_xywh: Option<[f32; 4]>,
    /// Pixels showing the person.
    pub visible_pixels: u32,
    /// COCO-17 keypoints `[x, y, v]` in COCO order: v = 2 visible, 1 occluded, 0 outside the image
    /// (then x = y = 0).
    pub keypoints: Vec<[f32; 3]>,
    /// The keypoints in the world frame, metres.
    pub keypoints_world: Vec<[f32; 3]>,
    /// Horizontal distance from the optical centre to the person's floor point, metres.
    pub ground_distance_m: f32,
    /// Left and right foot.
    pub feet: Vec<FootLabel>,
}

/// One frame's labels of one camera.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CameraLabels {
    /// Camera name.
    pub camera: String,
    /// Frame index.
    pub frame: u64,
    /// First row's exposure, ns since the scenario start.
    pub t_ns: u64,
    /// Height of the optical centre above the floor, metres (seed 003's h).
    pub camera_height_m: f32,
    /// People with any part in the picture.
    pub people: Vec<CameraPersonLabel>,
}

impl CameraLabels {
    /// The labels of one captured frame: the people in view, pixel coordinates with the image's corner at
    /// (0, 0).
    pub fn new(capture: &FrameCapture) -> CameraLabels {
        let frame = &capture.frame;
        let xyz = |v: glam::Vec3| v.to_array();
        CameraLabels {
            camera: capture.sensor.to_string(),
            frame: frame.index,
            t_ns: frame.t_nanos.as_nanos(),
            camera_height_m: frame.world_from_optical.translation.z,
            people: capture
                .people
                .iter()
                .filter(|p| p.in_view())
                .map(|p| CameraPersonLabel {
                    id: p.id.get(),
                    t_ns: p.t_nanos.as_nanos(),
                    bbox_xywh: p.bbox.map(|b| b.coco_xywh()),
                    visible_pixels: p.visible_pixels,
                    keypoints: p
                        .keypoints
                        .iter()
                        .map(|k| match k.visibility {
                            Visibility::Outside => [0.0, 0.0, 0.0],
                            v => [
                                (k.pixel.x + 0.5) as f32,
                                (k.pixel.y + 0.5) as f32,
                                v as u8 as f32,
                            ],
                        })
                        .collect(),
                    keypoints_world: p.keypoints_world.iter().map(|&k| xyz(k)).collect(),
                    ground_distance_m: p.ground_distance_m,
                    feet: ["left", "right"]
                        .iter()
                        .zip(&p.feet)
                        .map(|(side, f)| FootLabel {
                            side: side.to_string(),
                            class: if f.on_ground { "on_ground" } else { "in_air" }.to_string(),
                            bbox_xywh: f.bbox.map(|b| b.coco_xywh()),
                            pixels: f.pixels,
                            lift_m: f.lift_m,
                            ground_distance_m: f.ground_distance_m,
                            position_world: xyz(f.position_world),
                        })
                        .collect(),
                })
                .collect(),
        }
    }

    /// Whether every number is finite (JSON has no NaN).
    pub fn is_finite(&self) -> bool {
        self.camera_height_m.is_finite()
            && self.people.iter().all(|p| {
                p.ground_distance_m.is_finite()
                    && p.keypoints.iter().flatten().all(|v| v.is_finite())
                    && p.keypoints_world.iter().flatten().all(|v| v.is_finite())
                    && p.feet.iter().all(|f| {
                        f.lift_m.is_finite()
                            && f.ground_distance_m.is_finite()
                            && f.position_world.iter().all(|v| v.is_finite())
                    })
            })
    }
}

fn xywh(what: &str) -> Value {
    json!({ "type": ["array", "null"], "items": { "type": "number" }, "minItems": 4, "maxItems": 4,
            "description": format!("{what}: [x, y, width, height] in pixels, origin at the image's top-left corner; null if nothing is seen.") })
}

/// The JSON Schema (draft 2020-12) of [`CameraLabels`].
pub fn camera_labels_json_schema() -> Value {
    let vec3 = |what: &str| json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": what });
    let foot = json!({
        "type": "object", "additionalProperties": false,
        "required": ["side", "class", "bbox_xywh", "pixels", "lift_m", "ground_distance_m", "position_world"],
        "properties": {
            "side": { "type": "string", "enum": ["left", "right"], "description": "Which foot (unitless)." },
            "class": { "type": "string", "enum": ["on_ground", "in_air"], "description": "Seed 003's classes: 0 on_ground (ankle or toe within 2 cm of standing height), 1 in_air." },
            "bbox_xywh": xywh("Box around the foot's visible pixels"),
            "pixels": { "type": "integer", "minimum": 0, "description": "Visible pixels of the foot (count)." },
            "lift_m": { "type": "number", "description": "Lower of ankle and toe above their standing height, metres." },
            "ground_distance_m": { "type": "number", "description": "Horizontal distance from the camera's optical centre to the foot (ankle-toe midpoint), metres." },
            "position_world": vec3("Ankle-toe midpoint, world frame, metres.")
        }
    });
    let person = json!({
        "type": "object", "additionalProperties": false,
        "required": ["id", "t_ns", "bbox_xywh", "visible_pixels", "keypoints", "keypoints_world", "ground_distance_m", "feet"],
        "properties": {
            "id": { "type": "integer", "minimum": 1, "description": "Person id: the value of their pixels in the instance image (unitless)." },
            "t_ns": { "type": "integer", "minimum": 0, "description": "Instant the label describes (a rolling shutter's row time at the person), nanoseconds since the scenario start." },
            "bbox_xywh": xywh("Box around the person's visible pixels"),
            "visible_pixels": { "type": "integer", "minimum": 0, "description": "Pixels showing the person (count)." },
            "keypoints": { "type": "array", "minItems": 17, "maxItems": 17, "items": vec3("[x, y, v]: pixels from the image's top-left corner, v = 2 visible, 1 occluded, 0 outside (x = y = 0)."), "description": "COCO-17 keypoints in COCO order." },
            "keypoints_world": { "type": "array", "minItems": 17, "maxItems": 17, "items": vec3("[x, y, z] world frame, metres."), "description": "The same keypoints in 3D." },
            "ground_distance_m": { "type": "number", "description": "Horizontal distance from the optical centre to the person's floor point, metres." },
            "feet": { "type": "array", "items": foot, "minItems": 2, "maxItems": 2, "description": "Left then right foot." }
        }
    });
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": CAMERA_LABELS_SCHEMA_NAME,
        "description": "2D ground truth of one camera frame, consistent with its image, calibration and instance mask.",
        "type": "object", "additionalProperties": false,
        "required": ["camera", "frame", "t_ns", "camera_height_m", "people"],
        "properties": {
            "camera": { "type": "string", "description": "Camera name (unitless)." },
            "frame": { "type": "integer", "minimum": 0, "description": "Frame index (count)." },
            "t_ns": { "type": "integer", "minimum": 0, "description": "First row's exposure, nanoseconds since the scenario start." },
            "camera_height_m": { "type": "number", "description": "Height of the optical centre above the floor, metres." },
            "people": { "type": "array", "items": person, "description": "People with any part in the picture." }
        }
    })
}

/// A COCO keypoint/detection dataset gathered over a run: one image per camera frame, one annotation
/// per person in view and one per visible foot.
#[derive(Clone, Debug, Default)]
pub struct CocoDataset {
    images: Vec<Value>,
    annotations: Vec<Value>,
}

impl CocoDataset {
    /// Adds a frame: `file_name` is the colour image's path relative to the dataset file.
    pub fn add_frame(&mut self, file_name: &str, width: u32, height: u32, labels: &CameraLabels) {
        let image_id = self.images.len() as u64 + 1;
        self.images.push(json!({
            "id": image_id, "file_name": file_name, "width": width, "height": height,
            "camera": labels.camera, "frame": labels.frame, "t_ns": labels.t_ns,
            "camera_height_m": labels.camera_height_m,
        }));
        for p in &labels.people {
            let visible = p.keypoints.iter().filter(|k| k[2] > 0.0).count();
            let bbox = p.bbox_xywh.unwrap_or([0.0; 4]);
            let id = self.annotations.len() as u64 + 1;
            self.annotations.push(json!({
                "id": id, "image_id": image_id, "category_id": COCO_PERSON, "iscrowd": 0,
                "bbox": bbox, "area": p.visible_pixels,
                "keypoints": p.keypoints.iter().flatten().collect::<Vec<_>>(), "num_keypoints": visible,
                "person_id": p.id, "ground_distance_m": p.ground_distance_m,
            }));
            for f in &p.feet {
                let Some(bbox) = f.bbox_xywh else { continue };
                let id = self.annotations.len() as u64 + 1;
                let category = if f.class == "on_ground" {
                    COCO_FOOT_ON_GROUND
                } else {
                    COCO_FOOT_IN_AIR
                };
                self.annotations.push(json!({
                    "id": id, "image_id": image_id, "category_id": category, "iscrowd": 0,
                    "bbox": bbox, "area": f.pixels, "person_id": p.id, "side": f.side,
                    "lift_m": f.lift_m, "ground_distance_m": f.ground_distance_m,
                }));
            }
        }
    }

    /// Images added so far.
    pub fn image_count(&self) -> usize {
        self.images.len()
    }

    /// The dataset as COCO JSON.
    pub fn to_json(&self) -> Value {
        json!({
            "info": { "description": "bodyscan synthetic camera frames with exact ground truth", "version": "1" },
            "images": self.images,
            "annotations": self.annotations,
            "categories": [
                { "id": COCO_PERSON, "name": "person", "supercategory": "person",
                  "keypoints": COCO17_KEYPOINT_NAMES, "skeleton": COCO17_SKELETON },
                { "id": COCO_FOOT_ON_GROUND, "name": "foot_on_ground", "supercategory": "foot" },
                { "id": COCO_FOOT_IN_AIR, "name": "foot_in_air", "supercategory": "foot" },
            ],
        })
    }

    /// Writes the dataset to `path`.
    pub fn write(&self, path: &Path) -> Result<(), ExportError> {
        let text = serde_json::to_vec(&self.to_json()).map_err(|source| ExportError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        std::fs::write(path, text).map_err(|e| ExportError::io(path, "write", e))
    }
}
