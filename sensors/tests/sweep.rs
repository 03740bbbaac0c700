//! Sweeps cast against small worlds whose answers are known in closed form.

use std::f32::consts::PI;
use std::sync::Arc;

use glam::{Affine3A, Vec2, Vec3};

use bodyscan_human::{BodyPart, Phenotype, ProceduralBody, Sex};
use bodyscan_sensors::{
    observe_people, scan_sweep, BuiltInProfile, LidarSettings, Mount, PlatformMotion,
    RotatingLidar, RotatingLidarProfile, ScanSettings, SensorTrack, Sweep,
};
use bodyscan_sim::geometry::TriangleMesh;
use bodyscan_sim::motion::PlanarPath;
use bodyscan_sim::world::{Motion, Person, StaticSceneBuilder, World};

const SENSOR_HEIGHT_M: f32 = 1.35;

fn lidar(name: &str, rate_hz: f64, noise: bool) -> RotatingLidar {
    RotatingLidar::new(
        RotatingLidarProfile::built_in(name).unwrap(),
        &LidarSettings {
            rate_hz,
            columns: None,
            noise,
        },
    )
    .unwrap()
}

fn static_track() -> SensorTrack {
    SensorTrack {
        platform: PlatformMotion::Static {
            world_from_platform: Affine3A::IDENTITY,
        },
        mount: Mount::from_position_rpy_deg(Vec3::new(0.0, 0.0, SENSOR_HEIGHT_M), Vec3::ZERO),
    }
}

fn person(id: u32, sex: Sex, motion: Motion) -> Person {
    Person::new(
        bodyscan_sim::world::PersonId::new(id).expect("ids start at 1"),
        Arc::new(ProceduralBody::build(&Phenotype::average(sex)).unwrap()),
        motion,
        0.5,
        0.4,
    )
}

/// A floor of 400 x 400 m (past every profile's range) and nothing else, plus `people`.
fn floor_world(people: Vec<Person>) -> World {
    let mut statics = StaticSceneBuilder::default();
    statics.add(
        &TriangleMesh::floor_rectangle(400.0, 400.0),
        &Affine3A::IDENTITY,
        0.3,
    );
    World {
        statics: statics.build(),
        people,
    }
}

fn settings() -> ScanSettings {
    ScanSettings::new(7, 0)
}

fn person_points(sweep: &Sweep, id: u32) -> Vec<(Vec3, f32, u16)> {
    sweep
        .points
        .iter()
        .filter(|p| p.instance == id)
        .map(|p| (p.position, p.time_s, p.part))
        .collect()
}

#[test]
fn columns_per_sweep_follow_the_rate() {
    // HDL-32E: one column per 46.08 µs firing cycle.
    for (rate, columns) in [(5.0, 4340), (10.0, 2170), (20.0, 1085)] {
        let l = lidar("velodyne_hdl32e", rate, false);
        let sweep = scan_sweep(&l, &static_track(), &floor_world(vec![]), 0, &settings());
        assert_eq!(sweep.columns, columns, "{rate} Hz");
        assert_eq!(sweep.points.len(), 32 * columns);
        // Firing times span the sweep: last column starts one column before the sweep's end.
        let last = sweep.points[sweep.columns - 1].time_s as f64;
        let period = 1.0 / rate;
        assert!((last - period * (columns as f64 - 1.0) / columns as f64).abs() < 1e-6);
    }
}

/// Each point carries its own laser's firing time after the sweep's start, the same bits as the column's
/// start plus the laser's firing offset less the sweep's start, in later sweeps too (whose starts are
/// rounded to whole nanoseconds).
#[test]
fn every_point_is_stamped_with_its_own_firing_time() {
    for name in RotatingLidarProfile::built_in_names() {
        let rate = RotatingLidarProfile::built_in(name).unwrap().rates_hz[0];
        let l = lidar(name, rate, false);
        let in_view = l.columns_in_view();
        for k in [0, 1, 7] {
            let sweep = scan_sweep(&l, &static_track(), &floor_world(vec![]), k, &settings());
            assert_eq!(sweep.points.len(), l.rings() * in_view.len(), "{name}");
            for laser in l.lasers() {
                for (position, &c) in in_view.iter().enumerate() {
                    let fired = l.column_start(k, c) + laser.firing_offset_nanos - l.sweep_start(k);
                    let p = &sweep.points[laser.ring as usize * in_view.len() + position];
                    assert_eq!(
                        p.time_s.to_bits(),
                        (fired.as_secs_f64() as f32).to_bits(),
                        "{name} sweep {k} column {c} ring {}",
                        laser.ring
                    );
                    assert_eq!(p.ring, laser.ring);
                }
            }
        }
    }
}

#[test]
fn floor_returns_match_the_closed_form_and_table_elevations() {
    // A sensor at height h sees a flat floor at r = h / sin(−elevation) for every downward laser.
    for name in RotatingLidarProfile::built_in_names() {
        let rate = RotatingLidarProfile::built_in(name).unwrap().rates_hz[0];
        let l = lidar(name, rate, false);
        if l.rings() == 1 {
            // A planar scanner looks level: no floor (see the planar test below).
            continue;
        }
        let sweep = scan_sweep(&l, &static_track(), &floor_world(vec![]), 0, &settings());
        let table = &l.profile().elevation_deg;
        let resolution = l.profile().range_resolution_m;
        let mut checked = 0;
        for laser in l.lasers() {
            let e = laser.elevation_rad;
            let ring = laser.ring as usize;
            let row = &sweep.points[ring * sweep.columns..(ring + 1) * sweep.columns];
            assert!(row.iter().all(|p| p.ring == laser.ring));
            // Height of this laser's origin above the floor.
            let h = SENSOR_HEIGHT_M + l.profile().lidar_frame_z_m + laser.vertical_offset_m;
            let expected = h / (-e).sin();
            if e >= -0.01
                || expected > 0.95 * l.profile().max_range_m
                || expected < l.profile().min_range_m
            {
                // Up, level, or out of range: no floor return.
                assert!(
                    row.iter()
                        .all(|p| p.range_m.is_nan() && p.position.x.is_nan()),
                    "{name} ring {ring}"
                );
                continue;
            }
            for p in row.iter().step_by(97) {
                assert!(
                    (p.range_m - expected).abs() <= resolution * 0.5 + 1e-4 * expected,
                    "{name} laser {}: {} vs {expected}",
                    laser.id,
                    p.range_m
                );
                // The point's elevation seen from the laser origin is the table's.
                let r_xy = l.profile().beam_origin_radius_m;
                let origin_z = l.profile().lidar_frame_z_m + laser.vertical_offset_m;
                let horizontal = (p.position.truncate().length() - r_xy).max(0.0);
                let elevation = (p.position.z - origin_z).atan2(horizontal).to_degrees();
                assert!(
                    (elevation - table[laser.id]).abs() < 0.02,
                    "{name} laser {}: {elevation}° vs table {}°",
                    laser.id,
                    table[laser.id]
                );
                checked += 1;
            }
        }
        assert!(checked > 50, "{name}: only {checked} floor points checked");
    }
}

#[test]
fn a_person_gets_labels_consistent_with_their_points() {
    // A man 5 m ahead on +x, facing the sensor (yaw π): body angle 0.
    let world = floor_world(vec![person(
        1,
        Sex::Male,
        Motion::Standing {
            position: Vec2::new(5.0, 0.0),
            yaw_rad: PI,
        },
    )]);
    let l = lidar("velodyne_hdl32e", 10.0, false);
    let track = static_track();
    let sweep = scan_sweep(&l, &track, &world, 0, &settings());
    let seen = observe_people(&l, &track, &world, &sweep);
    assert_eq!(seen.len(), 1);
    let o = &seen[0];
    let points = person_points(&sweep, 1);
    assert_eq!(o.num_points as usize, points.len());
    assert!(points.len() > 300, "{} points", points.len());
    assert!(
        o.body_angle_rad.abs() < 1e-5,
        "body angle {}",
        o.body_angle_rad
    );
    assert!((o.ground_distance_m - 5.0).abs() < 1e-5);
    assert!((o.distance_m - (25.0f32 + SENSOR_HEIGHT_M * SENSOR_HEIGHT_M).sqrt()).abs() < 1e-4);
    assert!((o.position_sensor - Vec3::new(5.0, 0.0, -SENSOR_HEIGHT_M)).length() < 1e-5);
    // Mid-sweep the head faces +x: that is when the label is taken.
    assert!(
        (o.t_nanos.as_nanos() as f64 - 50e6).abs() < 1e5,
        "label at {} ns",
        o.t_nanos
    );
    // The points lie on the person: the body origin is the floor point between the feet, the trunk stands a
    // few cm behind it, and the front surface faces the sensor.
    let centroid = points.iter().map(|p| p.0).sum::<Vec3>() / points.len() as f32;
    let ground = centroid.truncate().length();
    assert!(
        (4.8..5.1).contains(&ground),
        "centroid ground distance {ground}"
    );
    assert!(centroid.y.abs() < 0.05, "centroid y {}", centroid.y);
    // Every person point carries a body part; both legs and the torso are seen.
    assert!(points.iter().all(|p| BodyPart::from_id(p.2).is_some()));
    for part in [
        BodyPart::Torso,
        BodyPart::LeftUpperLeg,
        BodyPart::RightUpperLeg,
    ] {
        assert!(
            points.iter().any(|p| p.2 == part.id()),
            "no {part:?} points"
        );
    }
    // Nothing else got that instance, and the floor (instance 0) is everywhere else.
    assert!(sweep.points.iter().all(|p| p.instance <= 1));
}

#[test]
fn body_angle_follows_the_facing() {
    // Facing away from the sensor: |angle| = π; turned left by 90°: +π/2.
    for (yaw, expected) in [(0.0, PI), (-PI / 2.0, PI / 2.0), (PI / 2.0, -PI / 2.0)] {
        let world = floor_world(vec![person(
            3,
            Sex::Female,
            Motion::Standing {
                position: Vec2::new(4.0, 0.0),
                yaw_rad: yaw,
            },
        )]);
        let l = lidar("velodyne_vlp16", 10.0, false);
        let sweep = scan_sweep(&l, &static_track(), &world, 0, &settings());
        let o = &observe_people(&l, &static_track(), &world, &sweep)[0];
        let d = bodyscan_sim::geometry::wrap_angle(o.body_angle_rad - expected).abs();
        assert!(
            d < 1e-5,
            "yaw {yaw}: body angle {} vs {expected}",
            o.body_angle_rad
        );
    }
}

#[test]
fn a_fast_sideways_walker_is_skewed_as_the_firing_times_predict() {
    // A man 5 m ahead walks along +y at 5 m/s, crossing y = 0 at mid-sweep (t = 50 ms).
    let speed = 5.0;
    let y0 = -speed * 0.05;
    let walker = Motion::Walking(
        PlanarPath::new(
            vec![Vec2::new(5.0, y0), Vec2::new(5.0, y0 + 10.0)],
            speed,
            false,
        )
        .unwrap(),
    );
    let world = floor_world(vec![person(1, Sex::Male, walker)]);
    let l = lidar("velodyne_hdl32e", 10.0, false);
    let s = settings();
    let sweep = scan_sweep(&l, &static_track(), &world, 0, &s);
    assert!(sweep.stats.max_pose_error_nanos <= s.max_pose_error_nanos);
    // Head, neck, torso and pelvis move with the body origin; limbs swing about it.
    let trunk = [
        BodyPart::Head,
        BodyPart::Neck,
        BodyPart::Torso,
        BodyPart::Pelvis,
    ]
    .map(BodyPart::id);
    let torso: Vec<(Vec3, f32)> = person_points(&sweep, 1)
        .into_iter()
        .filter(|p| trunk.contains(&p.2))
        .map(|p| (p.0, p.1))
        .collect();
    assert!(torso.len() > 50, "{} trunk points", torso.len());
    // Each torso point sits where the body was at its own firing time (within the pose bound's 2.5 cm and
    // the torso's half-width), not where it was at the sweep's start (25 cm behind).
    let offsets: Vec<f32> = torso.iter().map(|(p, t)| p.y - (y0 + speed * t)).collect();
    let mean = offsets.iter().sum::<f32>() / offsets.len() as f32;
    assert!(
        mean.abs() < 0.03,
        "mean torso offset from the body at firing time: {mean} m"
    );
    let from_start: f32 = torso.iter().map(|(p, _)| p.y - y0).sum::<f32>() / torso.len() as f32;
    assert!(
        from_start > 0.2,
        "points should lead the sweep-start pose by ≈ 25 cm, got {from_start}"
    );
    // The sweep meets the walker earlier than a static person at the same crossing point: clockwise, the
    // beam comes from +y, towards which they walk. Times of torso points cluster at the crossing.
    let t_mean = torso.iter().map(|p| p.1).sum::<f32>() / torso.len() as f32;
    assert!((t_mean - 0.05).abs() < 0.002, "torso seen at {t_mean} s");
}

#[test]
fn same_sweep_on_one_thread_and_on_four() {
    let world = floor_world(vec![
        person(
            1,
            Sex::Male,
            Motion::Standing {
                position: Vec2::new(3.0, 1.0),
                yaw_rad: 0.3,
            },
        ),
        person(
            2,
            Sex::Female,
            Motion::Walking(
                PlanarPath::new(vec![Vec2::new(-2.0, -3.0), Vec2::new(-2.0, 3.0)], 1.3, true)
                    .unwrap(),
            ),
        ),
    ]);
    let l = lidar("ouster_os0_32", 10.0, true);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| scan_sweep(&l, &static_track(), &world, 3, &settings()))
    };
    let (a, b) = (run(1), run(4));
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(p.range_m.to_bits(), q.range_m.to_bits());
        assert_eq!(
            p.position.to_array().map(f32::to_bits),
            q.position.to_array().map(f32::to_bits)
        );
        assert_eq!((p.instance, p.part, p.ring), (q.instance, q.part, q.ring));
    }
    assert_eq!(a.points_per_person, b.points_per_person);
}

#[test]
fn noise_has_the_profile_sigma_and_is_off_when_asked() {
    let world = floor_world(vec![]);
    let exact = scan_sweep(
        &lidar("velodyne_hdl32e", 10.0, false),
        &static_track(),
        &world,
        0,
        &settings(),
    );
    let noisy = scan_sweep(
        &lidar("velodyne_hdl32e", 10.0, true),
        &static_track(),
        &world,
        0,
        &settings(),
    );
    let diffs: Vec<f64> = exact
        .points
        .iter()
        .zip(&noisy.points)
        .filter(|(a, b)| a.range_m.is_finite() && b.range_m.is_finite())
        .map(|(a, b)| (b.range_m - a.range_m) as f64)
        .collect();
    assert!(diffs.len() > 10_000);
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    let sd = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
    let sigma = 0.02;
    assert!(mean.abs() < 0.002, "noise mean {mean}");
    assert!((sd - sigma).abs() < 0.1 * sigma, "noise sd {sd} vs {sigma}");
    // Dropouts: the exact sweep has returns where the noisy one lost them, at about the profile's rate.
    let lost = exact
        .points
        .iter()
        .zip(&noisy.points)
        .filter(|(a, b)| a.range_m.is_finite() && b.range_m.is_nan())
        .count() as f64;
    let returns = exact
        .points
        .iter()
        .filter(|p| p.range_m.is_finite())
        .count() as f64;
    assert!((lost / returns) < 0.004, "dropout rate {}", lost / returns);
}

#[test]
fn intensity_is_reflectance_times_cosine_over_range_squared() {
    let l = lidar("velodyne_hdl32e", 10.0, false);
    let sweep = scan_sweep(&l, &static_track(), &floor_world(vec![]), 0, &settings());
    let mut checked = 0;
    for (p, t) in sweep.points.iter().zip(&sweep.hit_distance_m) {
        if !p.range_m.is_finite() {
            continue;
        }
        // Floor: cos(incidence) = height / range.
        let expected = 0.3 * (SENSOR_HEIGHT_M / t) / (t * t);
        assert!(
            (p.intensity - expected).abs() < 1e-3 * expected,
            "{} vs {expected}",
            p.intensity
        );
        checked += 1;
    }
    assert!(checked > 10_000);
}

#[test]
fn keeping_work_between_sweeps_changes_nothing() {
    // Standing and walking people; a static sensor (which keeps rays, background and standing people) and a
    // moving one (which keeps unchanged poses). Every sweep must equal the one cast from scratch, bit for bit.
    let world = floor_world(vec![
        person(
            1,
            Sex::Male,
            Motion::Standing {
                position: Vec2::new(3.0, 0.5),
                yaw_rad: 2.0,
            },
        ),
        person(
            2,
            Sex::Female,
            Motion::Standing {
                position: Vec2::new(-2.0, -2.0),
                yaw_rad: 0.0,
            },
        ),
        person(
            3,
            Sex::Male,
            Motion::Walking(
                PlanarPath::new(vec![Vec2::new(2.0, -3.0), Vec2::new(2.0, 3.0)], 1.5, true)
                    .unwrap(),
            ),
        ),
        person(
            4,
            Sex::Female,
            Motion::Walking(
                PlanarPath::new(vec![Vec2::new(-4.0, 1.0), Vec2::new(4.0, 2.0)], 1.2, true)
                    .unwrap(),
            ),
        ),
    ]);
    let moving = SensorTrack {
        platform: PlatformMotion::Path(
            PlanarPath::new(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0)], 0.5, true).unwrap(),
        ),
        mount: Mount::from_position_rpy_deg(Vec3::new(0.0, 0.0, SENSOR_HEIGHT_M), Vec3::ZERO),
    };
    for noise in [false, true] {
        let l = lidar("velodyne_vlp16", 10.0, noise);
        for track in [static_track(), moving.clone()] {
            let fresh = ScanSettings {
                keep_work: false,
                ..settings()
            };
            let mut kept = bodyscan_sensors::LidarCaster::new(&l, &track, &world, settings());
            let mut anew = bodyscan_sensors::LidarCaster::new(&l, &track, &world, fresh);
            for k in 0..4 {
                let (a, b) = (kept.sweep(k), anew.sweep(k));
                assert!(a.points_per_person.iter().sum::<u32>() > 100);
                assert_eq!(a.points_per_person, b.points_per_person, "sweep {k}");
                for (p, q) in a.points.iter().zip(&b.points) {
                    assert_eq!(
                        p.position.to_array().map(f32::to_bits),
                        q.position.to_array().map(f32::to_bits),
                        "sweep {k}, noise {noise}"
                    );
                    assert_eq!(
                        (p.instance, p.part, p.range_m.to_bits()),
                        (q.instance, q.part, q.range_m.to_bits())
                    );
                }
                for (s, t) in a.hit_distance_m.iter().zip(&b.hit_distance_m) {
                    assert_eq!(s.to_bits(), t.to_bits());
                }
            }
        }
    }
}

#[test]
fn a_walkers_body_angle_follows_the_walking_direction() {
    // Walking along +y past the sensor 4 m ahead: facing +y while the sensor is at −x, so −90°.
    let path =
        PlanarPath::new(vec![Vec2::new(4.0, -3.0), Vec2::new(4.0, 3.0)], 1.2, false).unwrap();
    let world = floor_world(vec![person(1, Sex::Female, Motion::Walking(path))]);
    let l = lidar("velodyne_hdl32e", 10.0, false);
    for k in [20, 25, 30] {
        let sweep = scan_sweep(&l, &static_track(), &world, k, &settings());
        let o = &observe_people(&l, &static_track(), &world, &sweep)[0];
        let p = o.position_world;
        let expected = bodyscan_sim::geometry::wrap_angle(PI / 2.0 - (-p.y).atan2(-p.x));
        assert!((o.state.yaw_rad - PI / 2.0).abs() < 1e-5);
        assert!(
            (o.body_angle_rad - expected).abs() < 1e-5,
            "sweep {k}: {} vs {expected}",
            o.body_angle_rad
        );
        assert_eq!(o.state.posture.name(), "walking");
        assert!((o.state.speed_mps - 1.2).abs() < 1e-6);
    }
}

#[test]
fn a_planar_scanner_reports_its_steps_and_sees_a_wall_where_it_stands() {
    // UTM-30LX at 1 m facing a wall 2 m ahead (x = 2): steps −135…+135° at 0.25°, step 540 straight ahead,
    // 25 ms per scan, range 2 / cos(θ) across the wall.
    let mut statics = StaticSceneBuilder::default();
    statics.add(
        &TriangleMesh::cuboid(Vec3::new(0.05, 10.0, 2.0)),
        &Affine3A::from_translation(Vec3::new(2.05, 0.0, 1.0)),
        0.5,
    );
    let world = World {
        statics: statics.build(),
        people: vec![],
    };
    let l = lidar("hokuyo_utm30lx", 40.0, false);
    let track = SensorTrack {
        platform: PlatformMotion::Static {
            world_from_platform: Affine3A::IDENTITY,
        },
        mount: Mount::from_position_rpy_deg(Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO),
    };
    let sweep = scan_sweep(&l, &track, &world, 3, &settings());
    assert_eq!((sweep.rings, sweep.columns), (1, 1081));
    let (first, last) = sweep.angle_span_rad;
    assert!((first.to_degrees() + 135.0).abs() < 1e-3 && (last.to_degrees() - 135.0).abs() < 1e-3);
    assert_eq!((sweep.t_end - sweep.t_start).as_nanos(), 25_000_000);
    for (step, p) in sweep.points.iter().enumerate() {
        let angle = (step as f32 - 540.0) * 0.25f32.to_radians();
        // Steps are 25 ms / 1440 apart, counted from the −135° step's place in the revolution.
        let expected_t = (step as f64 + 180.0) * 0.025 / 1440.0;
        assert!((p.time_s as f64 - expected_t).abs() < 1e-7, "step {step}");
        if angle.abs() < 60f32.to_radians() {
            let expected = 2.0 / angle.cos();
            assert!(
                (p.range_m - expected).abs() <= 0.0005 + 1e-4,
                "step {step}: {} vs {expected}",
                p.range_m
            );
            assert!(
                (p.position.y.atan2(p.position.x) - angle).abs() < 1e-3,
                "step {step}"
            );
        }
    }
    assert!(sweep.points[540].position.y.abs() < 1e-4);
}

#[test]
fn a_tilted_sensor_finds_every_hit_that_casting_each_ray_finds() {
    // seed 000's set-up: an RS-16 turned on its side (spin axis level), a person standing 3 m away. Which
    // people a column tests is decided from circles on the plane across the spin axis; for a tilted
    // sensor that plane is upright, so the circles must hold the person's height, not their floor plan.
    let world = floor_world(vec![person(
        1,
        Sex::Male,
        Motion::Standing {
            position: Vec2::new(3.0, -0.7),
            yaw_rad: 2.9,
        },
    )]);
    let track = SensorTrack {
        platform: PlatformMotion::Static {
            world_from_platform: Affine3A::IDENTITY,
        },
        mount: Mount::from_position_rpy_deg(Vec3::new(0.0, 0.0, 1.2), Vec3::new(90.0, 0.0, 0.0)),
    };
    let l = lidar("robosense_rs16", 10.0, false);
    // Nothing kept: a person standing still before a static sensor would otherwise be cast with the
    // static world, by every ray.
    let keep = ScanSettings {
        keep_rays: true,
        keep_work: false,
        ..settings()
    };
    let posed: Vec<_> = world
        .people
        .iter()
        .enumerate()
        .map(|(i, p)| {
            bodyscan_sim::world::PosedPerson::new(i, p, bodyscan_sim::time::SimTime::START)
        })
        .collect();
    let scene = bodyscan_sim::world::CastScene::new(&world.statics, &posed);
    for k in 0..3 {
        let sweep = scan_sweep(&l, &track, &world, k, &keep);
        assert!(
            sweep.points_per_person[0] > 100,
            "sweep {k} sees the person"
        );
        for (ray, t) in sweep.rays.iter().zip(&sweep.hit_distance_m) {
            let alone = scene.cast(ray).map_or(f32::INFINITY, |h| h.t);
            assert_eq!(alone.to_bits(), t.to_bits(), "sweep {k}: {ray:?}");
        }
    }
}
