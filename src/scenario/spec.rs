//! The scenario file's keys, their defaults, units and allowed ranges. README.md's scenario reference
//! documents the same keys; keep the two together.

use std::path::Path;

use serde::Deserialize;

use bodyscan_human::{Looks, Population, Sex};
use bodyscan_sensors::{BuiltInProfile, RotatingLidarProfile};

use crate::bodies::BodySource;

use super::{KeyPath, Problem};

/// A whole scenario.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Simulated time, seconds.
    pub duration_s: f64,
    /// Seed of every random stream (crowd, noise).
    #[serde(default)]
    pub seed: u64,
    /// Floor, walls, props.
    #[serde(default)]
    pub environment: Environment,
    /// People listed one by one.
    #[serde(default)]
    pub people: Vec<PersonSpec>,
    /// People drawn at random (after the listed ones).
    #[serde(default)]
    pub crowd: Option<CrowdSpec>,
    /// What carries the sensors.
    #[serde(default)]
    pub platform: PlatformSpec,
    /// Rotating LiDARs and planar scanners.
    #[serde(default)]
    pub sensors: Vec<SensorSpec>,
    /// Vertical scanners on pan mounts, with mirrors (seed 002's device).
    #[serde(default)]
    pub pan_scanners: Vec<PanScannerSpec>,
    /// Pinhole and depth cameras.
    #[serde(default)]
    pub cameras: Vec<CameraSpec>,
    /// IMUs on people's body segments.
    #[serde(default)]
    pub imus: Vec<ImuSpec>,
    /// Sets of IMUs, one per segment, on a person (default: seed 004's 10 segments).
    #[serde(default)]
    pub imu_sets: Vec<ImuSetSpec>,
    /// What is written.
    #[serde(default)]
    pub output: OutputSpec,
}

/// Kind of space.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum EnvironmentKind {
    /// A floor only.
    Open,
    /// A floor with four walls.
    #[default]
    Room,
    /// A large room (the same geometry; the name documents intent).
    Hall,
}

/// The static world. The floor is centred on the world origin.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// `open`, `room` or `hall`.
    #[serde(default)]
    pub kind: EnvironmentKind,
    /// Floor size along world x and y, metres (walls stand on its edges).
    #[serde(default = "default_room_size")]
    pub size_m: [f32; 2],
    /// Wall height, metres.
    #[serde(default = "default_wall_height")]
    pub wall_height_m: f32,
    /// Wall thickness, metres.
    #[serde(default = "default_wall_thickness")]
    pub wall_thickness_m: f32,
    /// Floor diffuse reflectance, [0, 1].
    #[serde(default = "default_floor_reflectance")]
    pub floor_reflectance: f32,
    /// Wall diffuse reflectance, [0, 1].
    #[serde(default = "default_wall_reflectance")]
    pub wall_reflectance: f32,
    /// Static meshes from glTF files.
    #[serde(default)]
    pub props: Vec<PropSpec>,
    /// Boxes standing on the floor (a chair seat, a table, a cupboard).
    #[serde(default)]
    pub boxes: Vec<BoxSpec>,
}

/// A box standing on the floor.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Edge lengths along its own x, y and z, metres.
    pub size_m: [f32; 3],
    /// Floor point under its centre (world x, y), metres.
    pub position_m: [f32; 2],
    /// Turn about world +Z, degrees.
    #[serde(default)]
    pub yaw_deg: f32,
    /// Diffuse reflectance, [0, 1].
    #[serde(default = "half")]
    pub reflectance: f32,
}

impl Default for Environment {
    fn default() -> Self {
        Environment {
            kind: EnvironmentKind::Room,
            size_m: default_room_size(),
            wall_height_m: default_wall_height(),
            wall_thickness_m: default_wall_thickness(),
            floor_reflectance: default_floor_reflectance(),
            wall_reflectance: default_wall_reflectance(),
            props: Vec::new(),
            boxes: Vec::new(),
        }
    }
}

fn default_room_size() -> [f32; 2] {
    [10.0, 8.0]
}
fn default_wall_height() -> f32 {
    3.0
}
fn default_wall_thickness() -> f32 {
    0.2
}
fn default_floor_reflectance() -> f32 {
    0.3
}
fn default_wall_reflectance() -> f32 {
    0.6
}

/// A static mesh from a glTF 2.0 file (`.glb` or `.gltf`, +Y up as glTF defines; converted to +Z up).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PropSpec {
    /// Path, relative to the scenario file's folder.
    pub file: String,
    /// Position of the mesh origin, world frame, metres.
    #[serde(default)]
    pub position_m: [f32; 3],
    /// Turn about world +Z, degrees.
    #[serde(default)]
    pub yaw_deg: f32,
    /// Uniform scale.
    #[serde(default = "one")]
    pub scale: f32,
    /// Diffuse reflectance, [0, 1].
    #[serde(default = "half")]
    pub reflectance: f32,
}

fn one() -> f32 {
    1.0
}
fn half() -> f32 {
    0.5
}

/// A path on the floor walked at constant speed.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WalkSpec {
    /// Floor points (world x, y), metres; at least two.
    pub waypoints_m: Vec<[f32; 2]>,
    /// Speed, m/s.
    pub speed_mps: f32,
    /// Return to the first waypoint and loop (else stop at the last).
    #[serde(default)]
    pub closed: bool,
}

/// One listed person.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonSpec {
    /// `female` or `male`.
    pub sex: Sex,
    /// Where the body comes from: `procedural` (built in code) or `makehuman` (the MakeHuman body, its
    /// sliders searched to the stature and mass).
    #[serde(default)]
    pub source: BodySource,
    /// The glTF file of a `source = "gltf"` body, relative to the scenario.
    #[serde(default)]
    pub body_file: Option<String>,
    /// What the person wears and carries: `{ hair = "none" | "short" | "long", skirt, coat, backpack,
    /// shoulder_bag, hair_reflectance, garment_reflectance, bag_reflectance }`; default nothing.
    #[serde(default)]
    pub looks: Looks,
    /// Standing height, metres; default the ANSUR II mean for the sex.
    #[serde(default)]
    pub stature_m: Option<f32>,
    /// Mass, kg; default the ANSUR II mean BMI for the sex at this stature.
    #[serde(default)]
    pub mass_kg: Option<f32>,
    /// Age, years.
    #[serde(default = "default_age")]
    pub age_years: f32,
    /// Where a standing person stands (world x, y), metres. Exactly one of this and `walk`.
    #[serde(default)]
    pub position_m: Option<[f32; 2]>,
    /// Facing of a standing person, degrees counter-clockwise from world +x.
    #[serde(default)]
    pub yaw_deg: f32,
    /// A walked path. Exactly one of this and `position_m`.
    #[serde(default)]
    pub walk: Option<WalkSpec>,
    /// Diffuse reflectance of clothing, [0, 1].
    #[serde(default = "default_clothing")]
    pub clothing_reflectance: f32,
    /// Diffuse reflectance of skin, [0, 1].
    #[serde(default = "default_skin")]
    pub skin_reflectance: f32,
    /// Postures in time order, at `position_m`, or at the end of `walk` (an open path walked first).
    #[serde(default)]
    pub postures: Vec<PostureStepSpec>,
    /// Length of each change of posture, seconds.
    #[serde(default = "default_transition")]
    pub transition_s: f32,
}

fn default_transition() -> f32 {
    0.8
}

/// Posture names in scenarios.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PostureName {
    /// Upright, arms relaxed.
    Standing,
    /// On a chair (thighs level at knee height: put a box of that height under them).
    SittingChair,
    /// On the floor, legs straight ahead.
    SittingFloor,
    /// Both arms forward and up.
    Reaching,
    /// A deep squat.
    Squatting,
    /// On the back on the floor.
    Lying,
    /// Seed 000: arms raised sideways and back.
    ShoulderAbduction,
    /// Seed 000: arms raised forwards and back.
    ShoulderFlexion,
    /// Seed 000: forearms raised and back.
    ElbowFlexion,
}

/// One step of a posture sequence.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostureStepSpec {
    /// The posture.
    pub posture: PostureName,
    /// When it starts, seconds from the scenario start (f64, as the posture schedule keeps it).
    pub at_s: f64,
    /// Exercises: full range, degrees (default 170 for the shoulder, 140 for the elbow).
    #[serde(default)]
    pub range_deg: Option<f32>,
    /// Exercises: one repetition out and back, seconds.
    #[serde(default = "default_period")]
    pub period_s: f32,
    /// Exercises: `left`, `right` or `both` arms.
    #[serde(default)]
    pub arms: ArmsName,
    /// Turn to this facing (degrees counter-clockwise from world +x) during the change; default: keep.
    #[serde(default)]
    pub yaw_deg: Option<f32>,
}

/// Which arms an exercise moves.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ArmsName {
    /// The left arm.
    Left,
    /// The right arm.
    Right,
    /// Both arms.
    #[default]
    Both,
}

fn default_period() -> f32 {
    4.0
}

fn default_age() -> f32 {
    35.0
}
fn default_clothing() -> f32 {
    0.4
}
fn default_skin() -> f32 {
    0.5
}

/// People drawn from the seed: ANSUR II statures and BMIs per sex, positions uniform in an area at least
/// `min_separation_m` apart, walkers pacing between two random points of the area.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrowdSpec {
    /// How many.
    pub count: u32,
    /// Body source of every crowd member.
    #[serde(default)]
    pub source: BodySource,
    /// Population sex, age, stature and mass are drawn from (`ansur2`, `civilian`, `children`); without
    /// it, ANSUR II statures and BMIs at ages 18 – 70.
    #[serde(default)]
    pub population: Option<Population>,
    /// Draw each member's looks (hair, skirt, coat, backpack, shoulder bag) from the seed.
    #[serde(default)]
    pub looks: bool,
    /// Corner of the area with the smallest x and y (world), metres.
    pub area_min_m: [f32; 2],
    /// Opposite corner, metres.
    pub area_max_m: [f32; 2],
    /// Share of women, [0, 1].
    #[serde(default = "half")]
    pub female_fraction: f32,
    /// Share of walkers, [0, 1] (the rest stand).
    #[serde(default = "half")]
    pub walking_fraction: f32,
    /// Walking speeds are uniform in this range, m/s.
    #[serde(default = "default_speeds")]
    pub speed_mps: [f32; 2],
    /// Smallest distance between two people's start points, metres.
    #[serde(default = "default_separation")]
    pub min_separation_m: f32,
    /// Nobody starts closer than this to the platform's start, metres.
    #[serde(default = "default_clearance")]
    pub sensor_clearance_m: f32,
}

fn default_speeds() -> [f32; 2] {
    [0.8, 1.6]
}
fn default_separation() -> f32 {
    0.8
}
fn default_clearance() -> f32 {
    1.0
}

/// The platform the sensors are mounted on (its frame: x forward, y left, z up; origin on the floor).
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PlatformSpec {
    /// Where a static platform stands (world x, y), metres.
    #[serde(default)]
    pub position_m: [f32; 2],
    /// Heading of a static platform, degrees counter-clockwise from world +x.
    #[serde(default)]
    pub yaw_deg: f32,
    /// A path driven at constant speed, facing the direction of travel (replaces position and yaw).
    #[serde(default)]
    pub path: Option<WalkSpec>,
}

/// One rotating LiDAR.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Frame and topic name: `/sensors/<name>/points` (letters, digits, `_`, `-`).
    pub name: String,
    /// Built-in profile name (see `bodyscan profiles`) or a path to a profile TOML relative to the scenario.
    pub profile: String,
    /// Rotation rate, Hz (one of the profile's rates).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Columns per revolution; default what the rate gives.
    #[serde(default)]
    pub columns: Option<u32>,
    /// Range noise and dropout.
    #[serde(default = "yes")]
    pub noise: bool,
    /// Mount position on the platform, metres.
    pub position_m: [f32; 3],
    /// Mount orientation: roll, pitch, yaw in degrees (ROS rpy).
    #[serde(default)]
    pub rpy_deg: [f32; 3],
}

fn default_rate() -> f64 {
    10.0
}
fn yes() -> bool {
    true
}

/// A vertical planar scanner on a pan mount, with mirrors (seed 002's device).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanScannerSpec {
    /// Frame and topic name: `/sensors/<name>/points`, `/swing`, `/scan`, `/scan_labels`.
    pub name: String,
    /// Built-in device profile (see `bodyscan profiles`) or a path to one, relative to the scenario.
    #[serde(default = "default_pan_device")]
    pub device: String,
    /// The pan axis's foot on the platform, at the scanner's centre height, metres.
    pub position_m: [f32; 3],
    /// The device frame's heading on the platform (pan angle 0), degrees.
    #[serde(default)]
    pub yaw_deg: f32,
    /// Mirrors fitted; `false` removes them (for comparison).
    #[serde(default = "yes")]
    pub mirrors: bool,
    /// Range noise and dropout.
    #[serde(default = "yes")]
    pub noise: bool,
    /// How the head is steered.
    #[serde(default)]
    pub pan: PanSpec,
}

fn default_pan_device() -> String {
    "seed002_pan_mirrors".to_string()
}

/// How a pan head is steered.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum PanControlName {
    /// Seed 002's Algorithm 1 across the followed person.
    #[default]
    Swing,
    /// Held at `angle_deg`.
    Fixed,
}

/// Where a swinging pan head gets its target.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum PanTargetName {
    /// The followed person's true position.
    #[default]
    GroundTruth,
    /// Seed 002's hip tracker on the horizontal scan of the planar sensor `tracker_sensor`.
    Tracker,
}

/// A pan head's controller.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanSpec {
    /// `swing` (Algorithm 1) or `fixed`.
    #[serde(default)]
    pub control: PanControlName,
    /// The fixed angle, or where a swing starts, degrees.
    #[serde(default)]
    pub angle_deg: f32,
    /// Speed inside the swing range, degrees per second.
    #[serde(default = "default_slow")]
    pub slow_deg_s: f32,
    /// Speed back into the range, degrees per second.
    #[serde(default = "default_fast")]
    pub fast_deg_s: f32,
    /// Body width the swing covers at the person, metres.
    #[serde(default = "one")]
    pub body_width_m: f32,
    /// `ground_truth` or `tracker`.
    #[serde(default)]
    pub target: PanTargetName,
    /// With `target = "tracker"`: the planar sensor (a `[[sensors]]` name) whose scans it tracks on.
    #[serde(default)]
    pub tracker_sensor: Option<String>,
    /// Id of the person followed with `target = "ground_truth"` (and scored against with a tracker).
    #[serde(default = "first_person")]
    pub person: u32,
    /// How often the target is updated, Hz (the tracking LiDAR's rate).
    #[serde(default = "default_target_rate")]
    pub target_rate_hz: f64,
}

impl Default for PanSpec {
    fn default() -> Self {
        PanSpec {
            control: PanControlName::Swing,
            angle_deg: 0.0,
            slow_deg_s: default_slow(),
            fast_deg_s: default_fast(),
            body_width_m: 1.0,
            target: PanTargetName::GroundTruth,
            tracker_sensor: None,
            person: 1,
            target_rate_hz: default_target_rate(),
        }
    }
}

fn default_slow() -> f32 {
    15.0
}
fn default_fast() -> f32 {
    60.0
}
fn first_person() -> u32 {
    1
}
fn default_target_rate() -> f64 {
    40.0
}

/// An IMU strapped to a body segment.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSpec {
    /// Frame and topic name: `/sensors/<name>/imu`.
    pub name: String,
    /// Id of the person wearing it (listed people are 1, 2, … in file order; a crowd follows them).
    pub person: u32,
    /// The joint that turns the segment, e.g. `pelvis`, `left_knee` (the shank), `right_elbow` (the forearm).
    pub segment: String,
    /// Built-in IMU profile: `xsens_mtw` or `bosch_bno055`.
    pub profile: String,
    /// Sample rate, Hz; default the profile's.
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// White noise and bias random walk.
    #[serde(default = "yes")]
    pub noise: bool,
}

/// Seed 004's 10 IMU segments, named by the joint that turns each: pelvis, chest, upper arms, forearms,
/// thighs, shanks.
pub const SEED004_SEGMENTS: [&str; 10] = [
    "pelvis",
    "chest",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
];

/// One IMU per segment on a person; each is named `<prefix>_<person>_<segment>`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSetSpec {
    /// Id of the person wearing them.
    pub person: u32,
    /// Built-in IMU profile.
    pub profile: String,
    /// Segments (joint names); default [`SEED004_SEGMENTS`].
    #[serde(default)]
    pub segments: Option<Vec<String>>,
    /// Name prefix.
    #[serde(default = "default_imu_prefix")]
    pub prefix: String,
    /// Sample rate, Hz; default the profile's.
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// White noise and bias random walk.
    #[serde(default = "yes")]
    pub noise: bool,
}

fn default_imu_prefix() -> String {
    "imu".to_string()
}

impl Scenario {
    /// Every IMU: the listed ones, then the sets expanded, with the key path each came from.
    pub fn all_imus(&self) -> Vec<(KeyPath, ImuSpec)> {
        let mut all: Vec<(KeyPath, ImuSpec)> = self
            .imus
            .iter()
            .enumerate()
            .map(|(i, s)| (root("imus").index(i), s.clone()))
            .collect();
        for (i, set) in self.imu_sets.iter().enumerate() {
            let segments: Vec<String> = set
                .segments
                .clone()
                .unwrap_or_else(|| SEED004_SEGMENTS.iter().map(|s| s.to_string()).collect());
            for segment in segments {
                all.push((
                    root("imu_sets").index(i),
                    ImuSpec {
                        name: format!("{}_{}_{}", set.prefix, set.person, segment),
                        person: set.person,
                        segment,
                        profile: set.profile.clone(),
                        rate_hz: set.rate_hz,
                        noise: set.noise,
                    },
                ));
            }
        }
        all
    }
}

/// What a run writes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Bound on |pose time − firing time| for rays that meet people, milliseconds.
    #[serde(default = "default_pose_error")]
    pub max_pose_error_ms: f64,
    /// Write the `/scene` channel (skeletons and boxes).
    #[serde(default = "yes")]
    pub scene: bool,
    /// Also write every camera frame as files beside the MCAP (PNG colour and masks, EXR depth).
    #[serde(default)]
    pub camera_files: bool,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            max_pose_error_ms: default_pose_error(),
            scene: true,
            camera_files: false,
        }
    }
}

fn default_pose_error() -> f64 {
    5.0
}

fn root(key: &str) -> KeyPath {
    KeyPath::default().key(key)
}

/// Collects range problems.
struct Checker {
    problems: Vec<Problem>,
}

impl Checker {
    /// `value` must lie in `[lo, hi]`; printed as the file has it (an f32 is not widened to 3.0999999…).
    fn range<T: Into<f64> + std::fmt::Display + Copy>(
        &mut self,
        path: KeyPath,
        value: T,
        lo: f64,
        hi: f64,
        unit: &str,
    ) {
        let v: f64 = value.into();
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            self.problems.push(Problem::new(
                path,
                format!("{value} is out of range: use {lo} to {hi}{unit}"),
            ));
        }
    }

    /// A name that becomes a topic component and a frame id.
    fn frame_name(&mut self, path: KeyPath, name: &str) {
        let ok = !name.is_empty()
            && name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
        if !ok {
            self.problems.push(Problem::new(
                path,
                format!(
                    "{name:?}: use letters, digits, _ and - only (it becomes a topic and a frame)"
                ),
            ));
        }
    }

    fn finite(&mut self, path: KeyPath, values: &[f32]) {
        if values.iter().any(|v| !v.is_finite() || v.abs() > 1e5) {
            self.problems.push(Problem::new(
                path,
                format!("{values:?} must be finite and within ±100 km"),
            ));
        }
    }

    fn walk(&mut self, path: &KeyPath, w: &WalkSpec, max_speed: f64) {
        if w.waypoints_m.len() < 2 {
            self.problems.push(Problem::new(
                path.key("waypoints_m"),
                format!(
                    "{} waypoint(s): a path needs at least two",
                    w.waypoints_m.len()
                ),
            ));
        }
        for (i, p) in w.waypoints_m.iter().enumerate() {
            self.finite(path.key("waypoints_m").index(i), p);
        }
        let length: f32 = w
            .waypoints_m
            .windows(2)
            .map(|p| (glam::Vec2::from(p[1]) - glam::Vec2::from(p[0])).length())
            .sum();
        if w.waypoints_m.len() >= 2 && length <= 1e-3 {
            self.problems.push(Problem::new(
                path.key("waypoints_m"),
                "the waypoints are all at one place: a path needs length",
            ));
        }
        self.range(path.key("speed_mps"), w.speed_mps, 0.01, max_speed, " m/s");
    }
}

impl Scenario {
    /// Every range and consistency problem; empty if the scenario can run. `base_dir` resolves asset paths.
    pub fn check(&self, base_dir: &Path) -> Vec<Problem> {
        let mut c = Checker {
            problems: Vec::new(),
        };
        c.range(root("duration_s"), self.duration_s, 0.001, 86_400.0, " s");

        let e = &self.environment;
        let env = root("environment");
        for (i, s) in e.size_m.iter().enumerate() {
            c.range(env.key("size_m").index(i), *s, 0.5, 10_000.0, " m");
        }
        c.range(env.key("wall_height_m"), e.wall_height_m, 0.1, 100.0, " m");
        c.range(
            env.key("wall_thickness_m"),
            e.wall_thickness_m,
            0.01,
            10.0,
            " m",
        );
        c.range(
            env.key("floor_reflectance"),
            e.floor_reflectance,
            0.0,
            1.0,
            "",
        );
        c.range(
            env.key("wall_reflectance"),
            e.wall_reflectance,
            0.0,
            1.0,
            "",
        );
        for (i, b) in e.boxes.iter().enumerate() {
            let path = env.key("boxes").index(i);
            for (k, v) in b.size_m.iter().enumerate() {
                c.range(path.key("size_m").index(k), *v, 0.01, 100.0, " m");
            }
            c.finite(path.key("position_m"), &b.position_m);
            c.range(path.key("reflectance"), b.reflectance, 0.0, 1.0, "");
        }
        for (i, p) in e.props.iter().enumerate() {
            let path = env.key("props").index(i);
            let file = base_dir.join(&p.file);
            if !file.is_file() {
                c.problems.push(Problem::new(
                    path.key("file"),
                    format!(
                        "prop file {} does not exist (paths are relative to the scenario's folder)",
                        file.display()
                    ),
                ));
            }
            c.finite(path.key("position_m"), &p.position_m);
            c.range(path.key("scale"), p.scale, 1e-4, 1e4, "");
            c.range(path.key("reflectance"), p.reflectance, 0.0, 1.0, "");
        }

        for (i, p) in self.people.iter().enumerate() {
            let path = root("people").index(i);
            if let Some(s) = p.stature_m {
                c.range(path.key("stature_m"), s, 0.9, 2.3, " m");
            }
            if let Some(m) = p.mass_kg {
                c.range(path.key("mass_kg"), m, 15.0, 250.0, " kg");
            }
            c.range(path.key("age_years"), p.age_years, 2.0, 100.0, " years");
            match (p.source, &p.body_file) {
                (BodySource::Gltf, None) => c.problems.push(Problem::new(
                    path.key("body_file"),
                    "source = \"gltf\" needs body_file = \"person.glb\" (a skinned human, relative to \
                     the scenario)"
                        .to_string(),
                )),
                (BodySource::Gltf, Some(f)) if !base_dir.join(f).is_file() => {
                    c.problems.push(Problem::new(
                        path.key("body_file"),
                        format!(
                            "body file {} does not exist (paths are relative to the scenario's folder)",
                            base_dir.join(f).display()
                        ),
                    ))
                }
                (BodySource::Procedural | BodySource::Makehuman, Some(_)) => {
                    c.problems.push(Problem::new(
                        path.key("body_file"),
                        "body_file is only used with source = \"gltf\"".to_string(),
                    ))
                }
                _ => {}
            }
            let looks = path.key("looks");
            for (key, value) in [
                ("hair_reflectance", p.looks.hair_reflectance),
                ("garment_reflectance", p.looks.garment_reflectance),
                ("bag_reflectance", p.looks.bag_reflectance),
            ] {
                c.range(looks.key(key), value, 0.0, 1.0, "");
            }
            c.range(
                path.key("clothing_reflectance"),
                p.clothing_reflectance,
                0.0,
                1.0,
                "",
            );
            c.range(
                path.key("skin_reflectance"),
                p.skin_reflectance,
                0.0,
                1.0,
                "",
            );
            for (k, step) in p.postures.iter().enumerate() {
                let at = path.key("postures").index(k);
                c.range(at.key("at_s"), step.at_s, 0.0, 86_400.0, " s");
                if k > 0 && step.at_s <= p.postures[k - 1].at_s {
                    c.problems.push(Problem::new(
                        at.key("at_s"),
                        "postures must start in increasing time order",
                    ));
                }
                if let Some(r) = step.range_deg {
                    c.range(at.key("range_deg"), r, 1.0, 180.0, "°");
                }
                c.range(at.key("period_s"), step.period_s, 0.2, 600.0, " s");
                if let Some(y) = step.yaw_deg {
                    c.range(at.key("yaw_deg"), y, -720.0, 720.0, "°");
                }
            }
            c.range(path.key("transition_s"), p.transition_s, 0.0, 10.0, " s");
            if !p.postures.is_empty() && p.walk.as_ref().is_some_and(|w| w.closed) {
                c.problems.push(Problem::new(
                    path.key("walk").key("closed"),
                    "a walk before postures must end somewhere: set closed = false",
                ));
            }
            match (&p.position_m, &p.walk) {
                (Some(pos), None) => c.finite(path.key("position_m"), pos),
                (None, Some(w)) => c.walk(&path.key("walk"), w, 4.0),
                (Some(_), Some(_)) => c.problems.push(Problem::new(
                    path.key("walk"),
                    "give either position_m (standing) or walk (walking), not both",
                )),
                (None, None) => c.problems.push(Problem::new(
                    path,
                    "a person needs position_m (standing) or walk (walking)",
                )),
            }
        }

        if let Some(crowd) = &self.crowd {
            let path = root("crowd");
            c.range(path.key("count"), crowd.count, 0.0, 10_000.0, "");
            c.finite(path.key("area_min_m"), &crowd.area_min_m);
            c.finite(path.key("area_max_m"), &crowd.area_max_m);
            if crowd.area_max_m[0] <= crowd.area_min_m[0]
                || crowd.area_max_m[1] <= crowd.area_min_m[1]
            {
                c.problems.push(Problem::new(
                    path.key("area_max_m"),
                    "must be larger than area_min_m in both x and y",
                ));
            }
            c.range(
                path.key("female_fraction"),
                crowd.female_fraction,
                0.0,
                1.0,
                "",
            );
            c.range(
                path.key("walking_fraction"),
                crowd.walking_fraction,
                0.0,
                1.0,
                "",
            );
            c.range(
                path.key("speed_mps").index(0),
                crowd.speed_mps[0],
                0.1,
                4.0,
                " m/s",
            );
            c.range(
                path.key("speed_mps").index(1),
                crowd.speed_mps[1],
                crowd.speed_mps[0] as f64,
                4.0,
                " m/s",
            );
            c.range(
                path.key("min_separation_m"),
                crowd.min_separation_m,
                0.0,
                100.0,
                " m",
            );
            c.range(
                path.key("sensor_clearance_m"),
                crowd.sensor_clearance_m,
                0.0,
                100.0,
                " m",
            );
        }

        let platform = root("platform");
        c.finite(platform.key("position_m"), &self.platform.position_m);
        if let Some(w) = &self.platform.path {
            c.walk(&platform.key("path"), w, 30.0);
        }

        if self.sensors.is_empty() && self.pan_scanners.is_empty() && self.cameras.is_empty() {
            c.problems.push(Problem::new(
                root("sensors"),
                "add at least one [[sensors]], [[pan_scanners]] or [[cameras]] entry",
            ));
        }
        for (i, s) in self.sensors.iter().enumerate() {
            let path = root("sensors").index(i);
            c.frame_name(path.key("name"), &s.name);
            if self.sensors[..i].iter().any(|o| o.name == s.name) {
                c.problems.push(Problem::new(
                    path.key("name"),
                    format!("`{}` is used by an earlier sensor", s.name),
                ));
            }
            c.finite(path.key("position_m"), &s.position_m);
            c.finite(path.key("rpy_deg"), &s.rpy_deg);
            match self.sensor_profile(s, base_dir) {
                Err(message) => c.problems.push(Problem::new(path.key("profile"), message)),
                Ok(profile) => {
                    let settings = bodyscan_sensors::LidarSettings {
                        rate_hz: s.rate_hz,
                        columns: s.columns,
                        noise: s.noise,
                    };
                    if let Err(e) = bodyscan_sensors::RotatingLidar::new(profile, &settings) {
                        let key = if s.columns.is_some() && e.to_string().contains("column") {
                            "columns"
                        } else {
                            "rate_hz"
                        };
                        c.problems.push(Problem::new(path.key(key), e.to_string()));
                    }
                }
            }
        }
        let people_count =
            self.people.len() as u64 + self.crowd.as_ref().map_or(0, |c| c.count as u64);
        for (i, d) in self.pan_scanners.iter().enumerate() {
            let path = root("pan_scanners").index(i);
            c.frame_name(path.key("name"), &d.name);
            if self.sensors.iter().any(|o| o.name == d.name)
                || self.pan_scanners[..i].iter().any(|o| o.name == d.name)
            {
                c.problems.push(Problem::new(
                    path.key("name"),
                    format!("`{}` is used by an earlier sensor", d.name),
                ));
            }
            c.finite(path.key("position_m"), &d.position_m);
            c.finite(path.key("yaw_deg"), &[d.yaw_deg]);
            let pan = path.key("pan");
            c.finite(pan.key("angle_deg"), &[d.pan.angle_deg]);
            match self.pan_device_profile(d, base_dir) {
                Err(message) => c.problems.push(Problem::new(path.key("device"), message)),
                Ok(profile) => {
                    let max = f64::from(profile.pan_max_rate_deg_s);
                    let settings = bodyscan_sensors::PanScannerSettings {
                        noise: d.noise,
                        mirrors: d.mirrors,
                        seed: 0,
                        sensor_index: 0,
                        max_pose_error_nanos: 1,
                    };
                    if let Err(e) = bodyscan_sensors::PanScanner::new(profile, &settings) {
                        c.problems
                            .push(Problem::new(path.key("device"), e.to_string()));
                    }
                    c.range(
                        pan.key("slow_deg_s"),
                        d.pan.slow_deg_s,
                        0.1,
                        max,
                        " °/s (the drive's limit)",
                    );
                    c.range(
                        pan.key("fast_deg_s"),
                        d.pan.fast_deg_s,
                        0.1,
                        max,
                        " °/s (the drive's limit)",
                    );
                }
            }
            c.range(
                pan.key("body_width_m"),
                d.pan.body_width_m,
                0.05,
                10.0,
                " m",
            );
            c.range(
                pan.key("target_rate_hz"),
                d.pan.target_rate_hz,
                1.0,
                1000.0,
                " Hz",
            );
            if d.pan.target == PanTargetName::Tracker {
                match &d.pan.tracker_sensor {
                    None => c.problems.push(Problem::new(
                        pan.key("tracker_sensor"),
                        "target = \"tracker\" needs tracker_sensor = the name of a planar [[sensors]] entry",
                    )),
                    Some(name) => match self.sensors.iter().find(|s| &s.name == name) {
                        None => c.problems.push(Problem::new(
                            pan.key("tracker_sensor"),
                            format!("no [[sensors]] entry is named `{name}`"),
                        )),
                        Some(s) => {
                            let planar = self
                                .sensor_profile(s, base_dir)
                                .is_ok_and(|p| p.elevation_deg.len() == 1);
                            if !planar {
                                c.problems.push(Problem::new(
                                    pan.key("tracker_sensor"),
                                    format!("`{name}` is not a planar (one-beam) scanner such as hokuyo_utm30lx"),
                                ));
                            }
                        }
                    },
                }
            }
            if d.pan.control == PanControlName::Swing
                && (d.pan.person == 0 || u64::from(d.pan.person) > people_count)
            {
                c.problems.push(Problem::new(
                    pan.key("person"),
                    format!(
                        "no person has id {} to follow (ids run 1..={people_count}); add people or use control = \"fixed\"",
                        d.pan.person
                    ),
                ));
            }
        }
        let imus = self.all_imus();
        for (i, (path, imu)) in imus.iter().enumerate() {
            c.frame_name(path.key("name"), &imu.name);
            if self.sensors.iter().any(|s| s.name == imu.name)
                || self.pan_scanners.iter().any(|s| s.name == imu.name)
                || self.cameras.iter().any(|s| s.name == imu.name)
                || imus[..i].iter().any(|(_, o)| o.name == imu.name)
            {
                c.problems.push(Problem::new(
                    path.key("name"),
                    format!("`{}` is already used", imu.name),
                ));
            }
            if imu.person == 0 || u64::from(imu.person) > people_count {
                c.problems.push(Problem::new(
                    path.key("person"),
                    format!(
                        "no person has id {} (ids run 1..={people_count})",
                        imu.person
                    ),
                ));
            }
            if !bodyscan_human::Joint::ALL
                .iter()
                .any(|j| j.name() == imu.segment)
            {
                let names: Vec<&str> = bodyscan_human::Joint::ALL
                    .iter()
                    .map(|j| j.name())
                    .collect();
                c.problems.push(Problem::new(
                    path.key("segment"),
                    format!(
                        "`{}` is not a joint; use one of {}",
                        imu.segment,
                        names.join(", ")
                    ),
                ));
            }
            if let Err(e) = bodyscan_sensors::ImuProfile::built_in(&imu.profile) {
                c.problems
                    .push(Problem::new(path.key("profile"), e.to_string()));
            }
            if let Some(rate) = imu.rate_hz {
                c.range(path.key("rate_hz"), rate, 1.0, 2000.0, " Hz");
            }
        }
        self.check_cameras(&mut c, base_dir);
        c.range(
            root("output").key("max_pose_error_ms"),
            self.output.max_pose_error_ms,
            0.01,
            1000.0,
            " ms",
        );
        c.problems
    }

    /// The device profile a pan scanner names: built-in, or a TOML file relative to `base_dir`.
    pub fn pan_device_profile(
        &self,
        d: &PanScannerSpec,
        base_dir: &Path,
    ) -> Result<bodyscan_sensors::PanScannerProfile, String> {
        named_profile(&d.device, base_dir)
    }

    /// The profile a sensor names: built-in, or a TOML file relative to `base_dir`.
    pub fn sensor_profile(
        &self,
        s: &SensorSpec,
        base_dir: &Path,
    ) -> Result<RotatingLidarProfile, String> {
        named_profile(&s.profile, base_dir)
    }
}

/// A profile named in a scenario: a `.toml` path relative to `base_dir`, or a built-in name.
fn named_profile<T: BuiltInProfile>(key: &str, base_dir: &Path) -> Result<T, String> {
    if key.ends_with(".toml") {
        let file = base_dir.join(key);
        let text = std::fs::read_to_string(&file)
            .map_err(|e| format!("cannot read profile file {}: {e}", file.display()))?;
        T::from_toml(&text, &file.display().to_string()).map_err(|e| e.to_string())
    } else {
        T::built_in(key).map_err(|e| e.to_string())
    }
}

// Cameras: the `[[cameras]]` list.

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

/// One camera on the platform.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Frame and topic name: `/sensors/<name>/image` (letters, digits, `_`, `-`); the optical frame is
    /// `<name>_optical`.
    pub name: String,
    /// Built-in camera profile (see `bodyscan profiles`) or a profile TOML relative to the scenario.
    pub profile: String,
    /// Frame rate, Hz (one of the profile's); default its highest.
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// Colour and depth noise from the profile.
    #[serde(default = "yes")]
    pub noise: bool,
    /// Mount position on the platform, metres (the camera body frame: x forward, y left, z up).
    pub position_m: [f32; 3],
    /// Mount orientation: roll, pitch, yaw in degrees (ROS rpy; positive pitch tilts it down).
    #[serde(default)]
    pub rpy_deg: [f32; 3],
    /// Antialiasing: n × n colour rays per pixel (1 – 4).
    #[serde(default = "one_u32")]
    pub supersampling: u32,
    /// Rolling shutter: first to last row's exposure, ms (0 = global shutter); default the profile's.
    #[serde(default)]
    pub readout_ms: Option<f64>,
    /// What is written; default colour, depth, instance and part for a colour camera, and depth,
    /// instance and part for a depth camera.
    #[serde(default)]
    pub streams: Option<Vec<CameraStream>>,
}

fn one_u32() -> u32 {
    1
}

impl CameraSpec {
    /// The streams written, sorted.
    pub fn streams_or_default(
        &self,
        profile: &bodyscan_sensors::CameraProfile,
    ) -> Vec<CameraStream> {
        let mut streams = self.streams.clone().unwrap_or_else(|| {
            let mut all = vec![
                CameraStream::Depth,
                CameraStream::Instance,
                CameraStream::Part,
            ];
            if profile.depth_kind() == bodyscan_sensors::camera::DepthKind::Exact {
                all.insert(0, CameraStream::Image);
            }
            all
        });
        streams.sort();
        streams.dedup();
        streams
    }
}

impl Scenario {
    /// The camera profile a camera names: built-in, or a TOML file relative to `base_dir`.
    pub fn camera_profile(
        &self,
        s: &CameraSpec,
        base_dir: &Path,
    ) -> Result<bodyscan_sensors::CameraProfile, String> {
        named_profile(&s.profile, base_dir)
    }

    fn check_cameras(&self, c: &mut Checker, base_dir: &Path) {
        for (i, cam) in self.cameras.iter().enumerate() {
            let path = root("cameras").index(i);
            c.frame_name(path.key("name"), &cam.name);
            if self.sensors.iter().any(|s| s.name == cam.name)
                || self.pan_scanners.iter().any(|s| s.name == cam.name)
                || self.cameras[..i].iter().any(|o| o.name == cam.name)
            {
                c.problems.push(Problem::new(
                    path.key("name"),
                    format!("`{}` is used by an earlier sensor or camera", cam.name),
                ));
            }
            let optical = format!("{}_optical", cam.name);
            if self.sensors.iter().any(|s| s.name == optical)
                || self.cameras.iter().any(|o| o.name == optical)
            {
                c.problems.push(Problem::new(
                    path.key("name"),
                    format!("`{optical}` (this camera's optical frame) is another sensor's name"),
                ));
            }
            c.finite(path.key("position_m"), &cam.position_m);
            c.finite(path.key("rpy_deg"), &cam.rpy_deg);
            c.range(path.key("supersampling"), cam.supersampling, 1.0, 4.0, "");
            if cam.streams.as_ref().is_some_and(|s| s.is_empty()) {
                c.problems.push(Problem::new(
                    path.key("streams"),
                    "list at least one of image, depth, instance, part, normals",
                ));
            }
            match self.camera_profile(cam, base_dir) {
                Err(message) => c.problems.push(Problem::new(path.key("profile"), message)),
                Ok(profile) => {
                    if let Some(readout) = cam.readout_ms {
                        let rate = cam.rate_hz.unwrap_or_else(|| {
                            profile.rates_hz.iter().cloned().fold(0.0, f64::max)
                        });
                        c.range(
                            path.key("readout_ms"),
                            readout,
                            0.0,
                            0.999e3 / rate,
                            " ms (shorter than a frame)",
                        );
                    }
                    if let Some(rate) = cam.rate_hz {
                        if !profile.rates_hz.iter().any(|&r| (r - rate).abs() < 1e-9) {
                            c.problems.push(Problem::new(
                                path.key("rate_hz"),
                                format!(
                                    "{rate} Hz is not a rate of {}: use one of {:?}",
                                    profile.name, profile.rates_hz
                                ),
                            ));
                        }
                    }
                }
            }
        }
    }
}
