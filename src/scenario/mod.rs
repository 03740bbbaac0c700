//! Scenario files: what a run simulates, as TOML. This module reads them into their keys ([`load`]);
//! `setup::resolve` builds the world and sensors from them and checks each value where it is used.
//!
//! Every problem is reported with the file, line and column and the key path, and all problems of a file
//! are reported at once. `--set key.path=value` overrides are applied before reading, so they are checked
//! exactly like the file.

mod locate;
pub mod names;
mod problems;
mod spec;

use std::path::{Path, PathBuf};

pub use locate::KeyPath;
pub use names::Names;
pub use problems::{Problem, Problems};
pub use spec::*;

use locate::{line_column, span_of, Segment};

/// A scenario (or dataset spec) that cannot be run, with every problem found and where it is.
#[derive(Debug)]
pub struct ScenarioError {
    /// What the file is, as messages name it ("scenario", "dataset spec").
    pub kind: &'static str,
    /// The file.
    pub file: PathBuf,
    /// Rendered problems, one line each: `file:line:col: key: message`.
    pub lines: Vec<String>,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.lines.len();
        writeln!(
            f,
            "{} {} has {n} problem{}:",
            self.kind,
            self.file.display(),
            if n == 1 { "" } else { "s" }
        )?;
        for line in &self.lines {
            writeln!(f, "  {line}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ScenarioError {}

/// An override from the command line: `key.path=value`.
#[derive(Clone, Debug)]
pub struct Override {
    /// The path it sets.
    pub path: KeyPath,
    /// The value as TOML.
    pub value: toml_edit::Value,
    /// As the user typed it.
    pub text: String,
}

impl Override {
    /// Parses `key.path=value`; the value is TOML (`20`, `true`, `"x"`, `[1, 2]`), else taken as a string.
    pub fn parse(text: &str) -> Result<Override, String> {
        let (key, value) = text.split_once('=').ok_or_else(|| {
            format!(
                "--set {text}: expected key.path=value, e.g. --set sensors[0].rate_hz=20 (a scenario) \
                 or --set bodies.identities=5000 (a dataset spec)"
            )
        })?;
        let path = KeyPath::parse(key.trim()).ok_or_else(|| {
            format!("--set {text}: `{key}` is not a key path (use names and [index], e.g. people[0].stature_m)")
        })?;
        let raw = value.trim();
        let value = raw
            .parse::<toml_edit::Value>()
            .unwrap_or_else(|_| toml_edit::Value::from(raw));
        Ok(Override {
            path,
            value,
            text: text.to_string(),
        })
    }
}

/// What kind of TOML file is read: how messages name it and where such files live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileKind {
    /// As messages name it: "scenario", "dataset spec".
    pub name: &'static str,
    /// Where such files are kept, for a missing file's hint.
    pub folder: &'static str,
}

impl FileKind {
    /// A scenario (`scenes/`).
    pub const SCENARIO: FileKind = FileKind {
        name: "scenario",
        folder: "scenes/",
    };
}

/// A scenario read from a file.
pub type LoadedScenario = Loaded<Scenario>;

/// A TOML file read into its keys `T` (a [`Scenario`], a dataset spec); values are checked where they are
/// used (`setup::resolve` for a scenario).
#[derive(Clone, Debug)]
pub struct Loaded<T> {
    /// What the file is.
    pub kind: FileKind,
    /// The file.
    pub file: PathBuf,
    /// Folder that relative asset paths are resolved against (the file's folder).
    pub base_dir: PathBuf,
    /// The scenario as run (file + overrides), as TOML text; recorded into the output.
    pub effective_toml: String,
    /// The file's keys.
    pub spec: T,
    /// The file's text, to locate problems in.
    text: String,
    /// The overrides applied, to name problems under them as such.
    overrides: Vec<Override>,
}

impl<T> Loaded<T> {
    /// `problems` with their places: `file:line:col: key: message: fix`, or `--set …` for an override.
    pub fn error(&self, problems: &[Problem]) -> ScenarioError {
        let original = toml_edit::ImDocument::parse(self.text.clone()).ok();
        ScenarioError {
            kind: self.kind.name,
            file: self.file.clone(),
            lines: problems
                .iter()
                .map(|p| {
                    render(
                        &self.file,
                        &self.text,
                        original.as_ref(),
                        &self.overrides,
                        p,
                    )
                })
                .collect(),
        }
    }
}

/// One problem as a line: under the override that set its key, else at its place in the file.
fn render(
    file: &Path,
    text: &str,
    original: Option<&toml_edit::ImDocument<String>>,
    overrides: &[Override],
    p: &Problem,
) -> String {
    // The last override of a key is the one whose value stands.
    if let Some(o) = overrides.iter().rev().find(|o| p.path.starts_with(&o.path)) {
        return format!("--set {}: `{}`: {p}", o.text, p.path);
    }
    let (line, col) = original
        .and_then(|doc| span_of(doc, &p.path))
        .map_or((1, 1), |s| line_column(text, s.start));
    if p.path.0.is_empty() {
        format!("{}:{line}:{col}: {p}", file.display())
    } else {
        format!("{}:{line}:{col}: `{}`: {p}", file.display(), p.path)
    }
}

/// A parser's message on one line (toml's span several: "invalid string\nexpected `\"`").
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Reads `file`, applies `overrides` (and `seed` if given), and reads the keys into a [`Scenario`]; an
/// unknown key or a wrong type is an error here, values are checked by `setup::resolve`.
pub fn load(
    file: &Path,
    overrides: &[Override],
    seed: Option<u64>,
) -> Result<LoadedScenario, ScenarioError> {
    load_as(FileKind::SCENARIO, file, overrides, seed)
}

/// [`load`] for any kind of file whose keys are `T` (unknown keys and wrong types are errors, located).
pub fn load_as<T: serde::de::DeserializeOwned>(
    kind: FileKind,
    file: &Path,
    overrides: &[Override],
    seed: Option<u64>,
) -> Result<Loaded<T>, ScenarioError> {
    let fail = |lines: Vec<String>| ScenarioError {
        kind: kind.name,
        file: file.to_path_buf(),
        lines,
    };
    let bytes = std::fs::read(file).map_err(|e| {
        let hint = if e.kind() == std::io::ErrorKind::NotFound {
            format!(
                " (check the path; {} files live in {})",
                kind.name, kind.folder
            )
        } else {
            String::new()
        };
        fail(vec![format!(
            "{}: cannot read the {} file: {e}{hint}",
            file.display(),
            kind.name
        )])
    })?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let bad = e.as_bytes()[valid];
        // The prefix up to the first bad byte is valid UTF-8, so it can be counted in lines and columns.
        let prefix = String::from_utf8_lossy(&e.as_bytes()[..valid]);
        let (line, col) = line_column(&prefix, valid);
        fail(vec![format!(
            "{}:{line}:{col}: byte 0x{bad:02x} is not UTF-8 text: save the {} as UTF-8",
            file.display(),
            kind.name
        )])
    })?;
    let original = toml_edit::ImDocument::parse(text.clone()).map_err(|e| {
        let (line, col) = e.span().map_or((1, 1), |s| line_column(&text, s.start));
        fail(vec![format!(
            "{}:{line}:{col}: not valid TOML: {}",
            file.display(),
            one_line(e.message())
        )])
    })?;

    let mut overrides = overrides.to_vec();
    if let Some(seed) = seed {
        overrides.push(Override {
            path: KeyPath(vec![Segment::Key("seed".into())]),
            value: toml_edit::Value::from(seed as i64),
            text: format!("seed={seed} (from --seed)"),
        });
    }
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
        fail(vec![format!(
            "{}: {}",
            file.display(),
            one_line(e.message())
        )])
    })?;
    let mut problems = Vec::new();
    for o in &overrides {
        if let Err(message) = apply_override(&mut doc, o) {
            problems.push(format!("--set {}: {message}", o.text));
        }
    }
    if !problems.is_empty() {
        return Err(fail(problems));
    }
    let effective_toml = doc.to_string();

    let spec: T = match serde_path_to_error::deserialize(toml::Deserializer::new(&effective_toml)) {
        Ok(s) => s,
        Err(e) => {
            let mut path = KeyPath(
                e.path()
                    .iter()
                    .filter_map(|s| match s {
                        serde_path_to_error::Segment::Seq { index } => Some(Segment::Index(*index)),
                        serde_path_to_error::Segment::Map { key } => {
                            Some(Segment::Key(key.clone()))
                        }
                        _ => None,
                    })
                    .collect(),
            );
            let message = e.inner().message().trim().to_string();
            // For an unknown key serde reports the table it is in; point at the key itself.
            if let Some(name) = message
                .strip_prefix("unknown field `")
                .and_then(|rest| rest.split('`').next())
            {
                if !path
                    .0
                    .last()
                    .is_some_and(|s| *s == Segment::Key(name.to_string()))
                {
                    path = path.key(name);
                }
            }
            let fix = if message.starts_with("unknown field") {
                format!(
                    "check the spelling; the {} reference is in README.md",
                    kind.name
                )
            } else {
                String::new()
            };
            let problem = Problem::new(path, message, fix);
            return Err(fail(vec![render(
                file,
                &text,
                Some(&original),
                &overrides,
                &problem,
            )]));
        }
    };

    let base_dir = file
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    Ok(Loaded {
        kind,
        file: file.to_path_buf(),
        base_dir,
        effective_toml,
        spec,
        text,
        overrides,
    })
}

/// Sets `o.path` in `doc`, creating tables on the way; indices must exist.
fn apply_override(doc: &mut toml_edit::DocumentMut, o: &Override) -> Result<(), String> {
    use toml_edit::{Item, Value};
    let segments = &o.path.0;
    let mut item: &mut Item = doc.as_item_mut();
    for (i, segment) in segments.iter().enumerate() {
        let last = i + 1 == segments.len();
        let here = KeyPath(segments[..i].to_vec());
        item = match segment {
            Segment::Key(k) => {
                if item.is_none() {
                    *item = Item::Table(toml_edit::Table::new());
                }
                let table = item
                    .as_table_like_mut()
                    .ok_or_else(|| format!("`{here}` is not a table, so it has no key `{k}`"))?;
                if last {
                    table.insert(k, Item::Value(o.value.clone()));
                    return Ok(());
                }
                if table.get(k).is_none() {
                    table.insert(k, Item::Table(toml_edit::Table::new()));
                }
                table
                    .get_mut(k)
                    .ok_or_else(|| format!("cannot set `{k}`"))?
            }
            Segment::Index(n) => match item {
                Item::ArrayOfTables(a) => {
                    let len = a.len();
                    let t = a.get_mut(*n).ok_or_else(|| {
                        format!("`{here}` has {len} entries, so [{n}] does not exist")
                    })?;
                    if last {
                        return Err(
                            "a whole table cannot be replaced by --set; set its keys".into()
                        );
                    }
                    // Continue inside the table through a temporary Item view.
                    return set_in_table(t, &segments[i + 1..], o);
                }
                Item::Value(Value::Array(a)) => {
                    let len = a.len();
                    if *n >= len {
                        return Err(format!(
                            "`{here}` has {len} entries, so [{n}] does not exist"
                        ));
                    }
                    if last {
                        a.replace(*n, o.value.clone());
                        return Ok(());
                    }
                    return Err("only the last step of a path may index into a value array".into());
                }
                _ => return Err(format!("`{here}` is not an array")),
            },
        };
    }
    Ok(())
}

/// The rest of an override inside a table of an array of tables.
fn set_in_table(
    table: &mut toml_edit::Table,
    rest: &[Segment],
    o: &Override,
) -> Result<(), String> {
    let mut doc = toml_edit::DocumentMut::from(std::mem::take(table));
    let inner = Override {
        path: KeyPath(rest.to_vec()),
        value: o.value.clone(),
        text: o.text.clone(),
    };
    let result = apply_override(&mut doc, &inner);
    *table = doc.as_table().clone();
    result
}
