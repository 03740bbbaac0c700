//! The crate layering of DESIGN.md (sim ← sensors ← export ← CLI) and the one-glam rule, checked from the
//! manifests and the lock file.

use std::path::PathBuf;

fn manifest(crate_dir: &str) -> toml::Table {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(crate_dir)
        .join("Cargo.toml");
    std::fs::read_to_string(&path).unwrap().parse().unwrap()
}

/// The bodyscan crates a crate depends on (normal, dev and build dependencies alike).
fn bodyscan_deps(crate_dir: &str) -> Vec<String> {
    let m = manifest(crate_dir);
    let mut deps: Vec<String> = ["dependencies", "dev-dependencies", "build-dependencies"]
        .iter()
        .filter_map(|k| m.get(*k).and_then(|v| v.as_table()))
        .flat_map(|t| t.keys().cloned())
        .filter(|k| k.starts_with("bodyscan"))
        .collect();
    deps.sort();
    deps.dedup();
    deps
}

#[test]
fn crates_depend_only_downwards() {
    assert_eq!(bodyscan_deps("sim"), vec!["bodyscan-human"]);
    assert_eq!(bodyscan_deps("sensors"), vec!["bodyscan-human", "bodyscan-sim"]);
    for dep in bodyscan_deps("export") {
        assert!(
            ["bodyscan-human", "bodyscan-sim", "bodyscan-sensors"].contains(&dep.as_str()),
            "export depends on {dep}"
        );
    }
    // Estimators see data, not the simulator: no bodyscan crate at all.
    assert_eq!(bodyscan_deps("estimators"), Vec::<String>::new());
    // Nothing depends on the CLI package.
    for dir in ["sim", "sensors", "export", "estimators"] {
        assert!(
            !bodyscan_deps(dir).contains(&"bodyscan".to_string()),
            "{dir} depends on the CLI"
        );
    }
}

#[test]
fn one_glam_in_the_lock_file() {
    // rapier3d pins glam 0.33 and obvhs would pull 0.34; two glams mean two incompatible Vec3 types.
    let lock: toml::Table =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock"))
            .unwrap()
            .parse()
            .unwrap();
    let glams: Vec<String> = lock["package"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["name"].as_str() == Some("glam"))
        .map(|p| p["version"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(glams.len(), 1, "Cargo.lock holds several glam versions: {glams:?}; run `cargo update -p glam@<newer> --precise 0.33.12`");
    assert!(glams[0].starts_with("0.33."), "glam {}", glams[0]);
}
