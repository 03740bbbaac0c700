//! The crate layering (assets and human at the bottom, human ← sim ← sensors ← export ← CLI, estimators
//! alone) and the one-glam rule, checked from the manifests and the lock file.

use std::path::PathBuf;

fn manifest(crate_dir: &str) -> toml::Table {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(crate_dir)
        .join("Cargo.toml");
    std::fs::read_to_string(&path).unwrap().parse().unwrap()
}

/// The bodyscan crates a crate depends on in the manifest tables `kinds` (`dependencies`,
/// `dev-dependencies`, `build-dependencies`), sorted.
fn bodyscan_deps_of(crate_dir: &str, kinds: &[&str]) -> Vec<String> {
    let m = manifest(crate_dir);
    let mut deps: Vec<String> = kinds
        .iter()
        .filter_map(|k| m.get(*k).and_then(|v| v.as_table()))
        .flat_map(|t| t.keys().cloned())
        .filter(|k| k.starts_with("bodyscan"))
        .collect();
    deps.sort();
    deps.dedup();
    deps
}

/// The bodyscan crates a crate's code depends on (normal and build dependencies).
fn bodyscan_deps(crate_dir: &str) -> Vec<String> {
    bodyscan_deps_of(crate_dir, &["dependencies", "build-dependencies"])
}

/// The bodyscan crates only a crate's tests depend on.
fn bodyscan_dev_deps(crate_dir: &str) -> Vec<String> {
    bodyscan_deps_of(crate_dir, &["dev-dependencies"])
}

const NONE: &[&str] = &[];

#[test]
fn crates_depend_only_downwards() {
    // (crate folder, its bodyscan dependencies, the ones its tests add)
    let layers: [(&str, &[&str], &[&str]); 6] = [
        // Where data files come from: files, not bodies.
        ("assets", NONE, NONE),
        // The human model reads a wheel it is given; its tests fetch one through assets.
        ("human", NONE, &["bodyscan-assets"]),
        // The world poses people; its MakeHuman ray test fetches the wheel through assets.
        ("sim", &["bodyscan-human"], &["bodyscan-assets"]),
        ("sensors", &["bodyscan-human", "bodyscan-sim"], NONE),
        // Writers: of the sensors they need only the data types sim and human define.
        ("export", &["bodyscan-human", "bodyscan-sim"], NONE),
        // Estimators see data, not the simulator: no bodyscan crate at all.
        ("estimators", NONE, NONE),
    ];
    for (dir, deps, dev_deps) in layers {
        assert_eq!(bodyscan_deps(dir), deps, "{dir}'s bodyscan dependencies");
        assert_eq!(
            bodyscan_dev_deps(dir),
            dev_deps,
            "{dir}'s bodyscan dev-dependencies"
        );
        // Nothing depends on the CLI package.
        let all = [bodyscan_deps(dir), bodyscan_dev_deps(dir)].concat();
        assert!(
            !all.contains(&"bodyscan".to_string()),
            "{dir} depends on the CLI"
        );
    }
    // Every workspace member is listed above (a new crate gets its place in the layering).
    let root = manifest(".");
    let mut members: Vec<&str> = root["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .collect();
    members.sort();
    let mut listed: Vec<&str> = layers.iter().map(|(dir, _, _)| *dir).collect();
    listed.sort();
    assert_eq!(members, listed);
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
