//! Seed 002's device — a vertical UTM-30LX with two mirrors on a pan mount — against worlds whose answers
//! are known in closed form.

use std::sync::Arc;

use glam::{Affine3A, Vec2, Vec3};

use bodyscan_human::{Phenotype, ProceduralBody, Sex};
use bodyscan_sensors::{
    BuiltInProfile, Mount, PanControl, PanLimits, PanScan, PanScanCaster, PanScanner,
    PanScannerProfile, PanScannerSettings, PanTarget, PanTrajectory, PlatformMotion, SensorTrack,
};
use bodyscan_sim::geometry::TriangleMesh;
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{Motion, Person, StaticSceneBuilder, World};

const DEVICE_HEIGHT_M: f32 = 1.0;
const WALL_X_M: f32 = 1.5;

fn device(mirrors: bool, noise: bool) -> PanScanner {
    device_named("seed002_pan_mirrors", mirrors, noise)
}

fn device_named(name: &str, mirrors: bool, noise: bool) -> PanScanner {
    PanScanner::new(
        PanScannerProfile::built_in(name).unwrap(),
        &PanScannerSettings {
            noise,
            mirrors,
            seed: 11,
            sensor_index: 0,
            max_pose_error_nanos: SimDuration::from_millis(5),
        },
    )
    .unwrap()
}

fn track() -> SensorTrack {
    SensorTrack {
        platform: PlatformMotion::Static {
            world_from_platform: Affine3A::IDENTITY,
        },
        mount: Mount::from_position_rpy_deg(Vec3::new(0.0, 0.0, DEVICE_HEIGHT_M), Vec3::ZERO),
    }
}

/// A white wall whose face is the plane x = 1.5 m, 20 m wide and 4 m tall, and `people`.
fn wall_world(people: Vec<Person>) -> World {
    let mut statics = StaticSceneBuilder::default();
    statics.add(
        &TriangleMesh::cuboid(Vec3::new(0.05, 10.0, 2.0)),
        &Affine3A::from_translation(Vec3::new(WALL_X_M + 0.05, 0.0, 2.0)),
        0.8,
    );
    World {
        statics: statics.build(),
        people,
    }
}

fn fixed_pan(angle_rad: f32, device: &PanScanner, until_nanos: u64) -> PanTrajectory {
    let mut pan = PanTrajectory::new(device.pan_limits(), PanControl::Fixed(angle_rad), 0.0);
    pan.advance_to(
        SimTime::from_nanos(until_nanos),
        SimDuration::from_millis(25),
        |_| None,
    );
    pan
}

fn scan(device: &PanScanner, world: &World, k: u64, pan: &PanTrajectory) -> PanScan {
    let track = track();
    PanScanCaster::new(
        device,
        &track,
        world,
        PanScannerSettings {
            noise: device.scanner().noise(),
            mirrors: !device.mirrors().is_empty(),
            seed: 11,
            sensor_index: 0,
            max_pose_error_nanos: SimDuration::from_millis(5),
        },
    )
    .scan(k, pan)
}

#[test]
fn steps_follow_the_urg_convention_stood_up() {
    let d = device(true, false);
    assert_eq!(d.steps(), 1081);
    // URG: angle = (step − 540) · 0.25°, counter-clockwise; stood up, the scanner's +y is up.
    for (step, expected) in [
        (0usize, Vec3::new(-1.0, 0.0, -1.0).normalize()),
        (180, -Vec3::Z),
        (540, Vec3::X),
        (900, Vec3::Z),
        (1080, Vec3::new(-1.0, 0.0, 1.0).normalize()),
    ] {
        assert!(
            (d.step_direction(step) - expected).length() < 1e-5,
            "step {step}: {}",
            d.step_direction(step)
        );
        let angle = (step as f32 - 540.0) * 0.25f32.to_radians();
        assert!((d.step_angle_rad(step) - angle).abs() < 1e-5);
    }
    // The stand-up roll maps the scanner's (cos θ, sin θ, 0) onto the head's x–z plane.
    let q = PanScanner::head_from_scanner();
    for step in [0usize, 300, 540, 777, 1080] {
        let theta = d.step_angle_rad(step);
        let scanner_frame = Vec3::new(theta.cos(), theta.sin(), 0.0);
        assert!((q * scanner_frame - d.step_direction(step)).length() < 1e-5);
    }
    // Each step fires 25 ms / 1440 after the one before.
    let dt = d.step_time(2, 1) - d.step_time(2, 0);
    assert!((17_361..=17_362).contains(&dt.as_nanos()), "{dt}");
}

#[test]
fn a_wall_seen_through_each_mirror_lands_where_the_reflection_puts_it() {
    // Upper mirror: catches +92…+117° (wide: +92…+134°); lower: −117…−92° (−134…−92°).
    for (name, last_caught_deg) in [
        ("seed002_pan_mirrors", 117.0),
        ("seed002_pan_mirrors_wide", 134.0),
    ] {
        wall_through_mirrors(&device_named(name, true, false), last_caught_deg);
    }
}

fn wall_through_mirrors(d: &PanScanner, last_caught_deg: f32) {
    let world = wall_world(vec![]);
    let pan = fixed_pan(0.0, d, 1_000_000_000);
    let s = scan(d, &world, 3, &pan);
    let mirrors = d.mirrors();
    assert_eq!(mirrors.len(), 2);
    let mut seen = [0usize; 3];
    for p in s.points.iter().filter(|p| p.range_m.is_finite()) {
        let direction = d.step_direction(p.step as usize);
        // Closed form: a folded beam travels the line from the mirror image of the scanner's centre
        // along the reflected direction; a direct one from the centre itself.
        let (origin, dir) = match p.mirror {
            0 => (Vec3::ZERO, direction),
            m => {
                let mirror = &mirrors[m as usize - 1];
                (mirror.image_of(Vec3::ZERO), mirror.reflect(direction))
            }
        };
        if dir.x <= 0.1 {
            continue; // not towards the wall
        }
        let along = (WALL_X_M - origin.x) / dir.x;
        let expected = origin + dir * along;
        // The head frame is the device frame at pan 0; the device stands at 1 m.
        let hit_z = expected.z + DEVICE_HEIGHT_M;
        if !(0.05..3.95).contains(&hit_z) {
            continue;
        }
        seen[p.mirror as usize] += 1;
        assert!(
            (p.position - expected).length() < 1e-3,
            "step {} mirror {}: {} vs {expected}",
            p.step,
            p.mirror,
            p.position
        );
        // The measured range is the whole path, the fold included.
        assert!((p.range_m - along).abs() < 1e-3, "step {}", p.step);
    }
    // Both mirrors send beams onto the wall, each from its own virtual scanner.
    assert!(seen.iter().all(|&n| n > 50), "{seen:?}");
    // Each mirror catches the beams its profile says.
    let caught = |deg: f32| (91.9..last_caught_deg + 0.1).contains(&deg);
    for p in s.points.iter().filter(|p| p.mirror != 0) {
        let deg = d.step_angle_rad(p.step as usize).to_degrees();
        match p.mirror {
            1 => assert!(caught(deg), "{deg}"),
            2 => assert!(caught(-deg), "{deg}"),
            m => panic!("mirror {m}"),
        }
    }
}

#[test]
fn the_wall_at_1_5_m_with_noise_on() {
    // Seed 002, 4.1: a white wall 1.5 m ahead; the paper found a mean error of 7 mm, 87 % of points
    // within 20 mm and none beyond 40 mm. Here: the profile's noise (σ 15 mm, 1 mm steps), 40 scans.
    let d = device(true, true);
    let world = wall_world(vec![]);
    let pan = fixed_pan(0.0, &d, 2_000_000_000);
    let mut errors = Vec::new();
    let mut by_mirror = [0usize; 3];
    for k in 0..40 {
        for p in scan(&d, &world, k, &pan).points {
            if p.range_m.is_finite() && p.instance == 0 && p.position.x > 1.0 {
                // Distance error along x: the wall is the plane x = 1.5 m in the device frame.
                errors.push(p.position.x - WALL_X_M);
                by_mirror[p.mirror as usize] += 1;
            }
        }
    }
    let n = errors.len() as f32;
    let mean = errors.iter().sum::<f32>() / n;
    let mean_abs = errors.iter().map(|e| e.abs()).sum::<f32>() / n;
    let within = errors.iter().filter(|e| e.abs() <= 0.02).count() as f32 / n;
    let max = errors.iter().fold(0.0f32, |m, e| m.max(e.abs()));
    println!(
        "wall 1.5 m: {} points (direct {}, upper {}, lower {}); mean error {:+.1} mm, mean |error| {:.1} mm, \
         within 20 mm {:.1} %, max {:.1} mm",
        errors.len(),
        by_mirror[0],
        by_mirror[1],
        by_mirror[2],
        mean * 1e3,
        mean_abs * 1e3,
        within * 100.0,
        max * 1e3
    );
    // The noise is unbiased and its spread is the profile's: x error = range error · cos(angle to the
    // wall), so a little tighter than σ = 15 mm along the range.
    assert!(mean.abs() < 0.002, "{mean}");
    assert!((0.78..0.93).contains(&within), "{within}");
    assert!((0.04..0.09).contains(&max), "{max}");
}

#[test]
fn turning_the_mirrors_off_removes_exactly_the_mirror_points() {
    let person = Person::new(
        bodyscan_sim::world::PersonId::nth(0),
        Arc::new(ProceduralBody::build(&Phenotype::average(Sex::Female)).unwrap()),
        Motion::Standing {
            position: Vec2::new(1.2, 0.0),
            yaw_rad: std::f32::consts::PI,
        },
        0.5,
        0.4,
    );
    let world = wall_world(vec![person]);
    let with = device(true, true);
    let without = device(false, true);
    let pan = fixed_pan(0.02, &with, 1_000_000_000);
    let (a, b) = (
        scan(&with, &world, 5, &pan),
        scan(&without, &world, 5, &pan),
    );
    let mut mirror_points_on_person = 0;
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(p.step, q.step);
        assert_eq!(q.mirror, 0);
        if p.mirror == 0 {
            // Same step, same noise draw: the same point, bit for bit (NaN for both on a miss).
            assert_eq!(
                p.position.to_array().map(f32::to_bits),
                q.position.to_array().map(f32::to_bits)
            );
            assert_eq!(
                (p.instance, p.part, p.range_m.to_bits()),
                (q.instance, q.part, q.range_m.to_bits())
            );
        } else {
            // Without the mirror that beam goes up or down and back: it never meets the person ahead.
            assert_ne!(q.instance, 1);
            mirror_points_on_person += u32::from(p.instance == 1);
        }
    }
    assert_eq!(a.points_per_person[0][0], b.points_per_person[0][0]);
    assert_eq!(
        a.points_per_person[0][1] + a.points_per_person[0][2],
        mirror_points_on_person
    );
    assert!(mirror_points_on_person > 50, "{mirror_points_on_person}");
    // Times and pan angles are the steps' own.
    for p in &a.points {
        let t = with.step_time(5, p.step as usize);
        assert!((p.time_s as f64 - (t - a.t_start).as_nanos() as f64 * 1e-9).abs() < 1e-6);
        assert_eq!(p.pan_rad, pan.angle_at(t));
    }
}

#[test]
fn each_step_is_cast_at_the_pan_angle_of_its_own_instant() {
    // A swing at 60°/s: over one scan the head turns ~1.1°, and each direct point ahead lies at the
    // azimuth its own step's pan gave it.
    let d = device(true, false);
    let world = wall_world(vec![]);
    let mut pan = PanTrajectory::new(
        PanLimits {
            max_rate_rad_s: 2.0,
            max_accel_rad_s2: 1e6,
        },
        PanControl::Swing {
            slow_rad_s: 60f32.to_radians(),
            fast_rad_s: 60f32.to_radians(),
            body_width_m: 1.0,
        },
        -0.4,
    );
    let target = PanTarget {
        bearing_rad: 0.0,
        distance_m: 0.2, // a wide range: atan(2.5) = 68°
    };
    pan.advance_to(
        SimTime::from_nanos(2_000_000_000),
        SimDuration::from_millis(25),
        |_| Some(target),
    );
    let s = scan(&d, &world, 10, &pan);
    let (first, last) = s.pan_span_rad;
    assert!((last - first).abs() > 0.9f32.to_radians(), "{first} {last}");
    for p in s
        .points
        .iter()
        .filter(|p| p.mirror == 0 && p.position.x > 1.0)
    {
        let azimuth = p.position.y.atan2(p.position.x);
        assert!((azimuth - p.pan_rad).abs() < 1e-4, "step {}", p.step);
    }
}

#[test]
fn keeping_work_between_scans_changes_nothing() {
    // A person standing and one walking across the scan plane, noise on: every scan of a caster that
    // keeps poses equals the scan of one that poses everyone anew, bit for bit.
    let body = |sex| Arc::new(ProceduralBody::build(&Phenotype::average(sex)).unwrap());
    let world = wall_world(vec![
        Person::new(
            bodyscan_sim::world::PersonId::nth(0),
            body(Sex::Female),
            Motion::Standing {
                position: Vec2::new(1.0, 0.1),
                yaw_rad: std::f32::consts::PI,
            },
            0.5,
            0.4,
        ),
        Person::new(
            bodyscan_sim::world::PersonId::nth(1),
            body(Sex::Male),
            Motion::Walking(
                bodyscan_sim::motion::PlanarPath::new(
                    vec![Vec2::new(0.8, -1.0), Vec2::new(0.8, 1.0)],
                    1.5,
                    true,
                )
                .unwrap(),
            ),
            0.5,
            0.4,
        ),
    ]);
    let d = device(true, true);
    let track = track();
    let pan = fixed_pan(0.0, &d, 2_000_000_000);
    let settings = PanScannerSettings {
        noise: true,
        mirrors: true,
        seed: 11,
        sensor_index: 0,
        max_pose_error_nanos: SimDuration::from_millis(2),
    };
    let mut kept = PanScanCaster::new(&d, &track, &world, settings.clone());
    let mut anew = PanScanCaster::new(&d, &track, &world, settings);
    anew.set_keep_work(false);
    let mut on_people = 0;
    for k in 0..30 {
        let (a, b) = (kept.scan(k, &pan), anew.scan(k, &pan));
        assert_eq!(a.points_per_person, b.points_per_person, "scan {k}");
        on_people += a.points.iter().filter(|p| p.instance != 0).count();
        for (p, q) in a.points.iter().zip(&b.points) {
            assert_eq!(
                p.position.to_array().map(f32::to_bits),
                q.position.to_array().map(f32::to_bits),
                "scan {k}, step {}",
                p.step
            );
            assert_eq!(
                (
                    p.instance,
                    p.part,
                    p.mirror,
                    p.range_m.to_bits(),
                    p.intensity.to_bits()
                ),
                (
                    q.instance,
                    q.part,
                    q.mirror,
                    q.range_m.to_bits(),
                    q.intensity.to_bits()
                )
            );
        }
    }
    assert!(on_people > 100, "{on_people} points on people");
}
