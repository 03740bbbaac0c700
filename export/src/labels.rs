//! The ground-truth label schema: one [`PeopleLabels`] message per sweep per sensor on
//! `/labels/people`, JSON-encoded, described by [`people_labels_json_schema`].
//!
//! Units are in the field names (`_m` metres, `_kg` kilograms, `_rad` radians, `_ns`
//! nanoseconds since the scenario start). Frames: `_world` fields are in the `world` frame
//! (+Z up, metres); `_sensor` fields are in the sensor's frame (REP-103: x forward, y left,
//! z up). Angles are wrapped to (−π, π].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use bodyscan_human::{Joint, Phenotype, JOINT_ANGLES};
use bodyscan_sensors::{PersonObservation, SweepCapture};
use bodyscan_sim::world::World;

/// Version of the label schema. Bump it when a field is added, removed or changes meaning; it is
/// written into the `/labels/people` channel metadata (`schema_version`) and the schema's
/// `$comment`, so readers can tell which layout a file has.
pub const PEOPLE_LABELS_SCHEMA_VERSION: u32 = 2;

/// Name of the JSON schema of [`PeopleLabels`] in MCAP files.
pub const PEOPLE_LABELS_SCHEMA_NAME: &str = "bodyscan.PeopleLabels";

/// One person's ground truth for one sweep of one sensor.
///
/// The *position point* is the person's body-frame origin: the floor point between the feet.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PersonLabel {
    /// Person id, ≥ 1; equals the `instance` value of this person's points.
    pub id: u32,
    /// The instant this label describes: when the sweep's head points at the person, nanoseconds since
    /// the scenario start (so a walking person's label matches their points).
    pub t_ns: u64,
    /// `"female"` or `"male"`.
    pub sex: String,
    /// Age, years.
    pub age_years: f32,
    /// Standing height, metres.
    pub stature_m: f32,
    /// Body mass, kilograms.
    pub mass_kg: f32,
    /// Position point in the `world` frame, metres.
    pub position_world: [f32; 3],
    /// Position point in the sensor frame (REP-103), metres.
    pub position_sensor: [f32; 3],
    /// 3D distance from the sensor origin to the position point, metres.
    pub distance_m: f32,
    /// Distance from the sensor origin to the position point in the world xy plane, metres.
    pub ground_distance_m: f32,
    /// Heading of the body's +x (forward) axis in the world frame, about world +Z, radians in
    /// (−π, π].
    pub yaw_world_rad: f32,
    /// Angle between the body's facing direction and the line of sight from the person to the
    /// sensor, about world +Z, radians in (−π, π]; 0 = facing the sensor.
    pub body_angle_rad: f32,
    /// Posture name from the scenario (e.g. `"standing"`, `"walking"`).
    pub posture: String,
    /// Number of this sweep's points whose `instance` is this person.
    pub num_points: u32,
    /// Joint positions in the `world` frame, metres, keyed by joint name (sorted).
    pub joints: BTreeMap<String, [f32; 3]>,
    /// The 17 COCO keypoints in COCO order (nose, left_eye, right_eye, left_ear, right_ear, left/right
    /// shoulder, elbow, wrist, hip, knee, ankle), `world` frame, metres.
    pub keypoints_coco17: Vec<[f32; 3]>,
    /// Joint angles θ = arccos(BA·BC / |BA||BC|) at B, degrees: `{side}_shoulder` (A hip, B shoulder,
    /// C elbow), `{side}_elbow` (shoulder, elbow, wrist), `{side}_hip` (shoulder, hip, knee),
    /// `{side}_knee` (hip, knee, ankle).
    pub joint_angles_deg: BTreeMap<String, f32>,
    /// Per foot (`left`, `right`): on the ground (ankle or toe within 2 cm of its standing height).
    pub foot_contact: BTreeMap<String, bool>,
    /// Walking speed over the floor, m/s (0 standing).
    pub speed_mps: f32,
    /// Heading of the chest's forward axis about world +Z, radians in (−π, π].
    pub torso_yaw_world_rad: f32,
    /// Heading of the head's forward axis about world +Z, radians in (−π, π].
    pub head_yaw_world_rad: f32,
    /// The exercise being performed (`shoulder_abduction`, `shoulder_flexion`, `elbow_flexion`), or
    /// `none`.
    pub exercise: String,
    /// The exercise's commanded angle now, degrees (0 with `none`): the shoulder's elevation from the
    /// hanging arm, or the elbow's flexion from straight.
    pub exercise_commanded_deg: f32,
}

/// One message on `/labels/people`: all people of one sweep of one sensor.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PeopleLabels {
    /// Sensor name, as in the topic `/sensors/<sensor>/points`.
    pub sensor: String,
    /// Sweep index of this sensor, from 0.
    pub sweep: u64,
    /// Time of the sweep's first ray, nanoseconds since the scenario start.
    pub t_start_ns: u64,
    /// End of the sweep (the next sweep's start), nanoseconds since the scenario start.
    pub t_end_ns: u64,
    /// The people in the world during this sweep, sorted by id (seen or not: see `num_points`).
    pub people: Vec<PersonLabel>,
}

impl PersonLabel {
    /// The label of one person as a sweep saw them, with their phenotype.
    pub fn new(o: &PersonObservation, phenotype: &Phenotype) -> PersonLabel {
        PersonLabel {
            id: o.id.get(),
            t_ns: o.t_nanos.as_nanos(),
            sex: phenotype.sex.name().to_string(),
            age_years: phenotype.age_years,
            stature_m: phenotype.stature_m,
            mass_kg: phenotype.mass_kg,
            position_world: o.position_world.to_array(),
            position_sensor: o.position_sensor.to_array(),
            distance_m: o.distance_m,
            ground_distance_m: o.ground_distance_m,
            yaw_world_rad: o.state.yaw_rad,
            body_angle_rad: o.body_angle_rad,
            posture: o.state.posture.name().to_string(),
            num_points: o.num_points,
            joints: Joint::ALL
                .iter()
                .map(|j| (j.name().to_string(), o.joints_world[j.index()].to_array()))
                .collect(),
            keypoints_coco17: o.keypoints_coco17.iter().map(|k| k.to_array()).collect(),
            joint_angles_deg: JOINT_ANGLES
                .iter()
                .zip(o.joint_angles_deg)
                .map(|((name, ..), a)| (name.to_string(), a))
                .collect(),
            foot_contact: [("left", o.foot_contact[0]), ("right", o.foot_contact[1])]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            speed_mps: o.state.speed_mps,
            torso_yaw_world_rad: o.torso_yaw_world_rad,
            head_yaw_world_rad: o.head_yaw_world_rad,
            exercise: o.exercise.map_or("none", |(name, _)| name).to_string(),
            exercise_commanded_deg: o.exercise.map_or(0.0, |(_, angle)| angle),
        }
    }
}

impl PeopleLabels {
    /// The labels of one captured sweep: everyone in `world` as it saw them.
    pub fn new(world: &World, capture: &SweepCapture) -> PeopleLabels {
        let sweep = &capture.sweep;
        PeopleLabels {
            sensor: capture.sensor.to_string(),
            sweep: sweep.index,
            t_start_ns: sweep.t_start.as_nanos(),
            t_end_ns: sweep.t_end.as_nanos(),
            people: capture
                .seen
                .iter()
                .map(|o| PersonLabel::new(o, &world.people[o.person].body.phenotype))
                .collect(),
        }
    }

    /// The first field holding a NaN or infinity, as a path like `people[2].joints.head[1]`.
    /// JSON has no NaN: serde_json would silently write `null`, which does not read back.
    pub(crate) fn first_non_finite(&self) -> Option<String> {
        for (i, p) in self.people.iter().enumerate() {
            let scalars = [
                ("age_years", p.age_years),
                ("stature_m", p.stature_m),
                ("mass_kg", p.mass_kg),
                ("distance_m", p.distance_m),
                ("ground_distance_m", p.ground_distance_m),
                ("yaw_world_rad", p.yaw_world_rad),
                ("body_angle_rad", p.body_angle_rad),
                ("speed_mps", p.speed_mps),
                ("torso_yaw_world_rad", p.torso_yaw_world_rad),
                ("head_yaw_world_rad", p.head_yaw_world_rad),
                ("exercise_commanded_deg", p.exercise_commanded_deg),
            ];
            if let Some((name, _)) = scalars.iter().find(|(_, v)| !v.is_finite()) {
                return Some(format!("people[{i}].{name}"));
            }
            let vectors = [
                ("position_world", &p.position_world),
                ("position_sensor", &p.position_sensor),
            ];
            for (name, v) in vectors {
                if let Some(k) = v.iter().position(|c| !c.is_finite()) {
                    return Some(format!("people[{i}].{name}[{k}]"));
                }
            }
            for (joint, v) in &p.joints {
                if let Some(k) = v.iter().position(|c| !c.is_finite()) {
                    return Some(format!("people[{i}].joints.{joint}[{k}]"));
                }
            }
            for (n, v) in p.keypoints_coco17.iter().enumerate() {
                if let Some(k) = v.iter().position(|c| !c.is_finite()) {
                    return Some(format!("people[{i}].keypoints_coco17[{n}][{k}]"));
                }
            }
            for (name, v) in &p.joint_angles_deg {
                if !v.is_finite() {
                    return Some(format!("people[{i}].joint_angles_deg.{name}"));
                }
            }
        }
        None
    }
}

/// A 3-vector of metres, described by `what`.
fn vec3_m(what: &str) -> Value {
    json!({
        "type": "array",
        "items": { "type": "number" },
        "minItems": 3,
        "maxItems": 3,
        "description": what,
    })
}

/// The JSON Schema (draft 2020-12) of a [`PeopleLabels`] message, as written into MCAP files
/// with schema encoding `jsonschema`. Every property has a `description` giving its unit and
/// frame; every property is required and no others are allowed.
pub fn people_labels_json_schema() -> Value {
    let person = json!({
        "type": "object",
        "description": "One person's ground truth for one sweep. The position point is the body-frame origin: the floor point between the feet.",
        "additionalProperties": false,
        "required": [
            "id", "t_ns", "sex", "age_years", "stature_m", "mass_kg", "position_world", "position_sensor",
            "distance_m", "ground_distance_m", "yaw_world_rad", "body_angle_rad", "posture",
            "num_points", "joints", "keypoints_coco17", "joint_angles_deg", "foot_contact", "speed_mps",
            "torso_yaw_world_rad", "head_yaw_world_rad", "exercise", "exercise_commanded_deg"
        ],
        "properties": {
            "id": {
                "type": "integer", "minimum": 1,
                "description": "Person id (unitless); equals the `instance` field of this person's points."
            },
            "sex": { "type": "string", "enum": ["female", "male"], "description": "Sex of the body model (unitless)." },
            "t_ns": { "type": "integer", "minimum": 0, "description": "Instant the label describes (when the sweep's head points at the person), nanoseconds since the scenario start." },
            "age_years": { "type": "number", "description": "Age, years." },
            "stature_m": { "type": "number", "description": "Standing height, metres." },
            "mass_kg": { "type": "number", "description": "Body mass, kilograms." },
            "position_world": vec3_m("Position point [x, y, z] in the world frame (+Z up), metres."),
            "position_sensor": vec3_m("Position point [x, y, z] in the sensor frame (REP-103: x forward, y left, z up), metres."),
            "distance_m": { "type": "number", "description": "3D distance from the sensor origin to the position point, metres." },
            "ground_distance_m": { "type": "number", "description": "Distance from the sensor origin to the position point in the world xy plane, metres." },
            "yaw_world_rad": { "type": "number", "description": "Heading of the body's +x (forward) axis about world +Z, radians in (-pi, pi]." },
            "body_angle_rad": { "type": "number", "description": "Angle about world +Z from the line of sight (person to sensor) to the body's facing direction, radians in (-pi, pi]; 0 = facing the sensor." },
            "posture": { "type": "string", "description": "Posture name from the scenario (unitless), e.g. \"standing\"." },
            "num_points": { "type": "integer", "minimum": 0, "description": "Number of this sweep's points whose instance is this person (count)." },
            "joints": {
                "type": "object",
                "description": "Joint positions keyed by joint name, each [x, y, z] in the world frame, metres.",
                "additionalProperties": vec3_m("Joint position [x, y, z] in the world frame, metres.")
            },
            "keypoints_coco17": {
                "type": "array",
                "minItems": 17,
                "maxItems": 17,
                "description": "The 17 COCO keypoints in COCO order: nose, left_eye, right_eye, left_ear, right_ear, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee, right_knee, left_ankle, right_ankle; each [x, y, z] in the world frame, metres. Face points ride on the head; the others are the skeleton's joint centres.",
                "items": vec3_m("Keypoint [x, y, z] in the world frame, metres.")
            },
            "joint_angles_deg": {
                "type": "object",
                "description": "Joint angles theta = arccos(BA.BC / |BA||BC|) at B, degrees in [0, 180], from the joint centres: {side}_shoulder (A hip, B shoulder, C elbow), {side}_elbow (A shoulder, B elbow, C wrist), {side}_hip (A shoulder, B hip, C knee), {side}_knee (A hip, B knee, C ankle); side is left or right.",
                "additionalProperties": { "type": "number", "description": "Angle, degrees." }
            },
            "foot_contact": {
                "type": "object",
                "description": "Per foot (left, right): true while the foot is on the ground, i.e. its ankle or toe joint is within 2 cm of its standing height.",
                "additionalProperties": { "type": "boolean", "description": "On the ground (true) or in the air (false)." }
            },
            "speed_mps": { "type": "number", "description": "Walking speed over the floor, metres per second (0 standing)." },
            "torso_yaw_world_rad": { "type": "number", "description": "Heading of the chest's forward axis about world +Z, radians in (-pi, pi]." },
            "head_yaw_world_rad": { "type": "number", "description": "Heading of the head's forward axis about world +Z, radians in (-pi, pi]." },
            "exercise": { "type": "string", "description": "The exercise being performed (unitless): shoulder_abduction, shoulder_flexion, elbow_flexion, or none." },
            "exercise_commanded_deg": { "type": "number", "description": "The exercise's commanded angle now, degrees (0 with none): the shoulder's elevation from the hanging arm, or the elbow's flexion from straight." }
        }
    });
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$comment": format!("bodyscan label schema version {PEOPLE_LABELS_SCHEMA_VERSION}"),
        "title": PEOPLE_LABELS_SCHEMA_NAME,
        "description": "Ground truth for all people of one sweep of one sensor. Times are nanoseconds since the scenario start.",
        "type": "object",
        "additionalProperties": false,
        "required": ["sensor", "sweep", "t_start_ns", "t_end_ns", "people"],
        "properties": {
            "sensor": { "type": "string", "description": "Sensor name (unitless), as in the topic /sensors/<sensor>/points." },
            "sweep": { "type": "integer", "minimum": 0, "description": "Sweep index of this sensor, from 0 (count)." },
            "t_start_ns": { "type": "integer", "minimum": 0, "description": "Time of the sweep's first ray, nanoseconds since the scenario start." },
            "t_end_ns": { "type": "integer", "minimum": 0, "description": "End of the sweep (the next sweep's start), nanoseconds since the scenario start." },
            "people": {
                "type": "array",
                "description": "The people in the world during this sweep, sorted by id.",
                "items": person
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_labels() -> PeopleLabels {
        let mut joints = BTreeMap::new();
        joints.insert("head".to_string(), [1.0, 2.0, 1.7]);
        joints.insert("pelvis".to_string(), [1.0, 2.0, 1.0]);
        PeopleLabels {
            sensor: "front".to_string(),
            sweep: 3,
            t_start_ns: 300_000_000,
            t_end_ns: 399_999_000,
            people: vec![PersonLabel {
                id: 1,
                t_ns: 350_000_000,
                sex: "female".to_string(),
                age_years: 34.0,
                stature_m: 1.68,
                mass_kg: 61.5,
                position_world: [1.0, 2.0, 0.0],
                position_sensor: [2.0, -0.5, -1.2],
                distance_m: 2.4,
                ground_distance_m: 2.06,
                yaw_world_rad: 0.5,
                body_angle_rad: -2.9,
                posture: "standing".to_string(),
                num_points: 42,
                joints,
                keypoints_coco17: vec![[1.0, 2.0, 1.6]; 17],
                joint_angles_deg: [("left_elbow".to_string(), 170.0)].into_iter().collect(),
                foot_contact: [("left".to_string(), true), ("right".to_string(), false)]
                    .into_iter()
                    .collect(),
                speed_mps: 1.3,
                torso_yaw_world_rad: 0.2,
                head_yaw_world_rad: 0.3,
                exercise: "none".to_string(),
                exercise_commanded_deg: 0.0,
            }],
        }
    }

    /// Walks a serialized value and its schema together; collects every mismatch.
    fn compare(value: &Value, schema: &Value, at: &str, problems: &mut Vec<String>) {
        match value {
            Value::Object(map) => {
                if let Some(props) = schema.get("properties").and_then(Value::as_object) {
                    for (key, v) in map {
                        match props.get(key) {
                            Some(s) => compare(v, s, &format!("{at}.{key}"), problems),
                            None => problems.push(format!("{at}.{key} is not in the schema")),
                        }
                    }
                    for (key, s) in props {
                        if !map.contains_key(key) {
                            problems.push(format!("schema field {at}.{key} is not serialized"));
                        }
                        let described = s
                            .get("description")
                            .and_then(Value::as_str)
                            .is_some_and(|d| !d.is_empty());
                        if !described {
                            problems.push(format!("schema field {at}.{key} has no description"));
                        }
                    }
                    let required: Vec<&str> = schema
                        .get("required")
                        .and_then(Value::as_array)
                        .map(|r| r.iter().filter_map(Value::as_str).collect())
                        .unwrap_or_default();
                    for key in props.keys() {
                        if !required.contains(&key.as_str()) {
                            problems.push(format!("schema field {at}.{key} is not required"));
                        }
                    }
                } else if let Some(item) = schema.get("additionalProperties") {
                    // A map (joints): every entry follows the value schema.
                    for (key, v) in map {
                        compare(v, item, &format!("{at}.{key}"), problems);
                    }
                } else {
                    problems.push(format!(
                        "{at} is an object but the schema has no properties"
                    ));
                }
            }
            Value::Array(items) => match schema.get("items") {
                Some(s) => {
                    for (i, v) in items.iter().enumerate() {
                        compare(v, s, &format!("{at}[{i}]"), problems);
                    }
                }
                None => problems.push(format!("{at} is an array but the schema has no items")),
            },
            Value::Number(n) => {
                let ty = schema.get("type").and_then(Value::as_str);
                let ok = match ty {
                    Some("integer") => n.is_u64() || n.is_i64(),
                    Some("number") => true,
                    _ => false,
                };
                if !ok {
                    problems.push(format!("{at} is {n} but the schema type is {ty:?}"));
                }
            }
            Value::String(_) => {
                if schema.get("type").and_then(Value::as_str) != Some("string") {
                    problems.push(format!("{at} is a string but the schema says otherwise"));
                }
            }
            Value::Bool(_) => {
                if schema.get("type").and_then(Value::as_str) != Some("boolean") {
                    problems.push(format!("{at} is a boolean but the schema says otherwise"));
                }
            }
            other => problems.push(format!("{at} has unexpected JSON value {other}")),
        }
    }

    #[test]
    fn schema_and_serialized_labels_have_the_same_fields() {
        let value = serde_json::to_value(sample_labels()).expect("labels serialize");
        let mut problems = Vec::new();
        compare(&value, &people_labels_json_schema(), "$", &mut problems);
        assert!(problems.is_empty(), "{problems:#?}");
    }

    #[test]
    fn schema_comparison_catches_a_missing_field() {
        // The walker itself must be able to fail, or the test above proves nothing.
        let mut value = serde_json::to_value(sample_labels()).expect("labels serialize");
        value["people"][0]["extra_m"] = json!(1.0);
        let mut problems = Vec::new();
        compare(&value, &people_labels_json_schema(), "$", &mut problems);
        assert_eq!(problems, vec!["$.people[0].extra_m is not in the schema"]);
    }

    #[test]
    fn schema_is_draft_2020_12() {
        let schema = people_labels_json_schema();
        assert_eq!(
            schema["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
        assert_eq!(schema["title"], PEOPLE_LABELS_SCHEMA_NAME);
    }

    #[test]
    fn labels_round_trip_through_json() {
        let labels = sample_labels();
        let bytes = serde_json::to_vec(&labels).expect("serialize");
        let back: PeopleLabels = serde_json::from_slice(&bytes).expect("deserialize");
        assert_eq!(back, labels);
    }

    #[test]
    fn non_finite_values_are_found_by_path() {
        let mut labels = sample_labels();
        assert_eq!(labels.first_non_finite(), None);
        labels.people[0]
            .joints
            .insert("head".to_string(), [0.0, f32::NAN, 0.0]);
        assert_eq!(
            labels.first_non_finite().as_deref(),
            Some("people[0].joints.head[1]")
        );
        labels.people[0].distance_m = f32::INFINITY;
        assert_eq!(
            labels.first_non_finite().as_deref(),
            Some("people[0].distance_m")
        );
    }
}
