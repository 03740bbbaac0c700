//! End-to-end tests of `bodyscan train` and `bodyscan eval` on a small generated set: the files they write,
//! reproducibility at any thread count, and their errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bodyscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bodyscan"))
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "bodyscan failed ({:?}):\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn failed(o: &Output) -> String {
    assert!(!o.status.success(), "bodyscan should have failed");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The CI spec's first 600 samples (procedural bodies, depth images on).
fn dataset(dir: &Path) -> PathBuf {
    let out = dir.join("set");
    let spec = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("datasets/ci_small.toml");
    ok(&bodyscan()
        .arg("generate")
        .arg(spec)
        .arg("-o")
        .arg(&out)
        .args(["--samples", "600", "--quiet"])
        .output()
        .unwrap());
    out
}

fn train(data: &Path, estimator: &str, model: &Path, threads: usize) -> Output {
    bodyscan()
        .args(["train", "--estimator", estimator])
        .arg(data)
        .arg("-o")
        .arg(model)
        .args(["--epochs", "2", "--batch-size", "64", "--quiet"])
        .args(["--threads", &threads.to_string()])
        .output()
        .unwrap()
}

#[test]
fn train_then_eval_writes_models_curves_and_a_report_the_same_at_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path());
    let angle = tmp.path().join("models/angle.safetensors");
    let gender = tmp.path().join("models/gender.safetensors");
    ok(&train(&data, "seed001_angle", &angle, 2));
    let said = ok(&train(&data, "seed001_gender", &gender, 2));
    assert!(said.contains("seed001_gender trained"), "{said}");
    for f in [
        "angle.training.json",
        "angle.training.png",
        "angle.training.metric.png",
        "gender.training.png",
    ] {
        assert!(tmp.path().join("models").join(f).is_file(), "{f} missing");
    }
    let record: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("models/angle.training.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(record["epochs"].as_array().unwrap().len(), 2);
    assert!(record["train_examples"].as_u64().unwrap() > record["val_examples"].as_u64().unwrap());

    // One thread or two: the same model, byte for byte.
    let again = tmp.path().join("models/gender-1-thread.safetensors");
    ok(&train(&data, "seed001_gender", &again, 1));
    assert_eq!(
        std::fs::read(&gender).unwrap(),
        std::fs::read(&again).unwrap()
    );

    let report = tmp.path().join("report");
    let said = ok(&bodyscan()
        .arg("eval")
        .arg(&data)
        .arg("--angle-model")
        .arg(&angle)
        .arg("--gender-model")
        .arg(&gender)
        .arg("-o")
        .arg(&report)
        .output()
        .unwrap());
    assert!(said.contains("body-angle MAE"), "{said}");
    for f in [
        "metrics.json",
        "summary.md",
        "angle_mae_vs_distance.png",
        "angle_error_histogram.png",
        "gender_accuracy_vs_distance.png",
        "gender_accuracy_vs_body_angle.png",
        "gender_confusion.png",
    ] {
        assert!(report.join(f).is_file(), "{f} missing");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("metrics.json")).unwrap())
            .unwrap();
    // The bins partition the test split, and the histogram's shares sum to one.
    let samples = m["angle"]["samples"].as_u64().unwrap();
    let binned: u64 = m["angle"]["mae_by_distance"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["count"].as_u64().unwrap())
        .sum();
    assert_eq!(binned, samples);
    let shares: f64 = m["angle"]["error_histogram"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["value"].as_f64().unwrap())
        .sum();
    assert!((shares - 1.0).abs() < 1e-9, "{shares}");
    let confusion: u64 = m["gender"]["confusion"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_u64().unwrap()))
        .sum();
    assert_eq!(confusion, m["gender"]["samples"].as_u64().unwrap());
    let mae = m["angle"]["mae_deg"].as_f64().unwrap();
    assert!((0.0..=180.0).contains(&mae));

    // A recorded scenario: each person tracked by instance id, measured when they return 20 points.
    let recording = tmp.path().join("quickstart.mcap");
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/quickstart.toml");
    ok(&bodyscan()
        .arg("run")
        .arg(scene)
        .arg("-o")
        .arg(&recording)
        .arg("--quiet")
        .output()
        .unwrap());
    let sweeps =
        bodyscan_export::read_people_sweeps(&recording, bodyscan_export::Background::Skip).unwrap();
    let sweeps = &sweeps["hdl32e"];
    let mut expected = 0;
    for sweep in sweeps {
        for person in &sweep.labels.people {
            let points = sweep.points.get(&person.id).map_or(0, |p| p.len());
            assert_eq!(points, person.num_points as usize, "person {}", person.id);
            expected += usize::from(points >= 20);
        }
    }
    let tracked = tmp.path().join("tracked");
    let said = ok(&bodyscan()
        .arg("eval")
        .arg(&recording)
        .arg("--angle-model")
        .arg(&angle)
        .arg("--gender-model")
        .arg(&gender)
        .arg("-o")
        .arg(&tracked)
        .output()
        .unwrap());
    assert!(said.contains("sequential"), "{said}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tracked.join("metrics.json")).unwrap())
            .unwrap();
    assert_eq!(m["sweeps"].as_u64().unwrap() as usize, sweeps.len());
    assert_eq!(
        m["angle"]["measurements"].as_u64().unwrap() as usize,
        expected
    );
    for key in ["instantaneous_by_distance", "sequential_by_distance"] {
        let n: u64 = m["angle"][key]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b["count"].as_u64().unwrap())
            .sum();
        assert_eq!(n as usize, expected, "{key}");
    }
    assert!((0.0..=180.0).contains(&m["angle"]["sequential_mae_deg"].as_f64().unwrap()));
    for f in [
        "summary.md",
        "angle_mae_vs_distance.png",
        "angle_error_histogram.png",
        "gender_accuracy_vs_distance.png",
        "gender_confusion.png",
    ] {
        assert!(tracked.join(f).is_file(), "{f} missing");
    }

    // A model of the other kind is refused by name.
    let e = failed(
        &bodyscan()
            .arg("eval")
            .arg(&data)
            .arg("--angle-model")
            .arg(&gender)
            .arg("-o")
            .arg(tmp.path().join("wrong"))
            .output()
            .unwrap(),
    );
    assert!(e.contains("seed001_gender model"), "{e}");
}

#[test]
fn train_and_eval_refuse_bad_requests_with_the_fix() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("m.safetensors");
    let e = failed(&train(tmp.path(), "seed001_height", &model, 1));
    assert!(e.contains("seed001_angle"), "{e}");
    let e = failed(&train(tmp.path(), "seed001_angle", &model, 1));
    assert!(
        e.contains("manifest.json") && e.contains("dataset verify"),
        "{e}"
    );
    for rate in ["0", "-0.001", "NaN"] {
        let e = failed(
            &bodyscan()
                .args(["train", "--estimator", "seed001_gender"])
                .arg(format!("--learning-rate={rate}"))
                .arg(tmp.path())
                .arg("-o")
                .arg(&model)
                .output()
                .unwrap(),
        );
        assert!(
            e.contains("--learning-rate") && e.contains("0.001"),
            "{rate}: {e}"
        );
    }
    let e = failed(
        &bodyscan()
            .arg("eval")
            .arg(tmp.path())
            .arg("-o")
            .arg(tmp.path().join("r"))
            .output()
            .unwrap(),
    );
    assert!(e.contains("--angle-model"), "{e}");
    // No font for the plots: said before any work, with the fix.
    let e = failed(
        &bodyscan()
            .arg("eval")
            .arg(tmp.path())
            .arg("--angle-model")
            .arg(&model)
            .arg("-o")
            .arg(tmp.path().join("r"))
            .env("BODYSCAN_FONT", tmp.path().join("no-such-font.ttf"))
            .output()
            .unwrap(),
    );
    assert!(
        e.contains("BODYSCAN_FONT") && e.contains("fonts-dejavu-core"),
        "{e}"
    );
    assert!(!model.exists() && !tmp.path().join("r").exists());
}
