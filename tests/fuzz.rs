//! Structure-aware fuzzing of `bodyscan run` and `bodyscan generate`: the shipped scenes and the CI
//! dataset spec, mutated value by value, key by key and byte by byte, must give either a complete output
//! (an MCAP file; a dataset folder with its manifest) or a located error — never a panic, never an
//! unlocated error, never a file or `.partial` left behind by a failed run.
//!
//! `cargo test --release --test fuzz` runs for `BODYSCAN_FUZZ_SECONDS` (default 60) from the seed
//! `BODYSCAN_FUZZ_SEED` (default 1) and prints what it tried, by kind of mutation and outcome. For a long
//! run: `BODYSCAN_FUZZ_SECONDS=3600 BODYSCAN_FUZZ_SEED=7 cargo test --release --test fuzz -- --nocapture`.
//! A failure prints the mutated scenario, to be kept as a regression test.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use toml_edit::{DocumentMut, Item, Value};

/// Longest simulated time a mutated scenario runs (unless the mutation is of `duration_s` itself): the
/// point is the input handling, not the casting.
const DURATION_CAP_S: f64 = 0.15;
/// A run that takes longer than this is stopped and counted as slow (not as a failure).
const RUN_TIMEOUT: Duration = Duration::from_secs(30);
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Every value's place in a document: a key path of table keys and array indices.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

fn leaves(item: &Item, path: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    match item {
        Item::Table(t) => {
            for (k, v) in t.iter() {
                path.push(Step::Key(k.to_string()));
                leaves(v, path, out);
                path.pop();
            }
        }
        Item::ArrayOfTables(a) => {
            for (i, t) in a.iter().enumerate() {
                path.push(Step::Index(i));
                for (k, v) in t.iter() {
                    path.push(Step::Key(k.to_string()));
                    leaves(v, path, out);
                    path.pop();
                }
                path.pop();
            }
        }
        Item::Value(v) => value_leaves(v, path, out),
        Item::None => {}
    }
}

fn value_leaves(v: &Value, path: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(path.clone());
    match v {
        Value::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                path.push(Step::Index(i));
                value_leaves(e, path, out);
                path.pop();
            }
        }
        Value::InlineTable(t) => {
            for (k, e) in t.iter() {
                path.push(Step::Key(k.to_string()));
                value_leaves(e, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

/// The value at `path`, if it is a value (not a table).
fn value_at<'a>(item: &'a mut Item, path: &[Step]) -> Option<&'a mut Value> {
    let Some((step, rest)) = path.split_first() else {
        return item.as_value_mut();
    };
    match (item, step) {
        (Item::Table(t), Step::Key(k)) => value_at(t.get_mut(k)?, rest),
        (Item::ArrayOfTables(a), Step::Index(i)) => {
            let t = a.get_mut(*i)?;
            let (Step::Key(k), rest) = rest.split_first()? else {
                return None;
            };
            value_at(t.get_mut(k)?, rest)
        }
        (Item::Value(v), _) => inner_value(v, path.iter()),
        _ => None,
    }
}

fn inner_value<'a, 'p>(
    mut v: &'a mut Value,
    steps: impl Iterator<Item = &'p Step>,
) -> Option<&'a mut Value> {
    for step in steps {
        v = match (v, step) {
            (Value::Array(a), Step::Index(i)) => a.get_mut(*i)?,
            (Value::InlineTable(t), Step::Key(k)) => t.get_mut(k)?,
            _ => return None,
        };
    }
    Some(v)
}

fn path_text(path: &[Step]) -> String {
    path.iter()
        .map(|s| match s {
            Step::Key(k) => format!(".{k}"),
            Step::Index(i) => format!("[{i}]"),
        })
        .collect::<String>()
        .trim_start_matches('.')
        .to_string()
}

/// One mutation of a scene's text, its kind and what it did.
fn mutate(text: &str, rng: &mut StdRng) -> (String, &'static str, String) {
    let mut doc: DocumentMut = text.parse().expect("shipped scenes parse");
    if let Some(d) = doc.get("duration_s").and_then(|d| d.as_float()) {
        doc["duration_s"] = toml_edit::value(d.min(DURATION_CAP_S));
    }
    let mut paths = Vec::new();
    leaves(doc.as_item(), &mut Vec::new(), &mut paths);
    let kind = *[
        "number",
        "number",
        "number",
        "type",
        "delete",
        "duplicate",
        "truncate",
        "bytes",
    ]
    .choose(rng)
    .unwrap_or(&"number");
    match kind {
        "number" | "type" => {
            let Some(path) = paths.choose(rng) else {
                return (doc.to_string(), kind, String::new());
            };
            let replacement: Value = if kind == "number" {
                let n: f64 = *[
                    -1.0,
                    0.0,
                    1.0,
                    1e12,
                    -1e12,
                    1e-12,
                    f64::NAN,
                    f64::INFINITY,
                    -0.5,
                ]
                .choose(rng)
                .unwrap_or(&0.0);
                if rng.random_bool(0.3) && n.is_finite() && n.fract() == 0.0 {
                    Value::from(n as i64)
                } else {
                    Value::from(n)
                }
            } else {
                match rng.random_range(0..5) {
                    0 => Value::from("x"),
                    1 => Value::from(true),
                    2 => Value::Array(toml_edit::Array::new()),
                    3 => "[[1, 2], [3]]".parse().unwrap_or(Value::from(0)),
                    _ => "{ a = 1 }".parse().unwrap_or(Value::from(0)),
                }
            };
            let what = format!("{} = {replacement}", path_text(path));
            if let Some(v) = value_at(doc.as_item_mut(), path) {
                *v = replacement;
            }
            (doc.to_string(), kind, what)
        }
        "delete" => {
            // Delete a top-level key or a key of a table or of an array-of-tables entry.
            let Some(path) = paths.choose(rng) else {
                return (doc.to_string(), kind, String::new());
            };
            let text = doc.to_string();
            let key = match path.last() {
                Some(Step::Key(k)) => k.clone(),
                _ => return (text, kind, String::new()),
            };
            // Line-based: drop the first line that assigns this key (structure kept elsewhere).
            let prefix = format!("{key} =");
            let mut dropped = false;
            let lines: Vec<&str> = text
                .lines()
                .filter(|l| {
                    if !dropped && l.trim_start().starts_with(&prefix) {
                        dropped = true;
                        false
                    } else {
                        true
                    }
                })
                .collect();
            (lines.join("\n"), kind, format!("the first `{key} =` line"))
        }
        "duplicate" => {
            // Repeat an array-of-tables entry (a second sensor, person, camera of the same name).
            let text = doc.to_string();
            let headers: Vec<usize> = text.match_indices("\n[[").map(|(i, _)| i + 1).collect();
            let Some(&start) = headers.choose(rng) else {
                return (text, kind, String::new());
            };
            let end = text[start + 2..]
                .find("\n[")
                .map_or(text.len(), |e| start + 2 + e + 1);
            let block = &text[start..end];
            let what = format!("the entry at byte {start}");
            (format!("{text}\n{block}"), kind, what)
        }
        "truncate" => {
            let text = doc.to_string();
            let cut = rng.random_range(0..=text.len());
            let cut = (0..=cut)
                .rev()
                .find(|&c| text.is_char_boundary(c))
                .unwrap_or(0);
            (text[..cut].to_string(), kind, format!("at byte {cut}"))
        }
        _ => {
            let mut bytes = doc.to_string().into_bytes();
            for _ in 0..rng.random_range(1..4) {
                let at = rng.random_range(0..=bytes.len());
                bytes.insert(at, rng.random());
            }
            (
                String::from_utf8_lossy(&bytes).into_owned(),
                kind,
                "random bytes".into(),
            )
        }
    }
}

/// How one run ended.
#[derive(Debug, PartialEq, Eq, PartialOrd, Ord, Clone, Copy)]
enum Outcome {
    /// Exit 0 with a complete MCAP file.
    Complete,
    /// Exit 1 with every problem located (file:line:column, or the `--set` that made it).
    LocatedError,
    /// Stopped after [`RUN_TIMEOUT`].
    Slow,
}

/// Runs `command` with stdout discarded until it exits or [`RUN_TIMEOUT`] passes: its status and stderr,
/// or `None` if it was stopped as too slow.
fn run_bounded(
    command: &mut Command,
) -> Result<Option<(std::process::ExitStatus, String)>, String> {
    let mut child = command
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start bodyscan: {e}"))?;
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
            break status;
        }
        if started.elapsed() > RUN_TIMEOUT {
            child.kill().ok();
            child.wait().ok();
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read as _;
        e.read_to_string(&mut stderr).ok();
    }
    Ok(Some((status, stderr)))
}

/// A failed run's message: every problem line names its place (`file:line:col:`, or the file itself when
/// it cannot be read).
fn located_error(file: &Path, stderr: &str) -> Result<Outcome, String> {
    let name = file
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let located = stderr.lines().skip(1).all(|l| {
        let l = l.trim();
        l.is_empty() || l.contains(&format!("{name}:")) || l.starts_with("--set")
    }) && stderr.contains(name);
    if located {
        Ok(Outcome::LocatedError)
    } else {
        Err(format!("an unlocated error:\n{stderr}"))
    }
}

/// Runs `scenario`; `Err` says what was wrong.
fn check_run(scenario: &Path, out: &Path) -> Result<Outcome, String> {
    let Some((status, stderr)) = run_bounded(
        Command::new(env!("CARGO_BIN_EXE_bodyscan"))
            .args(["run", scenario.to_str().unwrap_or_default(), "-o"])
            .arg(out)
            .arg("--quiet"),
    )?
    else {
        return Ok(Outcome::Slow);
    };
    let partial = out.with_extension("mcap.partial");
    match status.code() {
        Some(0) => {
            let bytes = std::fs::read(out).map_err(|e| format!("exit 0 but no file: {e}"))?;
            let complete = bytes.len() >= 2 * MCAP_MAGIC.len()
                && bytes.starts_with(MCAP_MAGIC)
                && bytes.ends_with(MCAP_MAGIC);
            if !complete || partial.exists() {
                return Err("exit 0 with an incomplete file".into());
            }
            Ok(Outcome::Complete)
        }
        Some(1) => {
            if stderr.contains("panicked") {
                return Err(format!("a panic reported as an error:\n{stderr}"));
            }
            if out.exists() || partial.exists() || out.with_extension("coco.json").exists() {
                return Err(format!("a failed run left a file behind:\n{stderr}"));
            }
            located_error(scenario, &stderr)
        }
        code => Err(format!("exit {code:?} (a panic or a signal):\n{stderr}")),
    }
}

#[test]
fn mutated_scenes_give_a_complete_file_or_a_located_error() {
    let budget = Duration::from_secs(env_u64("BODYSCAN_FUZZ_SECONDS", 60));
    let mut rng = StdRng::seed_from_u64(env_u64("BODYSCAN_FUZZ_SEED", 1));
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(repo().join("scenes"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenes.sort();
    let texts: Vec<(String, String)> = scenes
        .iter()
        .map(|p| {
            let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
            (stem, std::fs::read_to_string(p).unwrap())
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let mut tally: BTreeMap<(&str, Outcome), u64> = BTreeMap::new();
    let mut failures = Vec::new();
    let started = Instant::now();
    while started.elapsed() < budget && failures.is_empty() {
        let Some((stem, text)) = texts.choose(&mut rng) else {
            break;
        };
        let (mutated, kind, what) = mutate(text, &mut rng);
        let scenario = dir.path().join(format!("{stem}_mutated.toml"));
        std::fs::write(&scenario, &mutated).unwrap();
        let out = dir.path().join("out.mcap");
        match check_run(&scenario, &out) {
            Ok(outcome) => *tally.entry((kind, outcome)).or_default() += 1,
            Err(why) => failures.push(format!(
                "{stem} ({kind}: {what}): {why}\n--- scenario ---\n{mutated}"
            )),
        }
        for leftover in [
            out.clone(),
            out.with_extension("mcap.partial"),
            out.with_extension("coco.json"),
        ] {
            std::fs::remove_file(leftover).ok();
        }
    }
    let total: u64 = tally.values().sum();
    println!(
        "{total} mutated scenarios in {:.0} s:",
        started.elapsed().as_secs_f64()
    );
    for ((kind, outcome), n) in &tally {
        println!("  {kind:<9} {outcome:?}: {n}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert!(total > 0);
}

/// Runs `bodyscan generate spec` (at most 40 samples); `Err` says what was wrong. A complete run leaves
/// a manifest naming every shard; a failed one no shard file (the folder may hold the spec it was given).
fn check_generate(spec: &Path, out: &Path) -> Result<Outcome, String> {
    let Some((status, stderr)) = run_bounded(
        Command::new(env!("CARGO_BIN_EXE_bodyscan"))
            .args(["generate", spec.to_str().unwrap_or_default(), "-o"])
            .arg(out)
            .args(["--samples", "40", "--quiet"]),
    )?
    else {
        return Ok(Outcome::Slow);
    };
    let names: Vec<String> = std::fs::read_dir(out)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    match status.code() {
        Some(0) => {
            let manifest = std::fs::read_to_string(out.join("manifest.json"))
                .map_err(|e| format!("exit 0 but no manifest: {e}"))?;
            let shards = names.iter().filter(|n| n.ends_with(".mcap")).count();
            if names.iter().any(|n| n.ends_with(".partial")) || shards == 0 {
                return Err(format!("exit 0 with shards {names:?}"));
            }
            if !manifest.contains("\"shards\"") {
                return Err("a manifest without shards".into());
            }
            Ok(Outcome::Complete)
        }
        Some(1) => {
            if stderr.contains("panicked") {
                return Err(format!("a panic reported as an error:\n{stderr}"));
            }
            if names
                .iter()
                .any(|n| n.starts_with("shard-") || n == "manifest.json")
            {
                return Err(format!("a failed run left {names:?}:\n{stderr}"));
            }
            located_error(spec, &stderr)
        }
        code => Err(format!("exit {code:?} (a panic or a signal):\n{stderr}")),
    }
}

#[test]
fn mutated_dataset_specs_give_a_complete_set_or_a_located_error() {
    // A third of the scene fuzzing's budget.
    let budget = Duration::from_secs(env_u64("BODYSCAN_FUZZ_SECONDS", 60) / 3);
    let mut rng = StdRng::seed_from_u64(env_u64("BODYSCAN_FUZZ_SEED", 1));
    let text = std::fs::read_to_string(repo().join("datasets/ci_small.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut tally: BTreeMap<(&str, Outcome), u64> = BTreeMap::new();
    let mut failures = Vec::new();
    let started = Instant::now();
    while started.elapsed() < budget && failures.is_empty() {
        let (mutated, kind, what) = mutate(&text, &mut rng);
        let spec = dir.path().join("ci_small_mutated.toml");
        std::fs::write(&spec, &mutated).unwrap();
        let out = dir.path().join("set");
        match check_generate(&spec, &out) {
            Ok(outcome) => *tally.entry((kind, outcome)).or_default() += 1,
            Err(why) => failures.push(format!("({kind}: {what}): {why}\n--- spec ---\n{mutated}")),
        }
        std::fs::remove_dir_all(&out).ok();
    }
    let total: u64 = tally.values().sum();
    println!(
        "{total} mutated dataset specs in {:.0} s:",
        started.elapsed().as_secs_f64()
    );
    for ((kind, outcome), n) in &tally {
        println!("  {kind:<9} {outcome:?}: {n}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert!(total > 0);
}
