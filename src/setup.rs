//! A checked scenario turned into the things a run needs: the world (static BVH, people with their bodies)
//! and the sensors with their tracks.

use std::sync::Arc;

use anyhow::Context as _;
use glam::{Affine3A, Quat, Vec2, Vec3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use bodyscan_human::{
    Arms, Exercise, Joint, Looks, Phenotype, PostureKind, PostureSchedule, PostureStyle,
    ScheduleStep, Sex,
};
use bodyscan_sensors::{
    BuiltInProfile, LidarSettings, Mount, PanControl, PanScanner, PanScannerSettings,
    PlatformMotion, RotatingLidar, SegmentImu, SensorTrack,
};
use bodyscan_sim::geometry::TriangleMesh;
use bodyscan_sim::motion::PlanarPath;
use bodyscan_sim::rng::{stream, StreamPurpose};
use bodyscan_sim::time::{nanos_from_seconds, Nanos};
use bodyscan_sim::world::{Motion, Person, StaticSceneBuilder, World};

use crate::bodies::{BodyFactory, BodySource};
use crate::scenario::{
    ArmsName, CameraStream, CrowdSpec, EnvironmentKind, LoadedScenario, PanControlName,
    PanTargetName, PersonSpec, PostureName, PostureStepSpec, WalkSpec,
};

/// Added to a pan scanner's index to key its noise stream apart from the rotating sensors'.
const PAN_NOISE_KEY: u64 = 1 << 32;

/// One sensor of the run.
pub struct SensorSetup {
    /// Name: frame id and topic component.
    pub name: String,
    /// Index in the scenario (keys its noise).
    pub index: u64,
    /// The sensor model.
    pub lidar: RotatingLidar,
    /// Where it is over time.
    pub track: SensorTrack,
}

/// One pan scanner of the run.
pub struct PanSetup {
    /// Name: frame id of the device and topic component.
    pub name: String,
    /// The device.
    pub device: PanScanner,
    /// Where the device frame is over time.
    pub track: SensorTrack,
    /// How its head is steered.
    pub control: PanControl,
    /// Pan angle at time 0, radians.
    pub start_rad: f32,
    /// Index (in the world) of the person followed (or scored against, with a tracker), if any.
    pub person: Option<usize>,
    /// With a tracker: the index in [`Setup::sensors`] of the planar sensor it tracks on.
    pub tracker_sensor: Option<usize>,
    /// Target update period, ns.
    pub target_period: Nanos,
    /// Its settings (noise stream key, pose-time bound).
    pub settings: PanScannerSettings,
}

/// One IMU of the run.
#[derive(Clone)]
pub struct ImuSetup {
    /// Name: frame id and topic component.
    pub name: String,
    /// Id of the person wearing it.
    pub person_id: u32,
    /// The IMU.
    pub imu: SegmentImu,
}

/// Everything a run needs.
pub struct Setup {
    /// The world.
    pub world: World,
    /// The sensors, in scenario order.
    pub sensors: Vec<SensorSetup>,
    /// The pan scanners, in scenario order.
    pub pan_scanners: Vec<PanSetup>,
    /// The IMUs, in scenario order.
    pub imus: Vec<ImuSetup>,
    /// The cameras, in scenario order.
    pub cameras: Vec<CameraSetup>,
    /// Write camera frames as files beside the MCAP.
    pub camera_files: bool,
    /// Simulated time, ns.
    pub duration: Nanos,
    /// The seed.
    pub seed: u64,
    /// Pose-time bound, ns.
    pub max_pose_error_nanos: Nanos,
    /// Write `/scene`.
    pub scene: bool,
}

/// ANSUR II (2012) means and standard deviations: stature (m) and BMI (kg/m²); see shared facts.
fn ansur(sex: Sex) -> (f32, f32, f32, f32) {
    match sex {
        Sex::Male => (1.756, 0.069, 27.7, 4.0),
        Sex::Female => (1.629, 0.064, 25.5, 3.5),
    }
}

fn path_of(w: &WalkSpec) -> PlanarPath {
    let points = w.waypoints_m.iter().map(|&p| Vec2::from(p)).collect();
    // Checked in `Scenario::check`: at least two points, non-zero length, positive speed.
    PlanarPath::new(points, w.speed_mps, w.closed)
        .expect("walk paths are checked when the scenario loads")
}

/// Builds the world and sensors of a checked scenario.
pub fn build(loaded: &LoadedScenario, bodies: &BodyFactory) -> anyhow::Result<Setup> {
    let s = &loaded.scenario;
    let statics = build_statics(loaded)?;

    let platform = match &s.platform.path {
        Some(w) => PlatformMotion::Path(path_of(w)),
        None => PlatformMotion::Static {
            world_from_platform: Affine3A::from_rotation_translation(
                Quat::from_rotation_z(s.platform.yaw_deg.to_radians()),
                Vec2::from(s.platform.position_m).extend(0.0),
            ),
        },
    };
    let platform_start = platform.world_from_platform(0).translation.truncate();

    let mut people = Vec::new();
    for (i, p) in s.people.iter().enumerate() {
        people.push(
            listed_person(p, i as u32 + 1, s.seed, bodies, &loaded.base_dir)
                .with_context(|| format!("people[{i}]"))?,
        );
    }
    if let Some(crowd) = &s.crowd {
        let placed: Vec<Vec2> = people
            .iter()
            .map(|p: &Person| p.state_at(0).position.truncate())
            .collect();
        people.extend(crowd_people(
            crowd,
            s.seed,
            people.len() as u32 + 1,
            placed,
            platform_start,
            bodies,
        )?);
    }

    let mut sensors = Vec::new();
    for (i, spec) in s.sensors.iter().enumerate() {
        let profile = s
            .sensor_profile(spec, &loaded.base_dir)
            .map_err(anyhow::Error::msg)?;
        let lidar = RotatingLidar::new(
            profile,
            &LidarSettings {
                rate_hz: spec.rate_hz,
                columns: spec.columns,
                noise: spec.noise,
            },
        )?;
        sensors.push(SensorSetup {
            name: spec.name.clone(),
            index: i as u64,
            lidar,
            track: SensorTrack {
                platform: platform.clone(),
                mount: Mount::from_position_rpy_deg(
                    Vec3::from(spec.position_m),
                    Vec3::from(spec.rpy_deg),
                ),
            },
        });
    }
    let max_pose_error_nanos = nanos_from_seconds(s.output.max_pose_error_ms / 1000.0);
    let mut pan_scanners = Vec::new();
    for (i, spec) in s.pan_scanners.iter().enumerate() {
        let profile = s
            .pan_device_profile(spec, &loaded.base_dir)
            .map_err(anyhow::Error::msg)?;
        let settings = PanScannerSettings {
            noise: spec.noise,
            mirrors: spec.mirrors,
            seed: s.seed,
            // Noise streams apart from the rotating sensors' (which use their index).
            sensor_index: PAN_NOISE_KEY + i as u64,
            max_pose_error_nanos,
        };
        let device = PanScanner::new(profile, &settings)
            .with_context(|| format!("pan_scanners[{i}].device"))?;
        let pan = &spec.pan;
        let control = match pan.control {
            PanControlName::Fixed => PanControl::Fixed(pan.angle_deg.to_radians()),
            PanControlName::Swing => PanControl::Swing {
                slow_rad_s: pan.slow_deg_s.to_radians(),
                fast_rad_s: pan.fast_deg_s.to_radians(),
                body_width_m: pan.body_width_m,
            },
        };
        let person = match pan.control {
            PanControlName::Fixed => None,
            PanControlName::Swing => Some(
                people
                    .iter()
                    .position(|p| p.id == pan.person)
                    .with_context(|| format!("pan_scanners[{i}].pan.person"))?,
            ),
        };
        pan_scanners.push(PanSetup {
            name: spec.name.clone(),
            device,
            track: SensorTrack {
                platform: platform.clone(),
                mount: Mount::from_position_rpy_deg(
                    Vec3::from(spec.position_m),
                    Vec3::new(0.0, 0.0, spec.yaw_deg),
                ),
            },
            control,
            start_rad: pan.angle_deg.to_radians(),
            person,
            tracker_sensor: match pan.target {
                PanTargetName::GroundTruth => None,
                PanTargetName::Tracker => Some(
                    s.sensors
                        .iter()
                        .position(|o| Some(&o.name) == pan.tracker_sensor.as_ref())
                        .with_context(|| format!("pan_scanners[{i}].pan.tracker_sensor"))?,
                ),
            },
            target_period: nanos_from_seconds(1.0 / pan.target_rate_hz),
            settings,
        });
    }
    let mut imus = Vec::new();
    for (i, (_, spec)) in s.all_imus().iter().enumerate() {
        let profile = bodyscan_sensors::ImuProfile::built_in(&spec.profile)?;
        let joint = Joint::ALL
            .into_iter()
            .find(|j| j.name() == spec.segment)
            .with_context(|| format!("imus[{i}].segment"))?;
        let person = people
            .iter()
            .position(|p| p.id == spec.person)
            .with_context(|| format!("imus[{i}]: no person {}", spec.person))?;
        let rate = spec.rate_hz.unwrap_or(profile.rate_hz);
        imus.push(ImuSetup {
            name: spec.name.clone(),
            person_id: spec.person,
            imu: SegmentImu::new(profile, person, joint, rate, spec.noise, s.seed, i as u64),
        });
    }
    let cameras = build_cameras(loaded, &platform)?;
    Ok(Setup {
        world: World { statics, people },
        sensors,
        pan_scanners,
        imus,
        cameras,
        camera_files: s.output.camera_files,
        duration: nanos_from_seconds(s.duration_s),
        seed: s.seed,
        max_pose_error_nanos,
        scene: s.output.scene,
    })
}

fn build_statics(loaded: &LoadedScenario) -> anyhow::Result<bodyscan_sim::world::StaticScene> {
    let e = &loaded.scenario.environment;
    let mut builder = StaticSceneBuilder::default();
    let [sx, sy] = e.size_m;
    builder.add(
        &TriangleMesh::floor_rectangle(sx, sy),
        &Affine3A::IDENTITY,
        e.floor_reflectance,
    );
    if matches!(e.kind, EnvironmentKind::Room | EnvironmentKind::Hall) {
        let (t, h) = (e.wall_thickness_m, e.wall_height_m);
        // Walls stand outside the floor's edges, so the floor's size is the free inner size.
        let along_x = TriangleMesh::cuboid(Vec3::new(sx * 0.5 + t, t * 0.5, h * 0.5));
        let along_y = TriangleMesh::cuboid(Vec3::new(t * 0.5, sy * 0.5 + t, h * 0.5));
        for side in [-1.0f32, 1.0] {
            let at_y = Affine3A::from_translation(Vec3::new(0.0, side * (sy + t) * 0.5, h * 0.5));
            builder.add(&along_x, &at_y, e.wall_reflectance);
            let at_x = Affine3A::from_translation(Vec3::new(side * (sx + t) * 0.5, 0.0, h * 0.5));
            builder.add(&along_y, &at_x, e.wall_reflectance);
        }
    }
    for b in &e.boxes {
        let [x, y, z] = b.size_m;
        let placement = Affine3A::from_rotation_translation(
            Quat::from_rotation_z(b.yaw_deg.to_radians()),
            Vec3::new(b.position_m[0], b.position_m[1], 0.5 * z),
        );
        builder.add(
            &TriangleMesh::cuboid(Vec3::new(x, y, z) * 0.5),
            &placement,
            b.reflectance,
        );
    }
    for (i, prop) in e.props.iter().enumerate() {
        let file = loaded.base_dir.join(&prop.file);
        let mesh = bodyscan_sim::props::load_gltf(&file)
            .with_context(|| format!("{}: environment.props[{i}].file", loaded.file.display()))?;
        let placement = Affine3A::from_scale_rotation_translation(
            Vec3::splat(prop.scale),
            Quat::from_rotation_z(prop.yaw_deg.to_radians()),
            Vec3::from(prop.position_m),
        );
        builder.add(&mesh, &placement, prop.reflectance);
    }
    Ok(builder.build())
}

fn posture_kind(step: &PostureStepSpec) -> PostureKind {
    let arms = match step.arms {
        ArmsName::Left => Arms::Left,
        ArmsName::Right => Arms::Right,
        ArmsName::Both => Arms::Both,
    };
    let exercise = |movement, default_range| PostureKind::Exercise {
        movement,
        arms,
        range_deg: step.range_deg.unwrap_or(default_range),
        period_s: step.period_s,
        asymmetry: 0.0,
    };
    match step.posture {
        PostureName::Standing => PostureKind::Standing,
        PostureName::SittingChair => PostureKind::SittingChair,
        PostureName::SittingFloor => PostureKind::SittingFloor,
        PostureName::Reaching => PostureKind::Reaching,
        PostureName::Squatting => PostureKind::Squatting,
        PostureName::Lying => PostureKind::Lying,
        PostureName::ShoulderAbduction => exercise(Exercise::ShoulderAbduction, 170.0),
        PostureName::ShoulderFlexion => exercise(Exercise::ShoulderFlexion, 170.0),
        PostureName::ElbowFlexion => exercise(Exercise::ElbowFlexion, 140.0),
    }
}

fn listed_person(
    p: &PersonSpec,
    id: u32,
    seed: u64,
    bodies: &BodyFactory,
    base_dir: &std::path::Path,
) -> anyhow::Result<Person> {
    let (mean_stature, _, mean_bmi, _) = ansur(p.sex);
    let stature_m = p.stature_m.unwrap_or(mean_stature);
    let phenotype = Phenotype {
        sex: p.sex,
        age_years: p.age_years,
        stature_m,
        mass_kg: p.mass_kg.unwrap_or(mean_bmi * stature_m * stature_m),
    };
    let motion = match (&p.walk, p.position_m) {
        (walk, position) if !p.postures.is_empty() => Motion::Performing {
            entry: walk.as_ref().map(path_of),
            position: Vec2::from(position.unwrap_or_default()),
            yaw_rad: p.yaw_deg.to_radians(),
            schedule: PostureSchedule::with_steps(
                p.postures
                    .iter()
                    .map(|s| ScheduleStep {
                        start_s: s.at_s,
                        kind: posture_kind(s),
                        yaw_rad: s.yaw_deg.map(f32::to_radians),
                    })
                    .collect(),
                p.transition_s,
                // No two people perform alike: range and timing vary per person, from the seed.
                PostureStyle::sample(&mut stream(
                    seed,
                    StreamPurpose::Appearance,
                    [u64::from(id), 0, 0],
                )),
            )
            .context("posture starts must increase")?,
        },
        (Some(w), _) => Motion::Walking(path_of(w)),
        (None, Some(pos)) => Motion::Standing {
            position: Vec2::from(pos),
            yaw_rad: p.yaw_deg.to_radians(),
        },
        (None, None) => anyhow::bail!("a person needs position_m or walk"),
    };
    let body = match (p.source, &p.body_file) {
        (BodySource::Gltf, Some(file)) => bodies.import(&base_dir.join(file), &phenotype)?,
        _ => bodies.build(p.source, &phenotype)?,
    };
    let body = p.looks.dress(&body);
    Ok(Person::new(
        id,
        Arc::new(body),
        motion,
        p.skin_reflectance,
        p.clothing_reflectance,
    )
    .with_looks(p.looks))
}

/// Draws `crowd.count` people from the seed. Positions are rejection-sampled; a crowd that does not fit
/// its area at the requested separation is an error, not a silently smaller crowd.
fn crowd_people(
    crowd: &CrowdSpec,
    seed: u64,
    first_id: u32,
    mut placed: Vec<Vec2>,
    platform_start: Vec2,
    bodies: &BodyFactory,
) -> anyhow::Result<Vec<Person>> {
    let mut rng = stream(seed, StreamPurpose::Crowd, [0, 0, 0]);
    let (lo, hi) = (Vec2::from(crowd.area_min_m), Vec2::from(crowd.area_max_m));
    let point = |rng: &mut bodyscan_sim::rng::SimRng| {
        Vec2::new(rng.random_range(lo.x..=hi.x), rng.random_range(lo.y..=hi.y))
    };
    let mut people = Vec::new();
    for k in 0..crowd.count {
        let sex = if rng.random::<f32>() < crowd.female_fraction {
            Sex::Female
        } else {
            Sex::Male
        };
        let (mean_h, sd_h, mean_bmi, sd_bmi) = ansur(sex);
        let z_h: f32 = Normal::new(0.0, 1.0)?.sample(&mut rng);
        let z_bmi: f32 = Normal::new(0.0, 1.0)?.sample(&mut rng);
        let stature_m = mean_h + sd_h * z_h.clamp(-2.5, 2.5);
        let bmi = (mean_bmi + sd_bmi * z_bmi).clamp(17.0, 40.0);
        let mut phenotype = Phenotype {
            sex,
            age_years: rng.random_range(18.0..70.0),
            stature_m,
            mass_kg: bmi * stature_m * stature_m,
        };
        if let Some(population) = crowd.population {
            // Its own stream per person, so the crowd's placement draws stay as they are.
            phenotype = population.sample(
                sex,
                &mut stream(seed, StreamPurpose::Population, [u64::from(k), 0, 0]),
            );
        }
        let start = (0..10_000)
            .map(|_| point(&mut rng))
            .find(|p| {
                p.distance(platform_start) >= crowd.sensor_clearance_m
                    && placed.iter().all(|q| q.distance(*p) >= crowd.min_separation_m)
            })
            .with_context(|| {
                format!(
                    "crowd: person {} of {} does not fit in the area at min_separation_m = {} (enlarge the area or lower count)",
                    k + 1,
                    crowd.count,
                    crowd.min_separation_m
                )
            })?;
        placed.push(start);
        let walking = rng.random::<f32>() < crowd.walking_fraction;
        let yaw_rad = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
        let speed = rng.random_range(crowd.speed_mps[0]..=crowd.speed_mps[1]);
        let turn = point(&mut rng);
        let motion = match (walking, PlanarPath::new(vec![start, turn], speed, true)) {
            (true, Some(path)) => Motion::Walking(path),
            _ => Motion::Standing {
                position: start,
                yaw_rad,
            },
        };
        let skin = rng.random_range(0.35..0.65);
        let clothing = rng.random_range(0.1..0.8);
        let looks = if crowd.looks {
            Looks::sample(
                &phenotype,
                &mut stream(seed, StreamPurpose::Appearance, [u64::from(k), 1, 0]),
            )
        } else {
            Looks::default()
        };
        let body = bodies
            .build(crowd.source, &phenotype)
            .with_context(|| format!("crowd person {}", k + 1))?;
        people.push(
            Person::new(
                first_id + k,
                Arc::new(looks.dress(&body)),
                motion,
                skin,
                clothing,
            )
            .with_looks(looks),
        );
    }
    Ok(people)
}

// Cameras.

/// One camera of the run.
pub struct CameraSetup {
    /// Name: frame id of its body frame (`<name>_optical` is the optical frame) and topic component.
    pub name: String,
    /// The camera model with its run settings.
    pub camera: bodyscan_sensors::PinholeCamera,
    /// Where it is over time.
    pub track: SensorTrack,
    /// What is written, sorted.
    pub streams: Vec<CameraStream>,
}

fn build_cameras(
    loaded: &LoadedScenario,
    platform: &PlatformMotion,
) -> anyhow::Result<Vec<CameraSetup>> {
    let s = &loaded.scenario;
    let mut cameras = Vec::new();
    for (i, spec) in s.cameras.iter().enumerate() {
        let mut profile = s
            .camera_profile(spec, &loaded.base_dir)
            .map_err(anyhow::Error::msg)?;
        if let Some(readout) = spec.readout_ms {
            profile.readout_ms = readout;
        }
        let rate_hz = spec
            .rate_hz
            .unwrap_or_else(|| profile.rates_hz.iter().cloned().fold(0.0, f64::max));
        let streams = spec.streams_or_default(&profile);
        let settings = bodyscan_sensors::CameraSettings {
            rate_hz,
            noise: spec.noise,
            supersampling: spec.supersampling,
            normals: streams.contains(&CameraStream::Normals),
            seed: s.seed,
            camera_index: i as u64,
            max_pose_error_nanos: nanos_from_seconds(s.output.max_pose_error_ms / 1000.0),
            keep_work: true,
        };
        let camera = bodyscan_sensors::PinholeCamera::new(profile, settings)
            .with_context(|| format!("cameras[{i}]"))?;
        cameras.push(CameraSetup {
            name: spec.name.clone(),
            camera,
            track: SensorTrack {
                platform: platform.clone(),
                mount: Mount::from_position_rpy_deg(
                    Vec3::from(spec.position_m),
                    Vec3::from(spec.rpy_deg),
                ),
            },
            streams,
        });
    }
    Ok(cameras)
}
