//! The dataset spec file's keys (`datasets/*.toml`) and their resolution into a [`DatasetPlan`]: every
//! value checked, every problem located (file, line, column, key) and reported at once. README.md's
//! "Training sets" section documents the same keys; keep the two together.

use std::collections::BTreeMap;

use serde::Deserialize;

use bodyscan_human::{Population, PostureKind};
use bodyscan_sensors::{LidarSettings, RangeMeasurement, RotatingLidar, RotatingLidarProfile};

use crate::bodies::BodySource;
use crate::scenario::{named_profile, FileKind, KeyPath, Loaded, Problem, Problems};

/// The kind of file a dataset spec is, for the loader's messages.
pub const DATASET_SPEC: FileKind = FileKind {
    name: "dataset spec",
    folder: "datasets/",
};

/// A number or an inclusive range `[lo, hi]` to draw uniformly from.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Span {
    /// Always this value.
    Fixed(f32),
    /// Uniform in `[lo, hi]`.
    Range([f32; 2]),
}

impl Span {
    /// `(lo, hi)`.
    pub fn bounds(self) -> (f32, f32) {
        match self {
            Span::Fixed(v) => (v, v),
            Span::Range([lo, hi]) => (lo, hi),
        }
    }
}

/// A whole dataset spec.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetSpec {
    /// Number of samples (`--samples` overrides).
    pub samples: u64,
    /// Samples per shard file.
    #[serde(default = "default_samples_per_shard")]
    pub samples_per_shard: u64,
    /// Seed of every random stream (`--seed` overrides).
    #[serde(default)]
    pub seed: u64,
    /// The pool of people.
    pub bodies: BodiesSpec,
    /// Relative weights of postures (`standing`, `walking`, `sitting_floor`, `reaching`, `squatting`,
    /// `lying`).
    pub postures: BTreeMap<String, f32>,
    /// Walking speed range, m/s.
    #[serde(default = "default_walking_speed")]
    pub walking_speed_mps: Span,
    /// Where people stand relative to the sensor.
    #[serde(default)]
    pub placement: PlacementSpec,
    /// The LiDAR.
    pub sensor: SensorSpec,
    /// People and boxes in front of the person.
    #[serde(default)]
    pub occluders: OccludersSpec,
    /// Floor and walls.
    #[serde(default)]
    pub background: BackgroundSpec,
    /// What each sample holds besides points and labels.
    #[serde(default)]
    pub outputs: OutputsSpec,
    /// Shares of identities in train / val / test.
    #[serde(default)]
    pub splits: SplitsSpec,
}

fn default_samples_per_shard() -> u64 {
    10_000
}

fn default_walking_speed() -> Span {
    Span::Range([0.8, 1.8])
}

/// `[bodies]`: who the people are.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodiesSpec {
    /// `makehuman` or `procedural`.
    pub source: BodySource,
    /// `ansur2`, `civilian` or `children`.
    pub population: String,
    /// Number of distinct people.
    pub identities: u64,
    /// Share of women, [0, 1].
    #[serde(default = "half")]
    pub female_fraction: f32,
    /// Draw hair, skirts, coats and bags per identity.
    #[serde(default)]
    pub looks: bool,
    /// Diffuse reflectance of skin, drawn per identity.
    #[serde(default = "default_skin")]
    pub skin_reflectance: Span,
    /// Diffuse reflectance of clothing, drawn per identity.
    #[serde(default = "default_clothing")]
    pub clothing_reflectance: Span,
}

fn half() -> f32 {
    0.5
}

fn default_skin() -> Span {
    Span::Range([0.3, 0.6])
}

fn default_clothing() -> Span {
    Span::Range([0.15, 0.7])
}

/// `[placement]`: where the person stands and how they face.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementSpec {
    /// Ground distance from the sensor to the person's floor point, m.
    #[serde(default = "default_distance")]
    pub distance_m: Span,
    /// Bearing of the person in the sensor frame, degrees counter-clockwise from +x.
    #[serde(default = "full_turn")]
    pub bearing_deg: Span,
    /// Body angle, degrees; 0 = facing the sensor.
    #[serde(default = "full_turn")]
    pub body_angle_deg: Span,
    /// Fewest points on the person a sample may have; fewer and the sample's scene is drawn again.
    #[serde(default = "default_min_points")]
    pub min_points: u32,
}

fn default_distance() -> Span {
    Span::Range([0.5, 15.0])
}

fn full_turn() -> Span {
    Span::Range([-180.0, 180.0])
}

fn default_min_points() -> u32 {
    20
}

impl Default for PlacementSpec {
    fn default() -> Self {
        PlacementSpec {
            distance_m: default_distance(),
            bearing_deg: full_turn(),
            body_angle_deg: full_turn(),
            min_points: default_min_points(),
        }
    }
}

/// `[sensor]`: the LiDAR and its mount.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Rotating LiDAR profiles (built-in names or `.toml` files next to the spec); one drawn per sample.
    pub profiles: Vec<String>,
    /// Rotation rate, Hz (one of every profile's rates).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Height of the sensor frame above the floor, m.
    pub mount_height_m: Span,
    /// Range noise and dropout.
    #[serde(default = "yes")]
    pub noise: bool,
    /// Speed of the platform, m/s, along a heading drawn per sample.
    #[serde(default = "still")]
    pub platform_speed_mps: Span,
}

fn default_rate() -> f64 {
    10.0
}

fn yes() -> bool {
    true
}

fn still() -> Span {
    Span::Fixed(0.0)
}

/// `[occluders]`: what may stand between the sensor and the person.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccludersSpec {
    /// Share of samples with occluders, [0, 1].
    #[serde(default)]
    pub probability: f32,
    /// Most occluders in one sample (1 or more drawn uniformly up to it).
    #[serde(default = "one")]
    pub max_count: u32,
    /// Share of occluders that are people (the rest are boxes), [0, 1].
    #[serde(default = "half")]
    pub person_share: f32,
    /// Where along the line of sight, as a share of the person's distance.
    #[serde(default = "default_along")]
    pub along_fraction: Span,
    /// Sideways offset from the line of sight, m.
    #[serde(default = "default_sideways")]
    pub sideways_m: Span,
    /// A box's width and depth, m.
    #[serde(default = "default_box_width")]
    pub box_width_m: Span,
    /// A box's height, m.
    #[serde(default = "default_box_height")]
    pub box_height_m: Span,
    /// A box's diffuse reflectance.
    #[serde(default = "default_box_reflectance")]
    pub box_reflectance: Span,
}

fn one() -> u32 {
    1
}

fn default_along() -> Span {
    Span::Range([0.3, 0.85])
}

fn default_sideways() -> Span {
    Span::Range([-0.6, 0.6])
}

fn default_box_width() -> Span {
    Span::Range([0.3, 1.0])
}

fn default_box_height() -> Span {
    Span::Range([0.4, 1.3])
}

fn default_box_reflectance() -> Span {
    Span::Range([0.2, 0.7])
}

impl Default for OccludersSpec {
    fn default() -> Self {
        OccludersSpec {
            probability: 0.0,
            max_count: one(),
            person_share: half(),
            along_fraction: default_along(),
            sideways_m: default_sideways(),
            box_width_m: default_box_width(),
            box_height_m: default_box_height(),
            box_reflectance: default_box_reflectance(),
        }
    }
}

/// `[background]`: floor and walls, and how much of them a sample keeps.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackgroundSpec {
    /// Diffuse reflectance of the floor.
    #[serde(default = "default_floor")]
    pub floor_reflectance: f32,
    /// Share of samples with a wall behind the person, [0, 1].
    #[serde(default)]
    pub wall_probability: f32,
    /// Gap between the person and the wall behind them, m.
    #[serde(default = "default_wall_gap")]
    pub wall_gap_m: Span,
    /// The wall's diffuse reflectance.
    #[serde(default = "default_wall_reflectance")]
    pub wall_reflectance: Span,
    /// Returns on anything but the person within this horizontal distance of the person's box are
    /// written, m; 0 writes the person's points only.
    #[serde(default = "default_margin")]
    pub margin_m: f32,
}

fn default_floor() -> f32 {
    0.3
}

fn default_wall_gap() -> Span {
    Span::Range([0.3, 3.0])
}

fn default_wall_reflectance() -> Span {
    Span::Range([0.3, 0.8])
}

fn default_margin() -> f32 {
    0.5
}

impl Default for BackgroundSpec {
    fn default() -> Self {
        BackgroundSpec {
            floor_reflectance: default_floor(),
            wall_probability: 0.0,
            wall_gap_m: default_wall_gap(),
            wall_reflectance: default_wall_reflectance(),
            margin_m: default_margin(),
        }
    }
}

/// `[outputs]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputsSpec {
    /// Write seed 001's 30 × 15 depth image of each sample's person.
    #[serde(default = "yes")]
    pub depth_image: bool,
}

impl Default for OutputsSpec {
    fn default() -> Self {
        OutputsSpec { depth_image: true }
    }
}

/// `[splits]`: shares of identities, summing to 1.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitsSpec {
    /// Training share.
    #[serde(default = "default_train")]
    pub train: f32,
    /// Validation share.
    #[serde(default = "default_val")]
    pub val: f32,
    /// Test share.
    #[serde(default = "default_val")]
    pub test: f32,
}

fn default_train() -> f32 {
    0.8
}

fn default_val() -> f32 {
    0.1
}

impl Default for SplitsSpec {
    fn default() -> Self {
        SplitsSpec {
            train: default_train(),
            val: default_val(),
            test: default_val(),
        }
    }
}

/// A posture a sample's person is in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SamplePosture {
    /// Walking, at a gait phase and speed drawn per sample.
    Walking,
    /// A held posture.
    Held(PostureKind),
}

impl SamplePosture {
    /// The label name.
    pub fn name(self) -> &'static str {
        match self {
            SamplePosture::Walking => "walking",
            SamplePosture::Held(kind) => kind.name(),
        }
    }

    /// Names a spec may use.
    pub const NAMES: [&'static str; 6] = [
        "standing",
        "walking",
        "sitting_floor",
        "reaching",
        "squatting",
        "lying",
    ];

    fn from_name(name: &str) -> Option<SamplePosture> {
        Some(match name {
            "standing" => SamplePosture::Held(PostureKind::Standing),
            "walking" => SamplePosture::Walking,
            "sitting_floor" => SamplePosture::Held(PostureKind::SittingFloor),
            "reaching" => SamplePosture::Held(PostureKind::Reaching),
            "squatting" => SamplePosture::Held(PostureKind::Squatting),
            "lying" => SamplePosture::Held(PostureKind::Lying),
            _ => return None,
        })
    }
}

/// A resolved LiDAR a sample may use.
pub struct PlannedLidar {
    /// Profile name (labels' `sensor_profile`).
    pub name: String,
    /// The sensor.
    pub lidar: RotatingLidar,
    /// Its range model.
    pub range: RangeMeasurement,
}

/// A spec checked and ready to generate from.
pub struct DatasetPlan {
    /// The spec's keys as read.
    pub spec: DatasetSpec,
    /// The population the identities are drawn from.
    pub population: Population,
    /// Postures with cumulative weights (the last is 1).
    pub postures: Vec<(SamplePosture, f32)>,
    /// The LiDARs, in spec order.
    pub lidars: Vec<PlannedLidar>,
}

/// Number of shard files of a dataset.
pub fn shard_count(spec: &DatasetSpec) -> u64 {
    spec.samples.div_ceil(spec.samples_per_shard)
}

/// Checks every value of `loaded`'s spec; all problems at once.
pub fn resolve(loaded: &Loaded<DatasetSpec>) -> Result<DatasetPlan, Vec<Problem>> {
    let s = &loaded.spec;
    let mut pr = Problems::default();
    let root = |k: &str| KeyPath::default().key(k);
    pr.range(root("samples"), s.samples as f64, 1.0, 1e9, " samples");
    pr.range(
        root("samples_per_shard"),
        s.samples_per_shard as f64,
        1.0,
        1e7,
        " samples",
    );

    let b = root("bodies");
    let population = Population::from_name(&s.bodies.population);
    if population.is_none() {
        let known: Vec<_> = Population::ALL.iter().map(|p| p.name()).collect();
        pr.push(
            b.key("population"),
            format!("unknown population `{}`", s.bodies.population),
            format!("use one of {}", known.join(", ")),
        );
    }
    if s.bodies.source == BodySource::Gltf {
        pr.push(
            b.key("source"),
            "a dataset draws its bodies from a population",
            "use `makehuman` or `procedural`",
        );
    }
    pr.range(
        b.key("identities"),
        s.bodies.identities as f64,
        3.0,
        100_000.0,
        " (at least one per split)",
    );
    pr.range(
        b.key("female_fraction"),
        s.bodies.female_fraction,
        0.0,
        1.0,
        "",
    );
    span(
        &mut pr,
        b.key("skin_reflectance"),
        s.bodies.skin_reflectance,
        0.0,
        1.0,
        "",
    );
    span(
        &mut pr,
        b.key("clothing_reflectance"),
        s.bodies.clothing_reflectance,
        0.0,
        1.0,
        "",
    );

    let mut postures = Vec::new();
    let mut total = 0.0f32;
    for (name, &weight) in &s.postures {
        let path = root("postures").key(name);
        match SamplePosture::from_name(name) {
            None => pr.push(
                path,
                format!("unknown posture `{name}`"),
                format!("use {}", SamplePosture::NAMES.join(", ")),
            ),
            Some(p) => {
                if pr.range(path, weight, 0.0, 1e6, " (a relative weight)") && weight > 0.0 {
                    total += weight;
                    postures.push((p, total));
                }
            }
        }
    }
    if postures.is_empty() {
        pr.push(
            root("postures"),
            "no posture has a weight above 0",
            "give at least one, e.g. `walking = 1`",
        );
    }
    for (_, c) in &mut postures {
        *c /= total;
    }
    if let Some(last) = postures.last_mut() {
        last.1 = 1.0;
    }
    span(
        &mut pr,
        root("walking_speed_mps"),
        s.walking_speed_mps,
        0.1,
        3.0,
        " m/s",
    );

    let p = root("placement");
    span(
        &mut pr,
        p.key("distance_m"),
        s.placement.distance_m,
        0.3,
        200.0,
        " m",
    );
    span(
        &mut pr,
        p.key("bearing_deg"),
        s.placement.bearing_deg,
        -360.0,
        360.0,
        "°",
    );
    span(
        &mut pr,
        p.key("body_angle_deg"),
        s.placement.body_angle_deg,
        -360.0,
        360.0,
        "°",
    );
    pr.range(
        p.key("min_points"),
        s.placement.min_points,
        0.0,
        10_000.0,
        " points",
    );

    let sp = root("sensor");
    let mut lidars = Vec::new();
    if s.sensor.profiles.is_empty() {
        pr.push(
            sp.key("profiles"),
            "no profile given",
            "list at least one, e.g. [\"velodyne_hdl32e\"] (see `bodyscan profiles`)",
        );
    }
    for (i, name) in s.sensor.profiles.iter().enumerate() {
        let path = sp.key("profiles").index(i);
        match named_profile::<RotatingLidarProfile>(name, &loaded.base_dir) {
            Err(message) => pr.push(path, message, ""),
            Ok(profile) => {
                let settings = LidarSettings {
                    rate_hz: s.sensor.rate_hz,
                    columns: None,
                    noise: s.sensor.noise,
                };
                let range = RangeMeasurement::new(&profile, s.sensor.noise);
                match RotatingLidar::new(profile, &settings) {
                    Ok(lidar) => lidars.push(PlannedLidar {
                        name: name.clone(),
                        lidar,
                        range,
                    }),
                    Err(e) => pr.push(
                        path,
                        e.to_string(),
                        "use a rate_hz every profile has (see `bodyscan profiles`)",
                    ),
                }
            }
        }
    }
    span(
        &mut pr,
        sp.key("mount_height_m"),
        s.sensor.mount_height_m,
        0.05,
        10.0,
        " m",
    );
    span(
        &mut pr,
        sp.key("platform_speed_mps"),
        s.sensor.platform_speed_mps,
        0.0,
        20.0,
        " m/s",
    );

    let o = root("occluders");
    pr.range(o.key("probability"), s.occluders.probability, 0.0, 1.0, "");
    pr.range(o.key("max_count"), s.occluders.max_count, 1.0, 8.0, "");
    pr.range(
        o.key("person_share"),
        s.occluders.person_share,
        0.0,
        1.0,
        "",
    );
    span(
        &mut pr,
        o.key("along_fraction"),
        s.occluders.along_fraction,
        0.05,
        0.95,
        " (of the distance)",
    );
    span(
        &mut pr,
        o.key("sideways_m"),
        s.occluders.sideways_m,
        -5.0,
        5.0,
        " m",
    );
    span(
        &mut pr,
        o.key("box_width_m"),
        s.occluders.box_width_m,
        0.05,
        5.0,
        " m",
    );
    span(
        &mut pr,
        o.key("box_height_m"),
        s.occluders.box_height_m,
        0.05,
        5.0,
        " m",
    );
    span(
        &mut pr,
        o.key("box_reflectance"),
        s.occluders.box_reflectance,
        0.0,
        1.0,
        "",
    );

    let g = root("background");
    pr.range(
        g.key("floor_reflectance"),
        s.background.floor_reflectance,
        0.0,
        1.0,
        "",
    );
    pr.range(
        g.key("wall_probability"),
        s.background.wall_probability,
        0.0,
        1.0,
        "",
    );
    span(
        &mut pr,
        g.key("wall_gap_m"),
        s.background.wall_gap_m,
        0.05,
        50.0,
        " m",
    );
    span(
        &mut pr,
        g.key("wall_reflectance"),
        s.background.wall_reflectance,
        0.0,
        1.0,
        "",
    );
    pr.range(g.key("margin_m"), s.background.margin_m, 0.0, 5.0, " m");

    let sl = root("splits");
    let shares = [
        ("train", s.splits.train),
        ("val", s.splits.val),
        ("test", s.splits.test),
    ];
    let mut ok = true;
    for (k, v) in shares {
        ok &= pr.range(sl.key(k), v, 0.0, 1.0, "");
    }
    let sum: f32 = shares.iter().map(|(_, v)| v).sum();
    if ok && (sum - 1.0).abs() > 1e-4 {
        pr.push(
            sl.clone(),
            format!("train + val + test = {sum:.3}, not 1"),
            "make the three shares sum to 1",
        );
    }
    if ok && s.splits.train <= 0.0 {
        pr.push(
            sl.key("train"),
            "no identity would train",
            "give train a share above 0",
        );
    }

    match (pr.0.is_empty(), population) {
        (true, Some(population)) => Ok(DatasetPlan {
            spec: s.clone(),
            population,
            postures,
            lidars,
        }),
        _ => Err(pr.0),
    }
}

/// A [`Span`] must lie within `[lo, hi]`, low end first.
fn span(pr: &mut Problems, path: KeyPath, value: Span, lo: f64, hi: f64, unit: &str) {
    let (a, b) = value.bounds();
    let ok = pr.range(path.clone(), a, lo, hi, unit) && pr.range(path.clone(), b, lo, hi, unit);
    if ok && a > b {
        pr.push(
            path,
            format!("[{a}, {b}] runs backwards"),
            "give the low end first",
        );
    }
}
