//! End-to-end tests of `bodyscan generate` and `bodyscan dataset verify`: sharding, resuming, bad specs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bodyscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bodyscan"))
}

fn ci_spec() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("datasets/ci_small.toml")
}

fn generate(out: &Path, extra: &[&str], threads: usize) -> Output {
    generate_from(&ci_spec(), out, extra, threads)
}

/// 300 samples of `spec` into `out` on `threads` threads.
fn generate_from(spec: &Path, out: &Path, extra: &[&str], threads: usize) -> Output {
    bodyscan()
        .arg("generate")
        .arg(spec)
        .arg("-o")
        .arg(out)
        .args([
            "--samples",
            "300",
            "--quiet",
            "--threads",
            &threads.to_string(),
        ])
        .args(extra)
        .output()
        .expect("run bodyscan")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "bodyscan failed ({:?}):\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every file of a folder and its bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn sharded_runs_merged_equal_one_run_bit_for_bit_at_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one");
    let sharded = tmp.path().join("sharded");
    ok(&generate(&one, &[], 1));
    // Three processes, one of them on two threads, into one folder; then the merge step.
    for (i, threads) in [(0, 2), (1, 1), (2, 1)] {
        ok(&generate(
            &sharded,
            &["--shard", &format!("{i}/3")],
            threads,
        ));
    }
    assert!(!sharded.join("manifest.json").exists());
    let v = bodyscan()
        .args(["dataset", "verify"])
        .arg(&sharded)
        .output()
        .unwrap();
    ok(&v);
    let (a, b) = (files(&one), files(&sharded));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the two folders hold different files"
    );
    for (name, bytes) in &a {
        assert!(
            bytes == &b[name],
            "{name} differs between one run and the shards"
        );
    }
    // 300 samples of 100 a shard: three shard files with their sidecars, the spec and the manifest.
    assert_eq!(a.len(), 3 * 2 + 2);
    let manifest: serde_json::Value =
        serde_json::from_slice(&a["manifest.json"]).expect("manifest.json is JSON");
    assert_eq!(manifest["samples"], 300);
    let split_ids = |s: &str| {
        manifest["splits"][s]["identities"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect::<std::collections::BTreeSet<_>>()
    };
    let (train, val, test) = (split_ids("train"), split_ids("val"), split_ids("test"));
    assert!(train.is_disjoint(&val) && train.is_disjoint(&test) && val.is_disjoint(&test));
    let per_split: u64 = ["train", "val", "test"]
        .iter()
        .map(|s| manifest["splits"][s]["samples"].as_u64().unwrap())
        .sum();
    assert_eq!(per_split, 300);
}

#[cfg(unix)]
#[test]
fn a_run_stopped_by_sigterm_resumes_without_losing_or_repeating_a_sample() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    let stopped = tmp.path().join("stopped");
    let args = ["--samples", "1200", "--quiet", "--threads", "1"];
    let full = bodyscan()
        .arg("generate")
        .arg(ci_spec())
        .arg("-o")
        .arg(&whole)
        .args(args)
        .output()
        .unwrap();
    ok(&full);

    let mut child = bodyscan()
        .arg("generate")
        .arg(ci_spec())
        .arg("-o")
        .arg(&stopped)
        .args(args)
        .spawn()
        .unwrap();
    // Stop it once its first shard is done (and before its last is).
    let first = stopped.join("shard-00000.json");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !first.exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let status = child.wait().unwrap();
    let done = stopped.join("manifest.json").exists();
    if !done {
        assert_eq!(status.code(), Some(143), "SIGTERM gives 128 + 15");
        // No half-written shard is left presented as complete, and none as `.partial` either.
        for (name, _) in files(&stopped) {
            assert!(!name.ends_with(".partial"), "{name} left behind");
        }
        // Without --resume the folder is refused, with it the run completes.
        let again = bodyscan()
            .arg("generate")
            .arg(ci_spec())
            .arg("-o")
            .arg(&stopped)
            .args(args)
            .output()
            .unwrap();
        assert!(!again.status.success());
        assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    }
    // A killed run can also leave an unfinished shard and a damaged one: resume redoes both.
    let partial = stopped.join("shard-00005.mcap.partial");
    std::fs::write(&partial, b"cut short").unwrap();
    if stopped.join("shard-00000.mcap").exists() {
        let mut bytes = std::fs::read(stopped.join("shard-00000.mcap")).unwrap();
        bytes[100] ^= 0xff;
        std::fs::write(stopped.join("shard-00000.mcap"), bytes).unwrap();
    }
    let resumed = bodyscan()
        .arg("generate")
        .arg(ci_spec())
        .arg("-o")
        .arg(&stopped)
        .args(args)
        .arg("--resume")
        .output()
        .unwrap();
    ok(&resumed);
    let (a, b) = (files(&whole), files(&stopped));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs after resuming");
    }
}

#[test]
fn verify_names_every_missing_or_damaged_shard() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    ok(&generate(&dir, &["--shard", "0/2"], 2));
    let mut bytes = std::fs::read(dir.join("shard-00000.mcap")).unwrap();
    bytes[64] ^= 1;
    std::fs::write(dir.join("shard-00000.mcap"), bytes).unwrap();
    let v = bodyscan()
        .args(["dataset", "verify"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(v.status.code(), Some(1));
    let err = String::from_utf8_lossy(&v.stderr);
    assert!(err.contains("2 problems"), "{err}");
    assert!(err.contains("shard-00000.mcap has SHA-256"), "{err}");
    assert!(err.contains("shard-00001.mcap is missing"), "{err}");
    assert!(err.contains("--resume"), "{err}");
    assert!(!dir.join("manifest.json").exists());
    let not_a_set = bodyscan()
        .args(["dataset", "verify"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&not_a_set.stderr).contains("no spec.toml"));
}

#[test]
fn bad_specs_are_rejected_with_every_problem_located() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(ci_spec())
        .unwrap()
        .replace("population = \"civilian\"", "population = \"martians\"")
        .replace("train = 0.7", "train = 0.9")
        .replace("lying = 0.1", "flying = 0.1")
        .replace("mount_height_m = [1.0, 1.6]", "mount_height_m = [1.6, 1.0]")
        .replace("\"velodyne_vlp16\"", "\"velodyne_vlp99\"");
    let spec = tmp.path().join("bad.toml");
    std::fs::write(&spec, &text).unwrap();
    let out = tmp.path().join("set");
    let o = bodyscan()
        .arg("generate")
        .arg(&spec)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    for needle in [
        "dataset spec",
        "has 5 problems",
        "`bodies.population`: unknown population `martians`",
        "`splits`: train + val + test = 1.200, not 1",
        "`postures.flying`: unknown posture",
        "`sensor.mount_height_m`: [1.6, 1] runs backwards",
        "`sensor.profiles[1]`",
        "bad.toml:",
    ] {
        assert!(err.contains(needle), "missing {needle:?} in:\n{err}");
    }
    assert!(!out.exists(), "nothing is written for a bad spec");

    let typo = tmp.path().join("typo.toml");
    std::fs::write(&typo, text.replace("[occluders]", "[occluder]")).unwrap();
    let o = bodyscan()
        .arg("generate")
        .arg(&typo)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown field `occluder`"), "{err}");
    assert!(err.contains("typo.toml:"), "{err}");

    let o = bodyscan()
        .arg("generate")
        .arg(ci_spec())
        .args(["-o", "/dev/null/x", "--shard", "3/3"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 <= I < N"));
}

#[test]
fn set_gives_the_files_of_the_spec_edited_to_its_value() {
    let tmp = tempfile::tempdir().unwrap();
    let edited = tmp.path().join("edited.toml");
    let text = std::fs::read_to_string(ci_spec()).unwrap();
    assert!(text.contains("identities = 40\n"));
    std::fs::write(
        &edited,
        text.replace("identities = 40\n", "identities = 25\n"),
    )
    .unwrap();
    let by_file = tmp.path().join("by_file");
    let by_set = tmp.path().join("by_set");
    ok(&generate_from(&edited, &by_file, &[], 2));
    ok(&generate(&by_set, &["--set", "bodies.identities=25"], 2));
    let (a, b) = (files(&by_file), files(&by_set));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(
            bytes == &b[name],
            "{name} differs between --set and the edited spec"
        );
    }
    let spec = String::from_utf8_lossy(&b["spec.toml"]);
    assert!(spec.contains("identities = 25\n"), "{spec}");

    let o = generate(
        &tmp.path().join("bad"),
        &["--set", "bodies.identitis=25"],
        2,
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--set bodies.identitis=25") && err.contains("unknown field `identitis`"),
        "{err}"
    );
}
