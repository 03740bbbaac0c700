//! End-to-end tests of the `bodyscan` command: real scenario files in, real MCAP files out.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bodyscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bodyscan"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A short scenario: a room, three people (one walking), an HDL-32E, 0.3 s.
const SMALL: &str = r#"
duration_s = 0.3
seed = 5

[environment]
kind = "room"
size_m = [8.0, 6.0]

[[sensors]]
name = "front"
profile = "velodyne_hdl32e"
rate_hz = 10.0
noise = true
position_m = [0.0, 0.0, 1.35]

[[people]]
sex = "male"
position_m = [3.0, 0.0]
yaw_deg = 180.0

[[people]]
sex = "female"
position_m = [-2.0, 1.5]

[[people]]
sex = "male"
walk = { waypoints_m = [[1.0, -2.0], [1.0, 2.0]], speed_mps = 1.4 }

[[imus]]
name = "imu_pelvis"
person = 3
segment = "pelvis"
profile = "xsens_mtw"
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run(args: &[&str], threads: Option<usize>) -> Output {
    let mut c = bodyscan();
    c.args(args);
    if let Some(n) = threads {
        c.env("RAYON_NUM_THREADS", n.to_string());
    }
    c.output().unwrap()
}

/// `bodyscan run SCENARIO -o OUT --quiet EXTRA...`.
fn run_scenario(scenario: &Path, out: &Path, extra: &[&str], threads: Option<usize>) -> Output {
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    run(&args, threads)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
/// `bodyscan eval REC --estimator ESTIMATOR -o REPORT`, which must succeed; its `metrics.json`.
fn eval_report(rec: &Path, estimator: &str, report: &Path) -> serde_json::Value {
    let out = run(
        &[
            "eval",
            rec.to_str().unwrap(),
            "--estimator",
            estimator,
            "-o",
            report.to_str().unwrap(),
        ],
        None,
    );
    assert!(out.status.success(), "{estimator}: {}", stderr(&out));
    serde_json::from_str(&std::fs::read_to_string(report.join("metrics.json")).unwrap()).unwrap()
}

/// Messages per topic of an MCAP file, read with the `mcap` crate (summary and all chunks).
fn topic_counts(path: &Path) -> std::collections::BTreeMap<String, usize> {
    let bytes = std::fs::read(path).unwrap();
    let mut counts = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *counts.entry(m.unwrap().channel.topic.clone()).or_insert(0) += 1;
    }
    counts
}

#[test]
fn run_writes_every_channel_with_labels_that_match_the_points() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let out = dir.path().join("out.mcap");
    let o = run_scenario(&scenario, &out, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let counts = topic_counts(&out);
    assert_eq!(counts["/sensors/front/points"], 3);
    assert_eq!(counts["/labels/people"], 3);
    assert_eq!(counts["/tf"], 3);
    assert_eq!(counts["/scene"], 3);
    assert!(!dir.path().join("out.mcap.partial").exists());
    assert_eq!(
        counts["/sensors/imu_pelvis/imu"], 19,
        "60 Hz over 0..=0.3 s"
    );

    // Labels: every person every sweep, a known person at a known place.
    let bytes = std::fs::read(&out).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/labels/people" {
            continue;
        }
        assert_eq!(m.channel.message_encoding, "json");
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let people = v["people"].as_array().unwrap();
        assert_eq!(people.len(), 3);
        let first = &people[0];
        assert_eq!(first["id"], 1);
        assert_eq!(first["sex"], "male");
        assert!((first["ground_distance_m"].as_f64().unwrap() - 3.0).abs() < 1e-4);
        assert!(first["body_angle_rad"].as_f64().unwrap().abs() < 1e-4);
        assert!(first["num_points"].as_u64().unwrap() > 300);
        assert_eq!(first["joints"].as_object().unwrap().len(), 21);
        assert_eq!(first["keypoints_coco17"].as_array().unwrap().len(), 17);
        // Standing with arms relaxed: elbows nearly straight, both feet down, no speed.
        let elbow = first["joint_angles_deg"]["left_elbow"].as_f64().unwrap();
        assert!((150.0..=180.0).contains(&elbow), "left elbow {elbow}°");
        // The angle label is the angle of the exported joints (seed 000's definition).
        let j = |name: &str| -> [f64; 3] {
            let v = first["joints"][name].as_array().unwrap();
            [0, 1, 2].map(|k| v[k].as_f64().unwrap())
        };
        let (a, b, c) = (j("left_shoulder"), j("left_elbow"), j("left_wrist"));
        let ba = [0, 1, 2].map(|k| a[k] - b[k]);
        let bc = [0, 1, 2].map(|k| c[k] - b[k]);
        let dot: f64 = (0..3).map(|k| ba[k] * bc[k]).sum();
        let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let recomputed = (dot / (norm(ba) * norm(bc))).acos().to_degrees();
        assert!((recomputed - elbow).abs() < 0.01, "{recomputed} vs {elbow}");
        assert_eq!(first["foot_contact"]["left"], true);
        assert_eq!(first["foot_contact"]["right"], true);
        assert_eq!(first["speed_mps"], 0.0);
        // Facing the sensor (yaw 180°): torso and head too.
        let torso = first["torso_yaw_world_rad"].as_f64().unwrap();
        assert!(
            (torso.abs() - std::f64::consts::PI).abs() < 1e-3,
            "torso yaw {torso}"
        );
        assert_eq!(people[2]["posture"], "walking");
    }

    let o = run(&["inspect", out.to_str().unwrap()], None);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "foxglove.PointCloud",
        "foxglove.FrameTransforms",
        "foxglove.SceneUpdate",
        "bodyscan.PeopleLabels",
    ] {
        assert!(
            text.contains(needle),
            "inspect output lacks {needle}:\n{text}"
        );
    }
}

#[test]
fn same_scenario_and_seed_give_identical_bytes_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let mut files = Vec::new();
    for threads in [1, 3] {
        let out = dir.path().join(format!("t{threads}.mcap"));
        let o = run_scenario(&scenario, &out, &[], Some(threads));
        assert!(o.status.success(), "{}", stderr(&o));
        files.push(std::fs::read(&out).unwrap());
    }
    assert!(
        files[0] == files[1],
        "MCAP bytes differ between 1 and 3 threads"
    );
    // A different seed changes the noise, so the file.
    let out = dir.path().join("seed.mcap");
    let o = run_scenario(&scenario, &out, &["--seed", "6"], None);
    assert!(o.status.success());
    assert!(std::fs::read(&out).unwrap() != files[0]);
    // MakeHuman people, a sampled population and looks are deterministic too.
    let room = repo().join("scenes/makehuman_room.toml");
    let runs: Vec<Vec<u8>> = [1, 3]
        .iter()
        .map(|&threads| {
            let out = dir.path().join(format!("mh{threads}.mcap"));
            let o = run_scenario(&room, &out, &["--set", "duration_s=0.2"], Some(threads));
            assert!(o.status.success(), "{}", stderr(&o));
            std::fs::read(&out).unwrap()
        })
        .collect();
    assert!(
        runs[0] == runs[1],
        "MakeHuman scene differs between 1 and 3 threads"
    );
}

/// Runs a bad scenario and checks the error names `needles` and that no output was left.
fn rejects(text: &str, extra: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "bad.toml", text);
    let out = dir.path().join("bad.mcap");
    let o = run_scenario(&scenario, &out, extra, None);
    let err = stderr(&o);
    assert!(!o.status.success(), "accepted: {text}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "error lacks `{n}`:\n{err}");
    }
    assert!(!out.exists() && !dir.path().join("bad.mcap.partial").exists());
}

#[test]
fn bad_scenarios_are_rejected_with_file_line_column_and_key() {
    // Unknown key (line 12 of SMALL with `rate_hz` misspelt).
    rejects(
        &SMALL.replace("rate_hz = 10.0", "rate_hzz = 10.0"),
        &[],
        &["bad.toml:12:1", "sensors[0].rate_hzz", "unknown field"],
    );
    // Wrong type.
    rejects(
        &SMALL.replace("duration_s = 0.3", "duration_s = \"long\""),
        &[],
        &["bad.toml:2:", "duration_s", "invalid type"],
    );
    // Out of range, two at once: both reported.
    rejects(
        &SMALL
            .replace(
                "position_m = [3.0, 0.0]",
                "position_m = [3.0, 0.0]\nstature_m = 3.1",
            )
            .replace("rate_hz = 10.0", "rate_hz = 12.0"),
        &[],
        &[
            "people[0].stature_m",
            "3.1",
            "0.9 to 2.3",
            "sensors[0].rate_hz",
            "12",
            "2 problems",
        ],
    );
    // Missing prop file.
    rejects(
        &SMALL.replace(
            "size_m = [8.0, 6.0]",
            "size_m = [8.0, 6.0]\nprops = [{ file = \"no_such_chair.glb\" }]",
        ),
        &[],
        &[
            "environment.props[0].file",
            "no_such_chair.glb",
            "does not exist",
        ],
    );
    // Unknown sensor profile.
    rejects(
        &SMALL.replace("velodyne_hdl32e", "velodyne_hdl64"),
        &[],
        &["sensors[0].profile", "velodyne_hdl64", "velodyne_vlp16"],
    );
    // A person who neither stands nor walks.
    rejects(
        &SMALL.replace("position_m = [-2.0, 1.5]", ""),
        &[],
        &["people[1]", "position_m"],
    );
    // Postures out of order, and a walker with postures.
    rejects(
        &SMALL.replace(
            "position_m = [-2.0, 1.5]",
            "position_m = [-2.0, 1.5]\npostures = [{ posture = \"squatting\", at_s = 2.0 }, { posture = \"lying\", at_s = 1.0 }]",
        ),
        &[],
        &["people[1].postures[1].at_s", "increasing"],
    );
    rejects(
        &SMALL.replace(
            "speed_mps = 1.4 }",
            "speed_mps = 1.4 }\npostures = [{ posture = \"sitting_dog\", at_s = 0.0 }]",
        ),
        &[],
        &[
            "people[2].postures[0].posture",
            "unknown variant",
            "sitting_chair",
        ],
    );
    // IMUs on a joint that does not exist and on a person who does not.
    rejects(
        &format!("{SMALL}\n[[imus]]\nname = \"imu1\"\nperson = 9\nsegment = \"left_wing\"\nprofile = \"xsens_mtw\"\n"),
        &[],
        &["imus[1].person", "no person has id 9", "imus[1].segment", "left_wing", "left_knee"],
    );
    // An IMU set whose names collide with an IMU and a sensor name.
    rejects(
        &format!("{SMALL}\n[[imu_sets]]\nperson = 3\nprofile = \"xsens_mtw\"\nsegments = [\"pelvis\", \"pelvis\"]\n"),
        &[],
        &[
            "imu_sets[0].segments[1]",
            "`imu_3_pelvis`",
            "is already the frame of IMU `imu_3_pelvis` (`imu_sets[0].segments[0]`)",
        ],
    );
    // Not TOML at all.
    rejects("duration_s = = 2", &[], &["bad.toml:1:", "not valid TOML"]);
    // Overrides are checked like the file and named as such.
    rejects(
        SMALL,
        &["--set", "sensors[0].noise=maybe"],
        &["--set sensors[0].noise=maybe", "invalid type"],
    );
    rejects(
        SMALL,
        &["--set", "people[7].stature_m=1.7"],
        &["people", "[7] does not exist"],
    );
}

#[test]
fn paths_without_length_are_located_errors_not_panics() {
    // A repeated waypoint: the leg between them has no direction.
    rejects(
        &SMALL.replace(
            "[[1.0, -2.0], [1.0, 2.0]]",
            "[[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]",
        ),
        &[],
        &[
            "bad.toml:27:37",
            "people[2].walk.waypoints_m[1]",
            "repeats waypoint [0]",
            "remove the repeated waypoint",
        ],
    );
    // All waypoints at one place.
    rejects(
        &SMALL.replace(
            "[[1.0, -2.0], [1.0, 2.0]]",
            "[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]",
        ),
        &[],
        &["people[2].walk.waypoints_m", "all at one place"],
    );
    // A closed path whose last waypoint is its first.
    rejects(
        &SMALL.replace(
            "[[1.0, -2.0], [1.0, 2.0]], speed_mps = 1.4",
            "[[1.0, -2.0], [1.0, 2.0], [1.0, -2.0]], speed_mps = 1.4, closed = true",
        ),
        &[],
        &["people[2].walk.waypoints_m[2]", "set closed = false"],
    );
    // The same for a platform path, together with the person's: both listed.
    rejects(
        &format!(
            "{}\n[platform]\npath = {{ waypoints_m = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.0]], speed_mps = 0.5 }}\n",
            SMALL.replace("[[1.0, -2.0], [1.0, 2.0]]", "[[1.0, 1.0], [1.0, 1.0]]")
        ),
        &[],
        &[
            "2 problems",
            "platform.path.waypoints_m[2]",
            "repeats waypoint [1]",
            "people[2].walk.waypoints_m",
        ],
    );
}

#[test]
fn non_finite_or_huge_headings_are_located_errors() {
    // A NaN box heading used to panic inside the BVH builder; NaN / inf / 1e12 headings of people and the
    // platform used to pass and fail only while writing, with no key.
    let scene = "duration_s = 0.2\n\
        [[sensors]]\nname = \"v\"\nprofile = \"velodyne_vlp16\"\nposition_m = [0, 0, 1]\n\
        [[environment.boxes]]\nsize_m = [0.5, 0.5, 0.5]\nposition_m = [1, 1]\nyaw_deg = nan\n\
        [[people]]\nsex = \"female\"\nposition_m = [2, 0]\nyaw_deg = 1e12\n\
        [[people]]\nsex = \"male\"\nposition_m = [3, 0]\nyaw_deg = -inf\n\
        [platform]\nyaw_deg = inf\n";
    rejects(
        scene,
        &[],
        &[
            "4 problems",
            "bad.toml:9:1: `environment.boxes[0].yaw_deg`: NaN is out of range: use -720 to 720°",
            "`people[0].yaw_deg`: 1000000000000 is out of range",
            "`people[1].yaw_deg`: -inf is out of range",
            "`platform.yaw_deg`: inf is out of range",
        ],
    );
}

#[test]
fn errors_name_the_override_that_stands_the_bad_byte_and_each_cause_once() {
    // Of two --set for one key, the last is the value that stands and the one to blame.
    let quickstart = repo().join("scenes/quickstart.toml");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q.mcap");
    let o = run_scenario(
        &quickstart,
        &out,
        &["--set", "duration_s=1", "--set", "duration_s=nan"],
        None,
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--set duration_s=nan: `duration_s`"),
        "{}",
        stderr(&o)
    );
    assert!(
        !stderr(&o).contains("--set duration_s=1:"),
        "{}",
        stderr(&o)
    );
    // A scenario that is not UTF-8: the line and column of the first bad byte, and no hint about paths.
    let bad = dir.path().join("latin1.toml");
    std::fs::write(&bad, b"duration_s = 1.0\n# caf\xe9\n").unwrap();
    let o = run_scenario(&bad, &out, &[], None);
    let err = stderr(&o);
    assert!(
        err.contains("latin1.toml:2:6: byte 0xe9 is not UTF-8 text"),
        "{err}"
    );
    assert!(!err.contains("scenarios live in"), "{err}");
    // A bad rate of an IMU set is one problem, not one per IMU of the set.
    let lab = repo().join("scenes/seed004_lab_os0_imu.toml");
    let o = run_scenario(&lab, &out, &["--set", "imu_sets[0].rate_hz=-5"], None);
    assert!(stderr(&o).contains("has 1 problem:"), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`imu_sets[0].rate_hz`: -5 is out of range"),
        "{}",
        stderr(&o)
    );
    // An OS error is printed once, not once per layer that quotes it.
    let o = run(
        &["inspect", dir.path().join("none.mcap").to_str().unwrap()],
        None,
    );
    let err = stderr(&o);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

#[test]
fn body_commands_refuse_impossible_counts_and_export_a_gltf_body_from_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("sample");
    for n in ["0", "4294967296"] {
        let o = run(
            &[
                "body",
                "sample",
                "--sex",
                "male",
                "--source",
                "procedural",
                "-n",
                n,
                "--out-dir",
            ]
            .into_iter()
            .chain([out_dir.to_str().unwrap()])
            .collect::<Vec<_>>(),
            None,
        );
        assert!(!o.status.success());
        assert!(
            stderr(&o).contains(&format!("-n {n}: draw 1 to 100000 bodies")),
            "{}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("NaN"), "{}", stderr(&o));
        assert!(!out_dir.exists());
    }
    // `--source gltf` needs its file; with it, a T-pose export reads back as a body and re-exports posed.
    let t_pose = dir.path().join("t.glb");
    let posed = dir.path().join("posed.glb");
    let o = run(
        &[
            "body",
            "export",
            "--source",
            "gltf",
            "-o",
            posed.to_str().unwrap(),
        ],
        None,
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("add --body-file"), "{}", stderr(&o));
    let o = run(
        &[
            "body",
            "export",
            "--source",
            "procedural",
            "--pose",
            "t_pose",
            "--bake",
            "-o",
        ]
        .into_iter()
        .chain([t_pose.to_str().unwrap()])
        .collect::<Vec<_>>(),
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(
        &[
            "body",
            "export",
            "--source",
            "gltf",
            "--body-file",
            t_pose.to_str().unwrap(),
        ]
        .into_iter()
        .chain(["--pose", "sitting_chair", "-o", posed.to_str().unwrap()])
        .collect::<Vec<_>>(),
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (doc, ..) = gltf::import(&posed).unwrap();
    assert_eq!(doc.skins().count(), 1);
}

#[test]
fn a_profile_whose_field_of_view_holds_no_column_is_a_located_error() {
    // It used to pass the scenario check and panic while casting the first sweep.
    let dir = tempfile::tempdir().unwrap();
    let utm = std::fs::read_to_string(repo().join("assets/sensors/hokuyo_utm30lx.toml")).unwrap();
    let narrow = utm.replace(
        "field_of_view_deg = [-135.0, 135.0]",
        "field_of_view_deg = [10.05, 10.2]",
    );
    assert_ne!(narrow, utm);
    write(dir.path(), "narrow.toml", &narrow);
    let scene = "duration_s = 0.1\n[[sensors]]\nname = \"n\"\nprofile = \"narrow.toml\"\n\
                 rate_hz = 40.0\nposition_m = [0, 0, 1]\n";
    let scenario = write(dir.path(), "scene.toml", scene);
    let out = dir.path().join("o.mcap");
    let o = run_scenario(&scenario, &out, &[], None);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("scene.toml:4:1: `sensors[0].profile`"),
        "{err}"
    );
    assert!(err.contains("holds no column"), "{err}");
    assert!(!out.exists());
}

#[test]
fn derived_frame_names_that_clash_are_one_problem_naming_both_keys() {
    // A camera named like another camera's optical frame.
    let camera = |name: &str| {
        format!("\n[[cameras]]\nname = \"{name}\"\nprofile = \"realsense_d415_color\"\nposition_m = [0.0, 0.0, 1.0]\n")
    };
    rejects(
        &format!("{SMALL}{}{}", camera("x"), camera("x_optical")),
        &[],
        &[
            "1 problem:",
            "cameras[1].name",
            "frame `x_optical`",
            "the optical frame of camera `x` (`cameras[0].name`)",
            "rename one of them",
        ],
    );
    // A sensor named like a pan scanner's scanner frame (the pan scanner comes later in the file).
    rejects(
        &format!(
            "{}\n[[pan_scanners]]\nname = \"a\"\nposition_m = [0.0, 0.0, 1.0]\npan = {{ control = \"fixed\" }}\n",
            SMALL.replace("name = \"front\"", "name = \"a_scanner\"")
        ),
        &[],
        &[
            "pan_scanners[0].name",
            "frame `a_scanner`, the scanner frame of pan scanner `a`",
            "(`sensors[0].name`)",
        ],
    );
    // The built-in frames are taken.
    rejects(
        &SMALL.replace("name = \"front\"", "name = \"platform\""),
        &[],
        &["sensors[0].name", "the platform frame"],
    );
}

#[test]
fn a_missing_scenario_file_is_a_clear_error() {
    let o = run(
        &["run", "scenes/does_not_exist.toml", "-o", "/tmp/never.mcap"],
        None,
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("does_not_exist.toml: cannot read the scenario file"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn set_overrides_a_value() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let out = dir.path().join("o.mcap");
    let o = run_scenario(
        &scenario,
        &out,
        &["--set", "sensors[0].rate_hz=20", "--set", "duration_s=0.2"],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(topic_counts(&out)["/sensors/front/points"], 4);
}

#[test]
fn dump_world_writes_the_posed_world_as_gltf() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let glb = dir.path().join("world.glb");
    let out = dir.path().join("o.mcap");
    let o = run_scenario(
        &scenario,
        &out,
        &["--dump-world", "0.1", glb.to_str().unwrap()],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (doc, buffers, _) = gltf::import(&glb).unwrap();
    let mesh = doc.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let ys: Vec<f32> = reader.read_positions().unwrap().map(|p| p[1]).collect();
    // glTF is +Y up: the floor is at y = 0 and people stand up to ~1.9 m.
    let top = ys.iter().cloned().fold(f32::MIN, f32::max);
    assert!((1.5..3.5).contains(&top), "top {top}");
}

/// Sends `signal` (`INT`, `TERM`, `KILL`…) to a child with `kill`.
#[cfg(unix)]
fn send_signal(child: &std::process::Child, signal: &str) {
    let sent = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
}

/// `bodyscan run SCENARIO -o OUT --quiet EXTRA...` in the background, stdout captured.
#[cfg(unix)]
fn spawn_run(scenario: &Path, out: &Path, extra: &[&str]) -> std::process::Child {
    bodyscan()
        .args([
            "run",
            scenario.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

#[cfg(unix)]
#[test]
fn sigint_and_sigterm_leave_a_finished_readable_file() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(
        dir.path(),
        "long.toml",
        &SMALL.replace("duration_s = 0.3", "duration_s = 60.0"),
    );
    for (signal, status, name) in [("INT", 130, "SIGINT"), ("TERM", 143, "SIGTERM")] {
        let out = dir.path().join(format!("long_{signal}.mcap"));
        let child = spawn_run(&scenario, &out, &[]);
        std::thread::sleep(std::time::Duration::from_millis(2500));
        send_signal(&child, signal);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(status), "{}", stderr(&o));
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains(&format!("stopped by {name}")), "{stdout}");
        let counts = topic_counts(&out);
        let sweeps = counts["/sensors/front/points"];
        assert!((1..600).contains(&sweeps), "{sweeps} sweeps");
        assert_eq!(counts["/labels/people"], sweeps);
        // The summary is there: the file was finished, not cut.
        let bytes = std::fs::read(&out).unwrap();
        assert!(mcap::Summary::read(&bytes).unwrap().is_some());
        assert!(!dir
            .path()
            .join(format!("long_{signal}.mcap.partial"))
            .exists());
        let inspected = bodyscan()
            .args(["inspect", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(inspected.status.success(), "{}", stderr(&inspected));
    }
}

#[cfg(unix)]
#[test]
fn a_signal_during_set_up_stops_at_once_and_leaves_nothing() {
    // 40 MakeHuman bodies take seconds to build: the signals come while they are built.
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenes/makehuman_room.toml");
    let extra = ["--set", "duration_s=10", "--set", "crowd.count=40"];
    for (signal, status, name) in [("INT", 130, "SIGINT"), ("TERM", 143, "SIGTERM")] {
        let out = dir.path().join("w.mcap");
        let child = spawn_run(&scenario, &out, &extra);
        std::thread::sleep(std::time::Duration::from_millis(400));
        let sent = std::time::Instant::now();
        send_signal(&child, signal);
        let o = child.wait_with_output().unwrap();
        assert!(
            sent.elapsed().as_secs_f64() < 1.0,
            "took {:?}",
            sent.elapsed()
        );
        assert_eq!(o.status.code(), Some(status), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(name) && err.contains("set-up") && err.contains("nothing was written"),
            "{err}"
        );
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert!(left.is_empty(), "{left:?}");
    }
}

#[cfg(unix)]
#[test]
fn character_devices_and_fifos_are_written_through_and_links_followed() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);

    // /dev/null stays a character device; no /dev/null.partial.
    let o = run_scenario(&scenario, Path::new("/dev/null"), &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let meta = std::fs::symlink_metadata("/dev/null").unwrap();
    assert!(meta.file_type().is_char_device());
    assert!(!Path::new("/dev/null.partial").exists());

    // So does a pipe on stdout: the MCAP alone, the run's summary on stderr.
    let o = run_scenario(&scenario, Path::new("/dev/stdout"), &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(mcap::Summary::read(&o.stdout).unwrap().is_some());
    assert!(stderr(&o).contains("3 sweeps"), "{}", stderr(&o));

    // A FIFO gets the whole, finished MCAP, read by another thread as it is written.
    let fifo = dir.path().join("pipe.mcap");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let o = run_scenario(&scenario, &fifo, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = reader.join().unwrap();
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    let sweeps = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/sensors/front/points")
        .count();
    assert_eq!(sweeps, 3);
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    assert!(!dir.path().join("pipe.mcap.partial").exists());

    // A symbolic link stays a link; its target (in another folder) is written.
    let real = dir.path().join("real");
    std::fs::create_dir(&real).unwrap();
    let link = dir.path().join("link.mcap");
    std::os::unix::fs::symlink("real/target.mcap", &link).unwrap();
    let o = run_scenario(&scenario, &link, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(
        topic_counts(&real.join("target.mcap"))["/sensors/front/points"],
        3
    );
    assert!(!real.join("target.mcap.partial").exists());
}

#[test]
fn unwritable_output_paths_are_refused_with_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let folder = dir.path().join("folder");
    std::fs::create_dir(&folder).unwrap();
    let missing = dir.path().join("no_such_folder/out.mcap");
    let glb = dir.path().join("out.mcap");
    for (out, extra, needles) in [
        (&folder, vec![], vec!["is a folder", "run.mcap"]),
        (&missing, vec![], vec!["does not exist", "mkdir -p"]),
        (
            &glb,
            vec!["--dump-world", "0.1", glb.to_str().unwrap()],
            vec!["--dump-world", "same file as -o"],
        ),
    ] {
        let o = run_scenario(&scenario, out, &extra, None);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(out.to_str().unwrap()), "{err}");
        for n in needles {
            assert!(err.contains(n), "{n}: {err}");
        }
    }
    // The same dump path through a link to the output is the same file too.
    #[cfg(unix)]
    {
        let link = dir.path().join("alias.glb");
        std::os::unix::fs::symlink("out.mcap", &link).unwrap();
        let o = run_scenario(
            &scenario,
            &glb,
            &["--dump-world", "0.1", link.to_str().unwrap()],
            None,
        );
        assert!(stderr(&o).contains("same file as -o"), "{}", stderr(&o));
    }
    let mut left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["alias.glb", "folder", "small.toml"]);
    assert_eq!(std::fs::read_dir(&folder).unwrap().count(), 0);
}

/// `bodyscan recover IN -o OUT`, checked to succeed; `bodyscan inspect OUT` must read the result.
fn recover(input: &Path, out: &Path) -> String {
    let o = run(
        &[
            "recover",
            input.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let inspected = run(&["inspect", out.to_str().unwrap()], None);
    assert!(inspected.status.success(), "{}", stderr(&inspected));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_truncated_recording_is_recovered_into_a_finished_file() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let whole = dir.path().join("whole.mcap");
    let o = run_scenario(&scenario, &whole, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let original = topic_counts(&whole);
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.mcap.partial");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    // The cut file is what a killed run leaves: no reader takes it as it is.
    assert!(!run(&["inspect", cut.to_str().unwrap()], None)
        .status
        .success());
    let out = dir.path().join("recovered.mcap");
    let said = recover(&cut, &out);
    assert!(said.contains("dropped: the last"), "{said}");
    let recovered = topic_counts(&out);
    let sweeps = recovered["/sensors/front/points"];
    assert!(
        sweeps > 0 && sweeps < original["/sensors/front/points"],
        "{sweeps}"
    );
    for (topic, n) in &recovered {
        assert!(*n <= original[topic], "{topic}: {n}");
        assert!(said.contains(topic.as_str()), "{said}");
    }
    let summary = mcap::Summary::read(&std::fs::read(&out).unwrap()).unwrap();
    assert!(summary.is_some_and(|s| !s.chunk_indexes.is_empty()));
    // Never onto the file being recovered.
    let o = run(
        &[
            "recover",
            cut.to_str().unwrap(),
            "-o",
            cut.to_str().unwrap(),
        ],
        None,
    );
    assert!(!o.status.success() && stderr(&o).contains("being recovered"));
}

#[cfg(unix)]
#[test]
fn a_killed_run_leaves_a_partial_file_that_recover_reads_and_run_names() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(
        dir.path(),
        "long.toml",
        &SMALL.replace("duration_s = 0.3", "duration_s = 60.0"),
    );
    let out = dir.path().join("long.mcap");
    let partial = dir.path().join("long.mcap.partial");
    let child = spawn_run(&scenario, &out, &[]);
    std::thread::sleep(std::time::Duration::from_millis(2500));
    send_signal(&child, "KILL");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), None);
    assert!(partial.exists() && !out.exists());
    // A new run to the same file does not overwrite what the killed one left, and says how to recover it.
    let o = run_scenario(&scenario, &out, &[], None);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("bodyscan recover") && err.contains(partial.to_str().unwrap()),
        "{err}"
    );
    let recovered = dir.path().join("recovered.mcap");
    recover(&partial, &recovered);
    let counts = topic_counts(&recovered);
    assert!(counts["/sensors/front/points"] > 0, "{counts:?}");
}

#[test]
fn profiles_lists_the_built_in_sensors() {
    let o = run(&["profiles"], None);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for name in [
        "velodyne_hdl32e",
        "velodyne_vlp16",
        "ouster_os0_32",
        "robosense_rs16",
    ] {
        assert!(text.contains(name), "{text}");
    }
    assert!(text.contains("2170"), "HDL-32E columns at 10 Hz:\n{text}");
}

#[test]
fn shipped_scenarios_load() {
    for scene in [
        "scenes/quickstart.toml",
        "scenes/bench_hall.toml",
        "scenes/seed000_rehab.toml",
        "scenes/seed004_lab_os0_imu.toml",
        "scenes/seed000_rehab_4m.toml",
        "scenes/postures_room.toml",
        "scenes/seed002_static_postures.toml",
        "scenes/seed002_room.toml",
        "scenes/seed003_wheelchair.toml",
        "scenes/seed000_rehab_camera.toml",
        "scenes/bench_camera.toml",
        "scenes/makehuman_room.toml",
    ] {
        let out =
            std::env::temp_dir().join(format!("bodyscan-shipped-{}.mcap", std::process::id()));
        let path = repo().join(scene);
        let o = run_scenario(&path, &out, &["--set", "duration_s=0.1"], None);
        assert!(o.status.success(), "{scene}: {}", stderr(&o));
        std::fs::remove_file(&out).ok();
    }
}

#[test]
fn makehuman_people_run_with_their_measured_statures_and_full_labels() {
    let dir = tempfile::tempdir().unwrap();
    let text = SMALL.replace(
        "sex = \"male\"\nposition_m = [3.0, 0.0]",
        "sex = \"male\"\nsource = \"makehuman\"\nstature_m = 1.83\nmass_kg = 88.0\nposition_m = [3.0, 0.0]",
    );
    assert_ne!(text, SMALL);
    let scenario = write(dir.path(), "mh.toml", &text);
    let out = dir.path().join("mh.mcap");
    let o = run_scenario(&scenario, &out, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&out).unwrap();
    let mut sweeps = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/labels/people" {
            continue;
        }
        sweeps += 1;
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let first = &v["people"][0];
        let stature = first["stature_m"].as_f64().unwrap();
        assert!((stature - 1.83).abs() < 0.01, "stature {stature}");
        let mass = first["mass_kg"].as_f64().unwrap();
        assert!((mass - 88.0).abs() < 1.5, "mass {mass}");
        assert!(first["num_points"].as_u64().unwrap() > 300);
        assert_eq!(first["joints"].as_object().unwrap().len(), 21);
        let elbow = first["joint_angles_deg"]["left_elbow"].as_f64().unwrap();
        assert!((150.0..=180.0).contains(&elbow), "left elbow {elbow}°");
        assert_eq!(first["foot_contact"]["left"], true);
    }
    assert_eq!(sweeps, 3);
    // A misspelt source names the key and the choices.
    let bad = write(
        dir.path(),
        "bad.toml",
        &text.replace("\"makehuman\"", "\"makehumen\""),
    );
    let o = run_scenario(&bad, &dir.path().join("bad.mcap"), &[], None);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains("source") && err.contains("makehuman"), "{err}");
    // So do an unknown population, a bad looks key and an out-of-range looks reflectance.
    let crowd = format!(
        "{SMALL}\n[crowd]\ncount = 2\narea_min_m = [-3.0, -2.0]\narea_max_m = [3.0, 2.0]\npopulation = \"martians\"\n"
    );
    rejects(&crowd, &[], &["crowd.population", "ansur2"]);
    let looks = text.replace(
        "source = \"makehuman\"",
        "source = \"makehuman\"\nlooks = { hat = true }",
    );
    rejects(&looks, &[], &["people[0].looks", "hat"]);
    let looks = text.replace(
        "source = \"makehuman\"",
        "source = \"makehuman\"\nlooks = { hair = \"long\", hair_reflectance = 1.5 }",
    );
    rejects(&looks, &[], &["people[0].looks.hair_reflectance"]);
}

/// `(posture, direct points, all points)` from the per-posture lines a run prints for its pan scanners.
fn pan_counts(stdout: &str) -> Vec<(String, u64, u64)> {
    stdout
        .lines()
        .filter(|l| l.contains("with/without mirrors"))
        .map(|l| {
            let parts: Vec<&str> = l.split(": ").collect();
            let number_before = |tail: &str| -> u64 {
                let head = &l[..l.find(tail).unwrap()];
                head.rsplit(|c: char| !c.is_ascii_digit())
                    .find(|w| !w.is_empty())
                    .unwrap()
                    .parse()
                    .unwrap()
            };
            (
                parts[1].to_string(),
                number_before(" direct"),
                number_before(" points on people"),
            )
        })
        .collect()
}

// Cameras.

/// Every message of `topic`, as (log time, bytes).
fn messages(path: &Path, topic: &str) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect()
}

#[test]
fn a_pan_scanner_writes_its_channels_deterministically_and_mirrors_off_keep_the_direct_points() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo().join("scenes/seed002_static_postures.toml");
    let short = ["--set", "duration_s=1.5"];
    let mut files = Vec::new();
    let mut with_mirrors = String::new();
    for threads in [1, 2] {
        let out = dir.path().join(format!("t{threads}.mcap"));
        let o = run_scenario(&scene, &out, &short, Some(threads));
        assert!(o.status.success(), "{}", stderr(&o));
        with_mirrors = String::from_utf8_lossy(&o.stdout).into_owned();
        files.push(std::fs::read(&out).unwrap());
    }
    assert!(
        files[0] == files[1],
        "pan scanner output differs between 1 and 2 threads"
    );
    let counts = topic_counts(&dir.path().join("t1.mcap"));
    // 40 scans a second for 1.5 s; the head swings across the person at least once in that time.
    for topic in ["points", "scan", "scan_labels"] {
        assert_eq!(counts[&format!("/sensors/pan_utm/{topic}")], 60, "{topic}");
    }
    assert!(counts["/sensors/pan_utm/swing"] >= 1);

    let out = dir.path().join("off.mcap");
    let mut args = short.to_vec();
    args.extend(["--set", "pan_scanners.0.mirrors=false"]);
    let o = run_scenario(&scene, &out, &args, None);
    assert!(o.status.success(), "{}", stderr(&o));
    let without = String::from_utf8_lossy(&o.stdout).into_owned();
    let (on, off) = (pan_counts(&with_mirrors), pan_counts(&without));
    assert_eq!(on.len(), 1, "{with_mirrors}");
    // Without mirrors the direct points are the same ones, and they are all there is.
    assert_eq!(on[0].1, off[0].1, "{with_mirrors}\n{without}");
    assert_eq!(off[0].1, off[0].2);
    assert!(on[0].2 as f64 > 1.5 * on[0].1 as f64, "{with_mirrors}");
}

#[test]
fn bad_pan_scanners_are_rejected_with_the_key_and_the_fix() {
    let base = std::fs::read_to_string(repo().join("scenes/seed002_room.toml")).unwrap();
    rejects(
        &base.replace("person = 1,", "person = 4,"),
        &[],
        &["pan_scanners[0].pan.person", "no person has id 4"],
    );
    rejects(
        &base.replace("device = \"seed002_pan_mirrors\"", "device = \"seed003\""),
        &[],
        &["pan_scanners[0].device", "seed002_pan_mirrors"],
    );
    rejects(
        &base.replace("slow_deg_s = 15.0", "slow_deg_s = 400.0"),
        &[],
        &["pan_scanners[0].pan.slow_deg_s", "drive"],
    );
    rejects(
        &base.replace("name = \"utm_track\"", "name = \"pan_utm\""),
        &[],
        &[
            "pan_scanners[0].name",
            "frame `pan_utm`",
            "(`sensors[0].name`)",
        ],
    );
    rejects(
        &base.replace("tracker_sensor = \"utm_track\", ", ""),
        &[],
        &["pan_scanners[0].pan.tracker_sensor", "needs tracker_sensor"],
    );
    rejects(
        &base.replace(
            "profile = \"hokuyo_utm30lx\"\nrate_hz = 40.0",
            "profile = \"velodyne_vlp16\"\nrate_hz = 10.0",
        ),
        &[],
        &["pan_scanners[0].pan.tracker_sensor", "not a planar"],
    );
    // The tracking LiDAR is part of the device it steers: one LiDAR cannot feed two trackers.
    let second = "\n[[pan_scanners]]\nname = \"pan_b\"\nposition_m = [0.5, 0.0, 1.1]\n\
        pan = { control = \"swing\", target = \"tracker\", tracker_sensor = \"utm_track\", person = 1 }\n";
    rejects(
        &format!("{base}{second}"),
        &[],
        &[
            "pan_scanners[1].pan.tracker_sensor",
            "already feeds the tracker of pan scanner `pan_utm`",
        ],
    );
}

#[test]
fn a_pan_head_steered_by_the_hip_tracker_follows_the_person() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo().join("scenes/seed002_room.toml");
    let mut outputs = Vec::new();
    for threads in [1, 2] {
        let out = dir.path().join(format!("room{threads}.mcap"));
        let o = run_scenario(&scene, &out, &["--set", "duration_s=4"], Some(threads));
        assert!(o.status.success(), "{}", stderr(&o));
        outputs.push((
            std::fs::read(&out).unwrap(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        ));
    }
    assert!(
        outputs[0].0 == outputs[1].0,
        "tracker-steered run differs between 1 and 2 threads"
    );
    let stdout = &outputs[0].1;
    let line = stdout
        .lines()
        .find(|l| l.contains("tracker found the person"))
        .unwrap_or_else(|| panic!("{stdout}"));
    // "... found the person in F of N scans; error from the true position mean E m, max M m"
    let numbers: Vec<f64> = line
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|w| w.parse().ok())
        .collect();
    let (found, scans, mean) = (numbers[0], numbers[1], numbers[2]);
    assert_eq!(scans, 160.0, "{line}");
    assert!(found >= 0.95 * scans, "{line}");
    // The hip centre lies within a hip radius or so of the floor point between the feet.
    assert!(mean < 0.2, "{line}");
    // And the head swings across the person: most scan lines cross them.
    let walking = pan_counts(stdout);
    assert!(
        !walking.is_empty() && walking.iter().all(|(_, direct, _)| *direct > 0),
        "{stdout}"
    );
}

#[test]
fn seed003_wheelchair_writes_images_calibration_labels_and_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s3.mcap");
    let scene = repo().join("scenes/seed003_wheelchair.toml");
    let extra = [
        "--set",
        "duration_s=0.2",
        "--set",
        "output.camera_files=true",
    ];
    let o = run_scenario(&scene, &out, &extra, None);
    assert!(o.status.success(), "{}", stderr(&o));
    let counts = topic_counts(&out);
    // 15 Hz over 0 ..= 0.2 s: 4 frames; the L515 at 30 Hz: 7.
    for stream in [
        "image",
        "depth",
        "instance",
        "part",
        "calibration",
        "annotations",
        "labels",
    ] {
        assert_eq!(counts[&format!("/sensors/mono/{stream}")], 4, "{stream}");
    }
    assert_eq!(counts["/sensors/l515/depth"], 7);
    assert_eq!(counts["/sensors/l515/instance"], 7);
    assert!(!counts.contains_key("/sensors/l515/part"));
    assert!(
        !counts.contains_key("/sensors/d455/image"),
        "a depth camera has no colour"
    );
    assert_eq!(counts["/sensors/d455/depth"], 4);
    assert_eq!(counts["/tf"], 15);
    let tf = messages(&out, "/tf");
    assert!(tf[0].1.windows(12).any(|w| w == b"mono_optical"));

    // Labels: the caregiver 0.6 – 1.5 m ahead, their feet within a stride of that, and each foot's class.
    for (_, data) in messages(&out, "/sensors/mono/labels") {
        let v: serde_json::Value = serde_json::from_slice(&data).unwrap();
        assert!((v["camera_height_m"].as_f64().unwrap() - 0.6).abs() < 1e-4);
        let people = v["people"].as_array().unwrap();
        assert_eq!(people.len(), 1);
        let person = people[0]["ground_distance_m"].as_f64().unwrap();
        assert!((0.59..1.51).contains(&person), "{person}");
        let feet = people[0]["feet"].as_array().unwrap();
        assert_eq!(feet.len(), 2);
        for f in feet {
            let d = f["ground_distance_m"].as_f64().unwrap();
            assert!((d - person).abs() < 0.45, "{d} vs {person}");
            let class = f["class"].as_str().unwrap();
            assert_eq!(class == "on_ground", f["lift_m"].as_f64().unwrap() <= 0.02);
        }
        assert!(feet.iter().any(|f| f["bbox_xywh"].is_array()));
    }

    // The COCO file and the image files beside the MCAP.
    let coco: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s3.coco.json")).unwrap()).unwrap();
    assert_eq!(coco["images"].as_array().unwrap().len(), 15);
    let names: Vec<&str> = coco["categories"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["person", "foot_on_ground", "foot_in_air"]);
    let first = coco["images"][0]["file_name"].as_str().unwrap();
    assert_eq!(first, "s3_frames/mono/000000_rgb.png");
    let png = std::fs::read(dir.path().join(first)).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // IHDR: width and height, big-endian, at bytes 16..24.
    assert_eq!(&png[16..24], &[0, 0, 5, 0, 0, 0, 2, 208]);
    for file in [
        "s3_frames/mono/000003_depth.exr",
        "s3_frames/mono/000003_instance.png",
        "s3_frames/d455/000003_part.png",
        "s3_frames/l515/000006_depth.exr",
    ] {
        assert!(dir.path().join(file).is_file(), "{file}");
    }
}

#[test]
fn seed000_rehab_camera_sees_every_subject_with_keypoints() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s0.mcap");
    let scene = repo().join("scenes/seed000_rehab_camera.toml");
    let o = run_scenario(&scene, &out, &["--set", "duration_s=0.4"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let counts = topic_counts(&out);
    assert_eq!(counts["/sensors/d415/image"], 3, "6 Hz over 0 ..= 0.4 s");
    assert_eq!(counts["/sensors/rs16/points"], 4);
    for (_, data) in messages(&out, "/sensors/d415/labels") {
        let v: serde_json::Value = serde_json::from_slice(&data).unwrap();
        let people = v["people"].as_array().unwrap();
        assert_eq!(people.len(), 6);
        for p in people {
            let keypoints = p["keypoints"].as_array().unwrap();
            let visible = keypoints.iter().filter(|k| k[2] == 2.0).count();
            assert!(visible >= 8, "person {}: {visible} visible", p["id"]);
            // Keypoints lie inside the person's box (give or take a limb's half-width).
            let b: Vec<f64> = p["bbox_xywh"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            for k in keypoints.iter().filter(|k| k[2] == 2.0) {
                let (x, y) = (k[0].as_f64().unwrap(), k[1].as_f64().unwrap());
                assert!(x > b[0] - 15.0 && x < b[0] + b[2] + 15.0, "{x} vs {b:?}");
                assert!(y > b[1] - 15.0 && y < b[1] + b[3] + 15.0, "{y} vs {b:?}");
            }
        }
    }
}

#[test]
fn camera_runs_are_identical_at_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo().join("scenes/seed003_wheelchair.toml");
    let files: Vec<Vec<u8>> = [1, 2]
        .iter()
        .map(|&n| {
            let out = dir.path().join(format!("t{n}.mcap"));
            let o = run_scenario(&scene, &out, &["--set", "duration_s=0.1"], Some(n));
            assert!(o.status.success(), "{}", stderr(&o));
            std::fs::read(&out).unwrap()
        })
        .collect();
    assert!(files[0] == files[1]);
}

const CAMERA_ONLY: &str = r#"
duration_s = 0.1

[[cameras]]
name = "cam"
profile = "realsense_d415_color"
position_m = [0.0, 0.0, 1.2]
"#;

#[test]
fn bad_cameras_are_rejected_with_file_place_and_fix() {
    rejects(
        &CAMERA_ONLY.replace("position_m", "positon_m"),
        &[],
        &["cameras[0].positon_m", "unknown field"],
    );
    rejects(
        &CAMERA_ONLY.replace("profile = \"realsense_d415_color\"", "profile = \"d999\""),
        &[],
        &["cameras[0].profile", "seed003_camera"],
    );
    rejects(
        &format!("{CAMERA_ONLY}rate_hz = 25.0\n"),
        &[],
        &["cameras[0].rate_hz", "6.0, 15.0, 30.0"],
    );
    // A profile file with an impossible focal length, and one whose distortion folds inside the image.
    let dir = tempfile::tempdir().unwrap();
    let good =
        std::fs::read_to_string(repo().join("assets/sensors/realsense_d415_color.toml")).unwrap();
    for (name, text, needles) in [
        (
            "zero_f.toml",
            good.replace("fx_px = 931.9", "fx_px = 0.0"),
            ["zero_f.toml", "fx_px = 0"],
        ),
        (
            "folded.toml",
            good.replace("distortion = [0.0, 0.0", "distortion = [0.0, -1.5"),
            ["folded.toml", "not monotonic"],
        ),
    ] {
        write(dir.path(), name, &text);
        let scenario = CAMERA_ONLY.replace(
            "profile = \"realsense_d415_color\"",
            &format!("profile = \"{}\"", dir.path().join(name).display()),
        );
        rejects(&scenario, &[], &needles);
    }
}

#[test]
fn body_export_writes_a_skinned_gltf_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    for (source, pose) in [("makehuman", "walking"), ("procedural", "t_pose")] {
        let out = dir.path().join(format!("{source}.glb"));
        let o = run(
            &[
                "body",
                "export",
                "--source",
                source,
                "--sex",
                "male",
                "--stature",
                "1.84",
                "--mass",
                "84",
                "--pose",
                pose,
                "-o",
                out.to_str().unwrap(),
            ],
            None,
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let (doc, buffers, _) = gltf::import(&out).unwrap();
        let skin = doc.skins().next().unwrap();
        assert_eq!(skin.joints().count(), 21);
        assert_eq!(skin.joints().nth(6).unwrap().name(), Some("left_elbow"));
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let weights: Vec<[f32; 4]> = reader.read_weights(0).unwrap().into_f32().collect();
        assert!(weights
            .iter()
            .all(|w| (w.iter().sum::<f32>() - 1.0).abs() < 1e-5));
        // glTF axes: +Y up, so the highest point is the stature.
        let top = reader
            .read_positions()
            .unwrap()
            .map(|p| p[1])
            .fold(f32::MIN, f32::max);
        assert!((top - 1.84).abs() < 0.01, "{source}: top at {top}");
        assert!(reader.read_colors(0).is_some());
        assert!(prim.attributes().any(|(s, _)| s.to_string() == "_PART"));
    }
    let o = run(
        &[
            "body",
            "export",
            "--stature",
            "3.1",
            "-o",
            dir.path().join("x.glb").to_str().unwrap(),
        ],
        None,
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("stature"), "{}", stderr(&o));
    let o = run(
        &[
            "body",
            "export",
            "--pose",
            "dancing",
            "-o",
            dir.path().join("x.glb").to_str().unwrap(),
        ],
        None,
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("unknown pose"), "{}", stderr(&o));
}

#[test]
fn body_sample_reproduces_ansur_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let json = |sex: &str, name: &str, threads: usize| -> serde_json::Value {
        let out = dir.path().join(name);
        let o = run(
            &[
                "body",
                "sample",
                "--population",
                "ansur2",
                "--sex",
                sex,
                "-n",
                "40",
                "--seed",
                "11",
                "--out-dir",
                out.to_str().unwrap(),
                "--no-meshes",
            ],
            Some(threads),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str(&std::fs::read_to_string(out.join("bodies.json")).unwrap()).unwrap()
    };
    // ANSUR II: stature, bideltoid breadth (m).
    for (sex, stature, bideltoid) in [("female", 1.629, 0.450), ("male", 1.756, 0.510)] {
        let v = json(sex, sex, 2);
        let s = &v["summary"];
        let mean = |k: &str| s[k]["mean"].as_f64().unwrap();
        assert!(
            (mean("stature_m") - stature).abs() < 0.02,
            "{sex}: {}",
            mean("stature_m")
        );
        assert!(
            (mean("bideltoid_breadth_m") - bideltoid).abs() < 0.03,
            "{sex}: {}",
            mean("bideltoid_breadth_m")
        );
        for b in v["bodies"].as_array().unwrap() {
            let measured = b["measured"]["stature_m"].as_f64().unwrap();
            let drawn = b["drawn"]["stature_m"].as_f64().unwrap();
            assert!((measured - drawn).abs() < 0.01);
        }
        if sex == "female" {
            assert_eq!(v["bodies"], json(sex, "again", 1)["bodies"]);
        }
    }
    let o = run(
        &[
            "body",
            "sample",
            "--population",
            "martians",
            "--sex",
            "male",
            "-n",
            "1",
            "--out-dir",
            dir.path().join("m").to_str().unwrap(),
        ],
        None,
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("ansur2, civilian or children"),
        "{}",
        stderr(&o)
    );
}

/// `bodyscan body sheet --source procedural --population civilian -n N --seed 1 -o OUT`.
fn body_sheet(n: &str, out: &Path) -> Output {
    run(
        &[
            "body",
            "sheet",
            "--source",
            "procedural",
            "--population",
            "civilian",
            "-n",
            n,
            "--seed",
            "1",
            "-o",
            out.to_str().unwrap(),
        ],
        None,
    )
}

#[test]
fn body_sheet_shows_every_body_front_and_side_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.png");
    let o = body_sheet("4", &a);
    assert!(o.status.success(), "{}", stderr(&o));
    // Four cells in one row: 12 px margins, cells of two 160 × 320 views 4 px apart and 8 px between
    // cells, a 52 px title band, a 22 px label band.
    let image = image::open(&a).unwrap().to_rgb8();
    assert_eq!(
        image.dimensions(),
        (12 + 4 * 332 - 8 + 12, 52 + 320 + 22 + 12)
    );
    let mut views = Vec::new();
    for cell in 0..4 {
        for view in 0..2 {
            let (x0, y0) = (12 + cell * 332 + view * 164, 52);
            let background = *image.get_pixel(x0, y0);
            assert_eq!(background.0, [236, 238, 241], "cell {cell} view {view}");
            // Above the floor patch (from row ~285 of a view), what is not background is the body.
            let mut pixels = Vec::new();
            let mut body = 0;
            for y in y0..y0 + 280 {
                for x in x0..x0 + 160 {
                    let p = *image.get_pixel(x, y);
                    body += usize::from(p != background);
                    pixels.push(p);
                }
            }
            assert!(body > 400, "cell {cell} view {view}: {body} body pixels");
            views.push(pixels);
        }
    }
    for (i, v) in views.iter().enumerate() {
        for w in &views[i + 1..] {
            assert!(v != w, "two views of the sheet are the same picture");
        }
    }
    let b = dir.path().join("b.png");
    let o = body_sheet("4", &b);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());
    // Impossible counts and outputs are refused before any work, leaving nothing behind.
    for n in ["0", "201"] {
        let out = dir.path().join(format!("n{n}.png"));
        let o = body_sheet(n, &out);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("-n {n}: a sheet shows 1 to 200 bodies")),
            "{}",
            stderr(&o)
        );
    }
    let o = body_sheet("4", &dir.path().join("no_such_folder/s.png"));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("mkdir -p"), "{}", stderr(&o));
    let o = body_sheet("4", dir.path());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("it is a folder"), "{}", stderr(&o));
    let mut left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["a.png", "b.png"]);
}

#[test]
fn a_skinned_gltf_human_is_a_body_and_an_unriggable_one_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("person.glb");
    let o = run(
        &[
            "body",
            "export",
            "--source",
            "procedural",
            "--sex",
            "female",
            "--stature",
            "1.70",
            "--pose",
            "walking",
            "-o",
            glb.to_str().unwrap(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = SMALL.replace(
        "sex = \"female\"\nposition_m = [-2.0, 1.5]",
        "sex = \"female\"\nsource = \"gltf\"\nbody_file = \"person.glb\"\nposition_m = [-2.0, 1.5]",
    );
    assert_ne!(text, SMALL);
    let scenario = write(dir.path(), "gltf.toml", &text);
    let out = dir.path().join("gltf.mcap");
    let o = run_scenario(
        &scenario,
        &out,
        &[
            "--dump-world",
            "0",
            dir.path().join("w.glb").to_str().unwrap(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&out).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/labels/people" {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let second = &v["people"][1];
        let stature = second["stature_m"].as_f64().unwrap();
        assert!((stature - 1.70).abs() < 0.01, "stature {stature}");
        assert!(second["num_points"].as_u64().unwrap() > 100);
        assert_eq!(second["foot_contact"]["left"], true);
    }
    // A T-pose character (as Mixamo ships them) hangs its arms down on import, like every body.
    let tpose = dir.path().join("tpose.glb");
    let o = run(
        &[
            "body",
            "export",
            "--sex",
            "male",
            "--stature",
            "1.80",
            "--pose",
            "t_pose",
            "--bake",
            "-o",
            tpose.to_str().unwrap(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (doc, _, _) = gltf::import(&tpose).unwrap();
    assert!(doc.meshes().next().is_some());
    let t_text = text
        .replace("person.glb", "tpose.glb")
        .replace("sex = \"female\"\nsource", "sex = \"male\"\nsource");
    let t_scenario = write(dir.path(), "tpose.toml", &t_text);
    let t_out = dir.path().join("tpose.mcap");
    let o = run_scenario(&t_scenario, &t_out, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&t_out).unwrap();
    let labels = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.channel.topic == "/labels/people")
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&labels.data).unwrap();
    let person = &v["people"][1];
    assert!((person["stature_m"].as_f64().unwrap() - 1.80).abs() < 0.01);
    let j = |name: &str| person["joints"][name][2].as_f64().unwrap();
    // Standing: wrists well below the shoulders, the shoulder angle small.
    assert!(j("left_shoulder") - j("left_wrist") > 0.4, "{person}");
    let shoulder = person["joint_angles_deg"]["left_shoulder"]
        .as_f64()
        .unwrap();
    assert!(shoulder < 20.0, "shoulder angle {shoulder}°");

    // A mesh without a skin (the world dump) cannot be rigged; the error says why and what to do.
    let bad = write(
        dir.path(),
        "bad.toml",
        &text.replace("body_file = \"person.glb\"", "body_file = \"w.glb\""),
    );
    let o = run_scenario(&bad, &dir.path().join("bad.mcap"), &[], None);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(
        err.contains("w.glb") && err.contains("no skinned mesh"),
        "{err}"
    );
    // A missing file or a missing body_file are scenario errors naming the key.
    let missing = write(
        dir.path(),
        "missing.toml",
        &text.replace("body_file = \"person.glb\"\n", ""),
    );
    let o = run_scenario(&missing, &dir.path().join("m.mcap"), &[], None);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("body_file"), "{}", stderr(&o));
}

#[test]
fn without_pip_the_asset_error_says_where_to_put_the_wheel() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    for args in [
        vec!["assets", "fetch", "--cache-dir", cache.to_str().unwrap()],
        vec![
            "body",
            "export",
            "--cache-dir",
            cache.to_str().unwrap(),
            "-o",
            dir.path().join("x.glb").to_str().unwrap(),
        ],
    ] {
        let o = bodyscan()
            .args(&args)
            .env("PATH", dir.path())
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = stderr(&o);
        let wheel = cache.join("anny-0.6.2-py3-none-any.whl");
        assert!(
            err.contains("pip download anny==0.6.2")
                && err.contains("pypi.org/project/anny/0.6.2")
                && err.contains(wheel.to_str().unwrap()),
            "{err}"
        );
    }
}

#[test]
fn the_ros2_profile_is_chosen_by_key_or_flag_and_a_wrong_one_is_a_located_error() {
    rejects(
        &format!("{SMALL}\n[output]\nprofile = \"ros3\"\n"),
        &[],
        &[
            "bad.toml:",
            "output.profile",
            "ros3",
            "`foxglove` or `ros2`",
        ],
    );
    rejects(
        SMALL,
        &["--profile", "ros1"],
        &["--profile", "foxglove, ros2"],
    );
    // A name that is a fine Foxglove topic but no ROS 2 name: located before anything is written.
    rejects(
        &SMALL.replace("name = \"front\"", "name = \"front-lidar\""),
        &["--profile", "ros2"],
        &["bad.toml:", "sensors[0].name", "not a ROS 2 name"],
    );

    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "small.toml", SMALL);
    let by_flag = dir.path().join("flag.mcap");
    let by_key = dir.path().join("key.mcap");
    let o = run_scenario(&scenario, &by_flag, &["--profile", "ros2"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_scenario(&scenario, &by_key, &["--set", "output.profile=ros2"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&by_flag).unwrap(),
        std::fs::read(&by_key).unwrap()
    );
    let counts = topic_counts(&by_flag);
    for topic in [
        "/tf",
        "/tf_static",
        "/sensors/front/points",
        "/labels/people",
        "/sensors/imu_pelvis/imu",
        "/sensors/imu_pelvis/imu_labels",
    ] {
        assert!(counts.contains_key(topic), "{topic} missing: {counts:?}");
    }
    assert_eq!(counts["/tf_static"], 1, "the one mount is published once");
    let bytes = std::fs::read(&by_flag).unwrap();
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    let types: std::collections::BTreeMap<&str, &str> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().unwrap();
            assert_eq!(
                (c.message_encoding.as_str(), schema.encoding.as_str()),
                ("cdr", "ros2msg")
            );
            (c.topic.as_str(), schema.name.as_str())
        })
        .collect();
    assert_eq!(
        types["/sensors/front/points"],
        "sensor_msgs/msg/PointCloud2"
    );
    assert_eq!(types["/tf_static"], "tf2_msgs/msg/TFMessage");
    assert_eq!(types["/sensors/imu_pelvis/imu"], "sensor_msgs/msg/Imu");
    assert_eq!(types["/labels/people"], "std_msgs/msg/String");
    assert_eq!(types["/scene"], "visualization_msgs/msg/MarkerArray");
}

/// Seed 004's height estimate on its scene: every man seen in every sweep, and each estimate within what
/// a 32-ring sensor allows, i.e. no higher than his crown (plus range noise), and no lower than one ring
/// gap below it at his distance (OS0-32: 89.3° over 31 gaps).
#[test]
fn seed004_height_estimates_stay_within_one_ring_gap_of_the_crown() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("height.mcap");
    let out = run_scenario(
        &repo().join("scenes/seed004_height.toml"),
        &rec,
        &["--set", "duration_s=0.3"],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = dir.path().join("report");
    let m = eval_report(&rec, "seed004_height", &report);
    assert_eq!(m["people"], 12);
    assert_eq!(m["measurements"], 36, "12 men × 3 sweeps");
    let gap = (89.28f64 / 31.0).to_radians();
    for e in m["estimates"].as_array().unwrap() {
        let error = e["estimate_cm"].as_f64().unwrap() - e["stature_cm"].as_f64().unwrap();
        let d = e["ground_distance_m"].as_f64().unwrap();
        // The crown is 0.72 m above the sensor: one ring gap there spans its slant range × the gap.
        let below = (d * d + 0.72 * 0.72).sqrt() * gap.tan() * 100.0 + 5.0;
        assert!((-below..=5.0).contains(&error), "{error} cm at {d} m: {e}");
    }
    // Each man is listed at his own distance, the paper's.
    let people = m["per_person"].as_array().unwrap();
    let paper = [
        1.25, 1.51, 1.75, 2.04, 2.28, 2.54, 2.90, 3.20, 3.82, 4.50, 5.35, 5.92,
    ];
    assert_eq!(people.len(), paper.len());
    for (p, d) in people.iter().zip(paper) {
        assert!(
            (p["ground_distance_m"].as_f64().unwrap() - d).abs() < 0.02,
            "{p}"
        );
        assert!(p["distance_range_m"].as_f64().unwrap() < 1e-3, "{p}");
    }
    // The paper's Table 1 read the same way: its "mean error 1.58 cm" is the mean of estimate − truth.
    assert!((m["paper"]["mean_error_cm"].as_f64().unwrap() + 1.583).abs() < 0.01);
    assert!(
        report.join("summary.md").is_file()
            && report.join("height_error_by_distance.png").is_file()
    );
    // A dataset folder is not a recording.
    let out = run(
        &[
            "eval",
            dir.path().to_str().unwrap(),
            "--estimator",
            "seed004_height",
            "-o",
            report.to_str().unwrap(),
        ],
        None,
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("scores a recording"));
}

#[test]
fn seed004_drift_with_the_lidar_stays_within_centimetres_of_the_pelvis_the_imus_lose() {
    // Two rounds of a 12 m loop (1.5 m in front of the LiDAR, round a 3 × 3 m square and back) at a
    // coarser LiDAR, to keep it short.
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("drift.mcap");
    let out = run_scenario(
        &repo().join("scenes/seed004_drift.toml"),
        &rec,
        &[
            "--set",
            "duration_s=20.1",
            "--set",
            "sensors[0].columns=512",
            "--set",
            "people[0].walk.waypoints_m=[[-5.0,0.0],[-5.0,-1.5],[-2.0,-1.5],[-2.0,1.5],[-5.0,1.5]]",
        ],
        None,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let report = dir.path().join("report");
    let m = eval_report(&rec, "seed004_drift", &report);
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    // Every sweep of 20 s at 10 Hz, each seeing the hips; 24 m walked, in two rounds of 12.
    assert_eq!(m["sweeps"], 201);
    assert_eq!(m["fixes"], 201);
    assert!((f(&m["walked_m"]) - 24.0).abs() < 0.3, "{}", m["walked_m"]);
    let rounds = m["rounds"].as_array().unwrap();
    assert_eq!(rounds.len(), 2);
    for (k, r) in rounds.iter().enumerate() {
        assert!(
            (f(&r["walked_m"]) - 12.0 * (k + 1) as f64).abs() < 0.2,
            "{r}"
        );
    }
    // The height read at 1.5 m: at most one OS0-32 ring gap (2.88°) below the crown, 0.72 m above the
    // LiDAR.
    let below = (1.5f64.hypot(0.72) * (89.28f64 / 31.0).to_radians().tan()) + 0.03;
    let stature = f(&m["estimated_stature_m"]);
    assert!((1.72 - below..=1.75).contains(&stature), "{stature}");
    // The legs alone carry the pelvis round the loop within a tenth of the distance; the LiDAR's fixes
    // hold it to centimetres, each return to the start closer than the IMUs alone get there.
    assert!(
        f(&m["imu_only"]["rmse_cm"]) < 0.1 * 2400.0,
        "{}",
        m["imu_only"]
    );
    assert!(f(&m["fused"]["rmse_cm"]) < 10.0, "{}", m["fused"]);
    assert!(f(&m["fused"]["max_cm"]) < 30.0, "{}", m["fused"]);
    for r in rounds {
        assert!(f(&r["fused_cm"]) < 10.0, "{r}");
        assert!(f(&r["fused_cm"]) < f(&r["imu_only_cm"]), "{r}");
    }
    // The paper's RMSE drift, read from its Table 2.
    assert!((f(&m["paper_rmse_drift_imu_only_cm"]) - 32.25).abs() < 0.01);
    assert!((f(&m["paper_rmse_drift_fused_cm"]) - 10.75).abs() < 0.01);
    for file in ["summary.md", "trajectory.png", "error_over_time.png"] {
        assert!(report.join(file).is_file(), "{file}");
    }
    // A recording without IMUs is refused, naming what is missing.
    let height = dir.path().join("height.mcap");
    let out = run_scenario(
        &repo().join("scenes/seed004_height.toml"),
        &height,
        &["--set", "duration_s=0.1"],
        None,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = run(
        &[
            "eval",
            height.to_str().unwrap(),
            "--estimator",
            "seed004_drift",
            "-o",
            report.to_str().unwrap(),
        ],
        None,
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("imu_sets"), "{}", stderr(&out));
}

#[test]
fn seed002_trackers_follow_the_hip_round_the_circle_the_same_on_every_run() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("circle.mcap");
    let out = run_scenario(&repo().join("scenes/seed002_circle.toml"), &rec, &[], None);
    assert!(out.status.success(), "{}", stderr(&out));
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let m = eval_report(&rec, "seed002_tracking", &a);
    // Seeded: the particle filter's track is the same on every run.
    assert_eq!(m, eval_report(&rec, "seed002_tracking", &b));
    // Two laps of 12.6 s at 40 Hz, every scan seeing the hips 1 – 3 m away.
    assert_eq!(m["scans"], 504);
    for tracker in ["direct", "particle_filter"] {
        let t = &m[tracker];
        assert_eq!(t["tracked"], 504, "{tracker}");
        // Within a hip radius of the true pelvis on average, never a hip width off.
        assert!(
            t["mean_error_mm"].as_f64().unwrap() < 80.0,
            "{tracker}: {t}"
        );
        assert!(
            t["max_error_mm"].as_f64().unwrap() < 320.0,
            "{tracker}: {t}"
        );
        // The distances binned are the circle's, 1 – 3 m (the pelvis sways a little past them).
        for bin in t["by_distance"].as_array().unwrap() {
            let lo = bin["lo"].as_f64().unwrap();
            assert!((0.5..=3.0).contains(&lo), "{bin}");
        }
    }
    assert_eq!(m["paper_mean_error_mm"], 272.0);
    for file in ["summary.md", "tracks.png", "tracking_error.png"] {
        assert!(a.join(file).is_file(), "{file}");
    }
}

/// Seed 002's static-postures device with each of the five postures held 2.4 s, facing the device and
/// then turned 90°: every posture once, in 12 s.
const SEED002_POSTURES_SHORT: &str = r#"
duration_s = 12.0
seed = 2

[environment]
kind = "room"
size_m = [6.0, 5.0]
wall_height_m = 2.6

[platform]
position_m = [-1.0, 0.0]

[[pan_scanners]]
name = "pan_utm"
device = "seed002_pan_mirrors"
position_m = [0.0, 0.0, 1.0]
mirrors = true
pan = { control = "swing", slow_deg_s = 15.0, fast_deg_s = 60.0, person = 1 }

[[people]]
sex = "female"
stature_m = 1.65
position_m = [0.5, 0.0]
yaw_deg = 180.0
transition_s = 0.4
postures = [
  { posture = "standing", at_s = 0.0, yaw_deg = 180.0 },
  { posture = "standing", at_s = 1.2, yaw_deg = 90.0 },
  { posture = "sitting_chair", at_s = 2.4, yaw_deg = 180.0 },
  { posture = "sitting_chair", at_s = 3.6, yaw_deg = 90.0 },
  { posture = "sitting_floor", at_s = 4.8, yaw_deg = 180.0 },
  { posture = "sitting_floor", at_s = 6.0, yaw_deg = 90.0 },
  { posture = "reaching", at_s = 7.2, yaw_deg = 180.0 },
  { posture = "reaching", at_s = 8.4, yaw_deg = 90.0 },
  { posture = "squatting", at_s = 9.6, yaw_deg = 180.0 },
  { posture = "squatting", at_s = 10.8, yaw_deg = 90.0 },
]
"#;

#[test]
fn seed002_posture_is_told_apart_on_a_person_never_trained_on() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write(dir.path(), "postures.toml", SEED002_POSTURES_SHORT);
    // Two training people and a third to test on: other sexes, statures and seeds.
    let identities: [(&str, &[&str]); 3] = [
        (
            "a.mcap",
            &[
                "--set",
                "people[0].sex=\"male\"",
                "--set",
                "people[0].stature_m=1.80",
                "--set",
                "seed=5",
            ],
        ),
        (
            "b.mcap",
            &["--set", "people[0].stature_m=1.55", "--set", "seed=6"],
        ),
        ("test.mcap", &[]),
    ];
    for (name, sets) in identities {
        let out = run_scenario(&scenario, &dir.path().join(name), sets, None);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
    }
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let eval = |report: &str, extra: &[&str]| {
        let (a, b, test, report) = (
            path("a.mcap"),
            path("b.mcap"),
            path("test.mcap"),
            path(report),
        );
        let mut args = vec![
            "eval",
            &test,
            "--estimator",
            "seed002_posture",
            "--train",
            &a,
            "--train",
            &b,
            "-o",
            &report,
        ];
        args.extend(extra);
        let out = run(&args, None);
        assert!(out.status.success(), "{}", stderr(&out));
        let text = std::fs::read_to_string(dir.path().join(&report).join("metrics.json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    for (report, extra, mirrors) in [
        ("with", &[][..], true),
        ("without", &["--no-mirrors"][..], false),
    ] {
        let m = eval(report, extra);
        assert_eq!(m["mirrors"], mirrors);
        // Well above the 0.2 of guessing among five postures.
        let accuracy = m["accuracy"].as_f64().unwrap();
        assert!(accuracy > 0.6, "{report}: accuracy {accuracy}");
        let postures = m["postures"].as_array().unwrap();
        assert_eq!(postures.len(), 5);
        for p in postures {
            assert!(p["support"].as_u64().unwrap() > 20, "{report}: {p}");
            for k in ["precision", "recall", "f"] {
                let v = p[k].as_f64().unwrap();
                assert!((0.0..=1.0).contains(&v), "{report}: {p}");
            }
        }
        let confusion: u64 = m["confusion"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|row| row.as_array().unwrap().iter().map(|c| c.as_u64().unwrap()))
            .sum();
        assert_eq!(confusion, m["test_lines"].as_u64().unwrap());
        for file in ["summary.md", "posture_f.png"] {
            assert!(dir.path().join(report).join(file).is_file(), "{file}");
        }
    }
    // Without a training recording the command says what to give.
    let out = run(
        &[
            "eval",
            &path("test.mcap"),
            "--estimator",
            "seed002_posture",
            "-o",
            &path("none"),
        ],
        None,
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--train"), "{}", stderr(&out));
}

#[test]
fn seed003_foot_distance_is_calibrated_to_within_the_pixel_size_at_each_point() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("feet.mcap");
    // 0.1 s: two frames of the monocular camera and the D455 (15 Hz), three of the L515 (30 Hz).
    let out = run_scenario(
        &repo().join("scenes/seed003_calibration.toml"),
        &rec,
        &["--set", "duration_s=0.1"],
        None,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let eval = |report: &Path, sigma: &str| {
        let out = run(
            &[
                "eval",
                rec.to_str().unwrap(),
                "--estimator",
                "seed003_foot",
                "--foot-box-sigma-px",
                sigma,
                "-o",
                report.to_str().unwrap(),
            ],
            None,
        );
        assert!(out.status.success(), "{}", stderr(&out));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(report.join("metrics.json")).unwrap())
                .unwrap();
        m
    };
    let report = dir.path().join("report");
    let m = eval(&report, "1");
    let cameras = m["cameras"].as_array().unwrap();
    let names: Vec<&str> = cameras
        .iter()
        .map(|c| c["camera"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["mono", "d455", "l515"], "colour camera first");
    let (h, f_rows) = (0.6f64, 792.2f64);
    for c in cameras {
        let k = &c["characterisation"];
        let frames = c["frames"].as_u64().unwrap();
        let points = k["points"].as_array().unwrap();
        // Every calibration point, both feet of its caregiver in every frame.
        let nominal: Vec<f64> = points
            .iter()
            .map(|p| p["nominal_m"].as_f64().unwrap())
            .collect();
        assert_eq!(nominal, [0.78, 0.95, 1.14, 1.4], "{}", c["camera"]);
        for p in points {
            assert_eq!(p["shots"].as_u64().unwrap(), 2 * frames, "{p}");
            assert_eq!(p["measurands"], 2);
            let truth = p["mean_reference_m"].as_f64().unwrap();
            assert!(
                (truth - p["nominal_m"].as_f64().unwrap()).abs() < 0.01,
                "{p}"
            );
        }
        // One image row at the farthest point (β = atan(1.4 / 0.6) from the vertical) spans
        // h / (f cos² β) ≈ 4.9 mm of floor: the corrected readings stay within two rows' RMSE and four
        // rows' largest error (the depth cameras within the same).
        let beta = (1.4f64 / h).atan();
        let row_m = h / (f_rows * beta.cos().powi(2));
        let rmse = k["rmse_m"].as_f64().unwrap();
        let largest = k["max_abs_error_m"].as_f64().unwrap();
        assert!(
            rmse > 0.0 && rmse < 2.0 * row_m,
            "{}: RMSE {rmse}",
            c["camera"]
        );
        assert!(largest < 4.0 * row_m, "{}: {largest}", c["camera"]);
        // Eq. 17: the largest error over the 1.4 m full scale, in %, to the nearest 0.5.
        let class = k["instrument_class"].as_f64().unwrap();
        assert_eq!(class, (2.0 * largest / 1.4 * 100.0).round() / 2.0);
        assert_eq!(k["full_scale_m"], 1.4);
        let u = k["expanded_uncertainty_m"].as_f64().unwrap();
        assert!(
            (0.0019..0.02).contains(&u),
            "U {u} includes 2 × the 1 mm reference"
        );
        assert!(c["paper"]["system"].is_string());
    }
    // The monocular readings before correction: the box's centre row looks at the floor between the
    // foot's nearest contact (half a foot, < 0.15 m, short of the ankle–toe midpoint) and where the
    // line of sight over the top of the foot (< 0.12 m high, < 0.15 m beyond the midpoint) meets the
    // floor: d · h / (h − z) for a point z above it.
    for s in cameras[0]["shots"].as_array().unwrap() {
        let (d, r) = (
            s["reference_m"].as_f64().unwrap(),
            s["measured_m"].as_f64().unwrap(),
        );
        assert!(r > d - 0.15 && r < (d + 0.15) * h / (h - 0.12), "{s}");
        assert!(s["row_px"].as_f64().unwrap() > 0.0);
    }
    assert!(report.join("summary.md").is_file() && report.join("calibration_mono.png").is_file());
    let summary = std::fs::read_to_string(report.join("summary.md")).unwrap();
    assert!(summary.contains("| 0.022 |") && summary.contains("LiDAR camera (L515)"));

    // A perfect detector on a static scene: every shot of a foot alike, so the spread was the
    // detector's.
    let m = eval(&dir.path().join("perfect"), "0");
    for p in m["cameras"][0]["characterisation"]["points"]
        .as_array()
        .unwrap()
    {
        assert_eq!(p["two_delta_m"].as_f64().unwrap(), 0.0, "{p}");
    }
    // A σ out of range is refused.
    let out = run(
        &[
            "eval",
            rec.to_str().unwrap(),
            "--estimator",
            "seed003_foot",
            "--foot-box-sigma-px=-1",
            "-o",
            report.to_str().unwrap(),
        ],
        None,
    );
    assert!(!out.status.success() && stderr(&out).contains("--foot-box-sigma-px"));
}

#[test]
fn seed000_angles_from_the_camera_alone_hold_in_the_image_plane_and_fail_side_on() {
    // The first exercise (shoulder abduction, 4 s) of the three 4 m subjects.
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rehab.mcap");
    let out = run_scenario(
        &repo().join("scenes/seed000_rehab_camera_4m.toml"),
        &rec,
        &["--set", "duration_s=3.9"],
        None,
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let report = dir.path().join("report");
    let m = eval_report(&rec, "seed000_angles", &report);
    let groups = m["groups"].as_array().unwrap();
    let group = |view: &str| {
        groups
            .iter()
            .find(|g| g["exercise"] == "shoulder_abduction" && g["view"] == view)
            .unwrap_or_else(|| panic!("no {view} group: {groups:?}"))
    };
    let mae = |g: &serde_json::Value, method: &str| g["ours"][method]["mae_deg"].as_f64().unwrap();
    let (frontal, lateral) = (group("frontal"), group("lateral"));
    for g in [frontal, group("oblique"), lateral] {
        assert_eq!(g["distance_m"], 4, "{g}");
        for method in ["camera_2d", "lidar_s", "lidar_f"] {
            assert!(
                g["ours"][method]["n"].as_u64().unwrap() >= 10,
                "{method}: {g}"
            );
        }
    }
    // Abduction seen from the front moves in the image plane: the 2D keypoints' angle is the 3D one but
    // for perspective. Seen from the side the arm swings towards the camera, and the 2D angle is lost.
    assert!(mae(frontal, "camera_2d") < 1.0, "{frontal}");
    assert!(mae(lateral, "camera_2d") > 20.0, "{lateral}");
    // The LiDAR's centroids give a 3D angle, within tens of degrees where it sees the arm.
    assert!(mae(frontal, "lidar_s") < 30.0, "{frontal}");
    // The paper's Table A1 at 4 m, LiDAR + AI S.
    assert_eq!(frontal["paper"]["lidar_s"][0], 4.42);
    for file in ["summary.md", "angles_over_time.png"] {
        assert!(report.join(file).is_file(), "{file}");
    }
}
