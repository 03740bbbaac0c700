//! The crate layering (assets and human at the bottom, human ← sim ← sensors ← export ← CLI, estimators
//! alone), ARCHITECTURE.md's crate table and the one-glam rule, checked from the manifests and the lock file.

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
        // The human model reads a wheel it is given, checked against the one pin in assets.
        ("human", &["bodyscan-assets"], NONE),
        // The world poses people; its MakeHuman ray test fetches the wheel through assets.
        ("sim", &["bodyscan-human"], &["bodyscan-assets"]),
        // Seed 002's pan head is steered by the hip tracker: the tracker is part of that device.
        (
            "sensors",
            &["bodyscan-estimators", "bodyscan-human", "bodyscan-sim"],
            NONE,
        ),
        // Writers: each sensor product becomes its records here.
        (
            "export",
            &["bodyscan-human", "bodyscan-sensors", "bodyscan-sim"],
            NONE,
        ),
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

/// ARCHITECTURE.md's crate table: `| \`name\` | \`folder/\` | what it is | bodyscan deps (short names) |`.
fn architecture_crates() -> Vec<(String, String, Vec<String>)> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("ARCHITECTURE.md");
    let text = std::fs::read_to_string(path).unwrap();
    let section = text
        .split("\n## Crates")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("ARCHITECTURE.md has a `## Crates` section");
    section
        .lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            let unquote = |c: &str| c.trim_matches('`').trim_end_matches('/').to_string();
            let deps = match cells.last().copied() {
                Some("—") | None => Vec::new(),
                Some(c) => {
                    let mut deps: Vec<String> =
                        c.split(',').map(|d| d.trim().to_string()).collect();
                    deps.sort();
                    deps
                }
            };
            (unquote(cells[0]), unquote(cells[1]), deps)
        })
        .collect()
}

#[test]
fn architecture_lists_every_crate_with_its_dependencies() {
    let mut rows = architecture_crates();
    rows.sort();
    // Every workspace member and the CLI package, with the bodyscan crates its code depends on.
    let root = manifest(".");
    let mut expected: Vec<(String, String, Vec<String>)> = root["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap())
        .chain(["."])
        .map(|dir| {
            let name = manifest(dir)["package"]["name"]
                .as_str()
                .unwrap()
                .to_string();
            let deps = bodyscan_deps(dir)
                .iter()
                .map(|d| d.trim_start_matches("bodyscan-").to_string())
                .collect();
            let folder = if dir == "." { "src" } else { dir };
            (name, folder.to_string(), deps)
        })
        .collect();
    expected.sort();
    // The CLI depends on everything; the table says so in one word.
    for row in rows.iter_mut().chain(expected.iter_mut()) {
        if row.0 == "bodyscan" {
            row.2 = vec!["all".to_string()];
        }
    }
    assert_eq!(
        rows, expected,
        "ARCHITECTURE.md's crate table is out of date"
    );
}

#[test]
fn one_glam_in_the_lock_file() {
    // rapier3d pins glam 0.33 and obvhs would pull 0.34; two glams mean two incompatible Vec3 types.
    // nalgebra (under rapier3d) offers conversions to several glams behind optional features
    // (`convert-glam030` …); Cargo locks every optional dependency whether enabled or not, so those
    // versions appear in the lock file without being built. Every other package must use the one 0.33.
    let lock: toml::Table =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock"))
            .unwrap()
            .parse()
            .unwrap();
    let packages = lock["package"].as_array().unwrap();
    let glams: Vec<String> = packages
        .iter()
        .filter(|p| p["name"].as_str() == Some("glam"))
        .map(|p| p["version"].as_str().unwrap().to_string())
        .collect();
    let used: std::collections::BTreeSet<String> = packages
        .iter()
        .filter(|p| p["name"].as_str() != Some("nalgebra"))
        .flat_map(|p| {
            p.get("dependencies")
                .and_then(|d| d.as_array())
                .into_iter()
                .flatten()
                .filter_map(|d| d.as_str())
                .filter(|d| *d == "glam" || d.starts_with("glam "))
                .map(|d| {
                    // "glam" alone when the lock holds one version, else "glam VERSION".
                    d.strip_prefix("glam ").map_or_else(
                        || glams.first().cloned().unwrap_or_default(),
                        str::to_string,
                    )
                })
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(used.len(), 1, "packages depend on several glam versions: {used:?}; run `cargo update -p glam@<newer> --precise 0.33.12`");
    let only = used.iter().next().unwrap();
    assert!(only.starts_with("0.33."), "glam {only}");
    let extra: Vec<&String> = glams.iter().filter(|v| !used.contains(*v)).collect();
    assert!(
        extra
            .iter()
            .all(|v| ["0.30.", "0.31.", "0.32."].iter().any(|p| v.starts_with(p))),
        "glam versions no package but nalgebra names: {extra:?}"
    );
}
