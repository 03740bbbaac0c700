//! Cameras rendered against small worlds whose answers are known in closed form.

use std::sync::Arc;

use glam::{Affine3A, DVec2, Vec2, Vec3};

use bodyscan_human::{Phenotype, ProceduralBody, Sex};
use bodyscan_sensors::camera::{StereoNoise, Visibility};
use bodyscan_sensors::{
    BuiltInProfile, CameraProfile, CameraRenderer, CameraSettings, Mount, PinholeCamera,
    PlatformMotion, SensorTrack,
};
use bodyscan_sim::geometry::TriangleMesh;
use bodyscan_sim::motion::PlanarPath;
use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{Motion, Person, StaticSceneBuilder, World};

fn camera(profile: &str, noise: bool) -> PinholeCamera {
    let profile = CameraProfile::built_in(profile).unwrap();
    let rate = profile.rates_hz[profile.rates_hz.len() - 1];
    PinholeCamera::new(
        profile,
        CameraSettings {
            noise,
            seed: 3,
            ..CameraSettings::new(rate)
        },
    )
    .unwrap()
}

/// A static mount at `position_m`, pitched down by `pitch_deg` (ROS rpy).
fn track(position_m: Vec3, pitch_deg: f32) -> SensorTrack {
    SensorTrack {
        platform: PlatformMotion::Static {
            world_from_platform: Affine3A::IDENTITY,
        },
        mount: Mount::from_position_rpy_deg(position_m, Vec3::new(0.0, pitch_deg, 0.0)),
    }
}

fn person(id: u32, motion: Motion) -> Person {
    Person::new(
        bodyscan_sim::world::PersonId::new(id).expect("ids start at 1"),
        Arc::new(ProceduralBody::build(&Phenotype::average(Sex::Male)).unwrap()),
        motion,
        0.5,
        0.4,
    )
}

/// A floor, boxes `(size, centre)` and `people`.
fn world(boxes: &[(Vec3, Vec3)], people: Vec<Person>) -> World {
    let mut statics = StaticSceneBuilder::default();
    statics.add(
        &TriangleMesh::floor_rectangle(200.0, 200.0),
        &Affine3A::IDENTITY,
        0.3,
    );
    for &(size, centre) in boxes {
        statics.add(
            &TriangleMesh::cuboid(size * 0.5),
            &Affine3A::from_translation(centre),
            0.6,
        );
    }
    World {
        statics: statics.build(),
        people,
    }
}

/// OpenCV's `projectPoints` written out: world point → pixel, for a camera at `world_from_optical`.
fn opencv_project(profile: &CameraProfile, world_from_optical: &Affine3A, p: Vec3) -> DVec2 {
    let c = world_from_optical.inverse().transform_point3(p).as_dvec3();
    let (x, y) = (c.x / c.z, c.y / c.z);
    let [k1, k2, p1, p2, k3] = profile.distortion;
    let r2 = x * x + y * y;
    let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    DVec2::new(
        profile.fx_px * xd + profile.cx_px,
        profile.fy_px * yd + profile.cy_px,
    )
}

#[test]
fn keypoints_are_the_calibrated_projection_of_the_joints() {
    // Seed 003: the calibrated camera 0.6 m up, tilted 30° down at a caregiver's feet 1.6 m ahead, and
    // level at the same person 2.5 m ahead (legs, hips and arms in view).
    let cam = camera("seed003_camera", false);
    for (pitch_deg, x, least) in [(30.0, 1.6, 2), (0.0, 2.5, 8)] {
        let t = track(Vec3::new(0.0, 0.0, 0.6), pitch_deg);
        let w = world(
            &[],
            vec![person(
                1,
                Motion::Standing {
                    position: Vec2::new(x, 0.2),
                    yaw_rad: 0.0,
                },
            )],
        );
        let mut r = CameraRenderer::new(&cam, &t, &w);
        let frame = r.render(0);
        let labels = r.annotate(&frame);
        let person = &labels[0];
        let mut checked = 0;
        for (k, world_point) in person.keypoints.iter().zip(&person.keypoints_world) {
            if k.visibility == Visibility::Outside {
                continue;
            }
            let expected = opencv_project(cam.profile(), &frame.world_from_optical, *world_point);
            assert!(
                (k.pixel - expected).length() < 0.5,
                "{:?} vs {expected}",
                k.pixel
            );
            checked += 1;
        }
        assert!(
            checked >= least,
            "pitch {pitch_deg}: {checked} keypoints in view"
        );
        // The ankles are in view and on the ground; the distance is the horizontal one.
        assert_ne!(person.keypoints[15].visibility, Visibility::Outside);
        for foot in &person.feet {
            assert!(foot.on_ground);
            assert!(
                (foot.ground_distance_m - foot.position_world.truncate().length()).abs() < 1e-5
            );
            assert!(foot.bbox.is_some(), "feet are seen");
        }
        // A visible keypoint's pixel shows the person (or a neighbour does: joints lie inside limbs).
        for k in person
            .keypoints
            .iter()
            .filter(|k| k.visibility == Visibility::Visible)
        {
            let (u, v) = (k.pixel.x.round() as usize, k.pixel.y.round() as usize);
            let near: Vec<u16> = (0..9)
                .map(|i| frame.instance[(v + i / 3 - 1) * frame.width as usize + u + i % 3 - 1])
                .collect();
            assert!(near.contains(&1), "keypoint at {} sees {near:?}", k.pixel);
        }
    }
}

#[test]
fn distortion_round_trips_over_the_image() {
    for name in CameraProfile::built_in_names() {
        let cam = camera(name, false);
        let k = cam.intrinsics();
        let mut rays = 0;
        for v in (0..k.height_px).step_by(37) {
            for u in (0..k.width_px).step_by(41) {
                let Some(d) = cam.pixel_ray(u, v) else {
                    continue;
                };
                rays += 1;
                let back = k.project(d * 3.0).unwrap();
                let err = (back - DVec2::new(u as f64, v as f64)).length();
                assert!(err < 1e-4, "{name} ({u}, {v}): {err} px");
            }
        }
        assert!(rays > 300, "{name}: {rays}");
    }
}

#[test]
fn a_plane_at_known_distance_gives_its_depth_in_every_pixel() {
    // A wall 2.5 m ahead filling the view of a level camera.
    let cam = camera("realsense_d415_color", false);
    let t = track(Vec3::new(0.0, 0.0, 10.0), 0.0);
    let w = world(
        &[(Vec3::new(0.2, 60.0, 60.0), Vec3::new(2.6, 0.0, 0.0))],
        vec![],
    );
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(0);
    assert_eq!(frame.depth_m.len(), 1280 * 720);
    for (i, d) in frame.depth_m.iter().enumerate() {
        assert!((d - 2.5).abs() < 2e-4, "pixel {i}: {d}");
    }
    assert!(frame.instance.iter().all(|&i| i == 0));
}

#[test]
fn a_keypoint_behind_an_occluder_is_occluded() {
    let cam = camera("realsense_d415_color", false);
    let t = track(Vec3::new(0.0, 0.0, 1.2), 0.0);
    let standing = |x| Motion::Standing {
        position: Vec2::new(x, 0.0),
        yaw_rad: std::f32::consts::PI,
    };
    // A 1 m high counter 1.5 m ahead hides the legs of a person at 3.5 m; nothing hides their head.
    let w = world(
        &[(Vec3::new(0.3, 3.0, 1.0), Vec3::new(1.5, 0.0, 0.5))],
        vec![person(1, standing(3.5))],
    );
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(0);
    let p = &r.annotate(&frame)[0];
    let v = |i: usize| p.keypoints[i].visibility;
    // COCO: 0 nose, 5/6 shoulders, 13/14 knees, 15/16 ankles.
    assert_eq!(v(0), Visibility::Visible);
    assert_eq!(v(5), Visibility::Visible);
    for i in [13, 14, 15, 16] {
        assert_eq!(v(i), Visibility::Occluded, "keypoint {i}");
    }
    // The person's box covers only what shows above the counter.
    let b = p.bbox.unwrap();
    let ankle_row = p.keypoints[15].pixel.y;
    assert!((b.v_max as f64) < ankle_row - 20.0, "{b:?} vs {ankle_row}");
    assert!(p.feet.iter().all(|f| f.bbox.is_none() && f.pixels == 0));
    // Without the counter the same keypoints are seen.
    let w = world(&[], vec![person(1, standing(3.5))]);
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(0);
    let p = &r.annotate(&frame)[0];
    for i in [13, 14, 15, 16] {
        assert_eq!(p.keypoints[i].visibility, Visibility::Visible, "{i}");
    }
    // A keypoint outside the frame: a camera turned away sees nobody.
    let away = track(Vec3::new(0.0, 0.0, 1.2), -80.0);
    let mut r = CameraRenderer::new(&cam, &away, &w);
    let frame = r.render(0);
    let p = &r.annotate(&frame)[0];
    assert!(p
        .keypoints
        .iter()
        .all(|k| k.visibility == Visibility::Outside));
    assert!(!p.in_view());
}

#[test]
fn on_ground_or_in_air_follows_the_foot_height() {
    let cam = camera("seed003_camera", false);
    let t = track(Vec3::new(0.0, 0.0, 0.6), 30.0);
    let path =
        PlanarPath::new(vec![Vec2::new(0.8, -0.2), Vec2::new(3.0, -0.2)], 1.0, false).unwrap();
    let w = world(&[], vec![person(1, Motion::Walking(path))]);
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let (mut on, mut off) = (0, 0);
    for k in 0..12 {
        let frame = r.render(k);
        for f in &r.annotate(&frame)[0].feet {
            assert_eq!(f.on_ground, f.lift_m <= 0.02, "{f:?}");
            if f.on_ground {
                on += 1;
            } else {
                off += 1;
                assert!(f.lift_m > 0.02);
            }
        }
    }
    assert!(on > 0 && off > 0, "on {on}, in the air {off}");
}

/// Depth residuals (measured − true) of a wall at `distance` seen by a noisy camera: their std, m, and the
/// share of valid pixels.
fn wall_depth_noise(profile: &str, distance: f32) -> (f64, f64) {
    let cam = camera(profile, true);
    // High above the floor, so the wall fills the view.
    let t = track(Vec3::new(0.0, 0.0, 10.0), 0.0);
    let w = world(
        &[(
            Vec3::new(0.2, 60.0, 60.0),
            Vec3::new(distance + 0.1, 0.0, 0.0),
        )],
        vec![],
    );
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(0);
    let valid: Vec<f64> = frame
        .depth_m
        .iter()
        .filter(|d| d.is_finite())
        .map(|&d| (d - distance) as f64)
        .collect();
    let n = valid.len() as f64;
    let mean = valid.iter().sum::<f64>() / n;
    let var = valid.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
    (var.sqrt(), n / frame.depth_m.len() as f64)
}

#[test]
fn stereo_noise_grows_with_the_square_of_depth() {
    let model = StereoNoise {
        focal_px: 674.4,
        baseline_m: 0.095,
        disparity_sigma_px: 0.08,
    };
    assert!((model.sigma_m(3.0) / model.sigma_m(1.5) - 4.0).abs() < 1e-5);
    let (near, valid_near) = wall_depth_noise("realsense_d455_depth", 1.5);
    let (far, valid_far) = wall_depth_noise("realsense_d455_depth", 3.0);
    assert!(valid_near > 0.999 && valid_far > 0.999);
    assert!(
        (near - model.sigma_m(1.5) as f64).abs() < 0.05 * near,
        "{near}"
    );
    assert!((far / near - 4.0).abs() < 0.2, "{far} / {near}");
    // Time of flight grows in proportion to range instead: σ = 4 mm + 1.1 mm/m.
    let (tof_near, _) = wall_depth_noise("realsense_l515_depth", 1.0);
    let (tof_far, _) = wall_depth_noise("realsense_l515_depth", 4.0);
    assert!((tof_near - 0.0051).abs() < 0.0003, "{tof_near}");
    assert!((tof_far - 0.0084).abs() < 0.0004, "{tof_far}");
}

#[test]
fn stereo_depth_is_invalid_where_the_second_imager_is_blocked() {
    // A post 1 m ahead of a wall at 3 m: the right imager, 0.095 m to the right, cannot see a strip of
    // wall beside the post's left edge that the left (reference) imager sees, as on a real D4xx.
    let cam = camera("realsense_d455_depth", false);
    let t = track(Vec3::new(0.0, 0.0, 1.5), 0.0);
    let w = world(
        &[
            (Vec3::new(0.2, 60.0, 60.0), Vec3::new(3.1, 0.0, 0.0)),
            (Vec3::new(0.1, 0.2, 10.0), Vec3::new(1.0, 0.0, 0.0)),
        ],
        vec![],
    );
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(0);
    let width = frame.width as usize;
    let row = &frame.depth_m[360 * width..361 * width];
    let invalid: Vec<usize> = (0..width).filter(|&u| !row[u].is_finite()).collect();
    // Shadow width on the wall: B · (3 − 1) / 1 = 0.19 m at 3 m, i.e. f · 0.19 / 3 ≈ 43 px.
    assert!(
        (35..=50).contains(&invalid.len()),
        "{} invalid: {:?}",
        invalid.len(),
        invalid
    );
    // All of them lie left of the post (at the image centre), next to each other.
    assert!(invalid.iter().all(|&u| u < 640), "{invalid:?}");
    assert_eq!(invalid[invalid.len() - 1] - invalid[0] + 1, invalid.len());
}

#[test]
fn frames_are_the_same_at_any_thread_count() {
    let cam = camera("seed003_camera", true);
    let t = track(Vec3::new(0.0, 0.0, 0.6), 30.0);
    let path =
        PlanarPath::new(vec![Vec2::new(0.8, -0.2), Vec2::new(3.0, -0.2)], 1.0, false).unwrap();
    let w = world(&[], vec![person(1, Motion::Walking(path))]);
    let render = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut r = CameraRenderer::new(&cam, &t, &w);
                let f = r.render(3);
                (
                    f.rgb,
                    f.depth_m.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
                    f.instance,
                )
            })
    };
    assert!(render(1) == render(3));
}

#[test]
fn kept_work_and_supersampling_change_no_label() {
    // A static camera keeps each pixel's static hit; the frames must equal those cast from scratch.
    let profile = CameraProfile::built_in("realsense_d415_color").unwrap();
    let t = track(Vec3::new(0.0, 0.0, 1.3), 5.0);
    let path =
        PlanarPath::new(vec![Vec2::new(2.5, -1.0), Vec2::new(2.5, 1.0)], 1.2, false).unwrap();
    let w = world(
        &[(Vec3::new(0.5, 0.5, 0.8), Vec3::new(3.5, 0.8, 0.4))],
        vec![person(1, Motion::Walking(path))],
    );
    let frames = |keep_work: bool, supersampling: u32| {
        let cam = PinholeCamera::new(
            profile.clone(),
            CameraSettings {
                keep_work,
                supersampling,
                seed: 3,
                ..CameraSettings::new(30.0)
            },
        )
        .unwrap();
        let mut r = CameraRenderer::new(&cam, &t, &w);
        (0..3).map(|k| r.render(k)).collect::<Vec<_>>()
    };
    let kept = frames(true, 1);
    let scratch = frames(false, 1);
    let smooth = frames(true, 2);
    for ((a, b), c) in kept.iter().zip(&scratch).zip(&smooth) {
        assert_eq!(a.rgb, b.rgb);
        assert_eq!(a.instance, b.instance);
        assert!(a
            .depth_m
            .iter()
            .zip(&b.depth_m)
            .all(|(x, y)| x.to_bits() == y.to_bits()));
        // Antialiasing changes colour only: depth and masks still come from the pixel centres.
        assert_eq!(a.instance, c.instance);
        assert_eq!(a.part, c.part);
        assert!(a.instance.contains(&1));
        assert_ne!(a.rgb, c.rgb);
    }
}

#[test]
fn rolling_shutter_rows_have_their_own_time() {
    // The D415 colour imager reads its rows out over 20 ms.
    let cam = camera("realsense_d415_color", false);
    let start = cam.frame_start(4);
    assert_eq!(start, SimTime::from_nanos(4 * 1_000_000_000 / 30));
    assert_eq!(cam.row_time(4, 0.0), start);
    assert_eq!(cam.row_time(4, 719.0), start + SimDuration::from_millis(20));
    assert_eq!(cam.row_time(4, 359.5), start + SimDuration::from_millis(10));
    // A person crossing the view fast is labelled at the time of the rows that show them, and the labels
    // still project where the person's pixels are.
    let t = track(Vec3::new(0.0, 0.0, 1.3), 0.0);
    let path =
        PlanarPath::new(vec![Vec2::new(3.0, 2.0), Vec2::new(3.0, -2.0)], 3.0, false).unwrap();
    let w = world(&[], vec![person(1, Motion::Walking(path))]);
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(15);
    let p = &r.annotate(&frame)[0];
    assert!(p.t_nanos > frame.t_nanos && p.t_nanos < frame.t_nanos + SimDuration::from_millis(20));
    let b = p.bbox.unwrap();
    let hip = p.keypoints[11].pixel;
    assert!(
        hip.x >= b.u_min as f64 && hip.x <= b.u_max as f64,
        "{hip} {b:?}"
    );
}

#[test]
fn normals_face_the_camera_in_the_optical_frame() {
    let cam = PinholeCamera::new(
        CameraProfile::built_in("realsense_d415_color").unwrap(),
        CameraSettings {
            normals: true,
            noise: false,
            ..CameraSettings::new(30.0)
        },
    )
    .unwrap();
    let t = track(Vec3::new(0.0, 0.0, 10.0), 0.0);
    let w = world(
        &[(Vec3::new(0.2, 60.0, 60.0), Vec3::new(2.6, 0.0, 0.0))],
        vec![],
    );
    let mut r = CameraRenderer::new(&cam, &t, &w);
    let frame = r.render(0);
    let normals = frame.normals.unwrap();
    assert_eq!(normals.len(), 3 * 1280 * 720);
    // The wall faces −x in the world: towards the camera, −z in the optical frame.
    for n in normals.chunks(3) {
        assert!(
            (Vec3::from_slice(n) - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-5,
            "{n:?}"
        );
    }
}
