//! A dataset folder on disk: its shard files, each shard's sidecar, and the manifest.
//!
//! ```text
//! DIR/spec.toml            the spec as run (file + --samples/--seed), the same in every shard's process
//! DIR/shard-00000.mcap     samples 0 … samples_per_shard − 1 (written as .partial, renamed when complete)
//! DIR/shard-00000.json     its sidecar: sample range, bytes, SHA-256, counts (written after the rename)
//! DIR/manifest.json        the whole set: spec hash, seed, splits with their identities, shards, counts
//! ```
//!
//! A shard is *done* when its MCAP file and its sidecar are both there and the file's SHA-256 is the
//! sidecar's: `--resume` skips done shards and makes every other one again (a `.partial` is an unfinished
//! one). Nothing in these files depends on the thread count, the machine or the clock.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};

use super::pool::{Identity, Split};
use super::spec::DatasetPlan;

/// Name of the format, in the manifest.
pub const FORMAT: &str = "bodyscan-dataset";
/// Version of the format, in the manifest.
pub const FORMAT_VERSION: u32 = 1;

/// Sample counts of a shard or a whole set, by split, sex, posture and ground distance (1 m bins, keyed
/// `"a-b"` for `[a, b)` metres).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Counts {
    /// By split name.
    pub split: BTreeMap<String, u64>,
    /// By sex.
    pub sex: BTreeMap<String, u64>,
    /// By posture.
    pub posture: BTreeMap<String, u64>,
    /// By ground distance bin.
    pub distance_m: BTreeMap<String, u64>,
}

impl Counts {
    /// Counts one sample.
    pub fn add(&mut self, label: &bodyscan_export::SampleLabel) {
        *self.split.entry(label.split.clone()).or_default() += 1;
        *self.sex.entry(label.sex.clone()).or_default() += 1;
        *self.posture.entry(label.posture.clone()).or_default() += 1;
        let bin = label.ground_distance_m.max(0.0).floor() as u32;
        *self
            .distance_m
            .entry(format!("{bin}-{}", bin + 1))
            .or_default() += 1;
    }

    /// Adds another set of counts.
    pub fn merge(&mut self, other: &Counts) {
        for (mine, theirs) in [
            (&mut self.split, &other.split),
            (&mut self.sex, &other.sex),
            (&mut self.posture, &other.posture),
            (&mut self.distance_m, &other.distance_m),
        ] {
            for (k, v) in theirs {
                *mine.entry(k.clone()).or_default() += v;
            }
        }
    }
}

/// One shard as the sidecar and the manifest list it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
pub struct ShardEntry {
    /// Shard number, from 0.
    pub index: u64,
    /// File name in the dataset folder.
    pub file: String,
    /// Its first sample's index.
    pub first_sample: u64,
    /// Samples in it.
    pub samples: u64,
    /// File size.
    pub bytes: u64,
    /// SHA-256 of the file, lowercase hex.
    pub sha256: String,
    /// Its samples' counts.
    pub counts: Counts,
}

/// One split in the manifest.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
pub struct SplitEntry {
    /// Its identities, in index order.
    pub identities: Vec<u32>,
    /// Its samples.
    pub samples: u64,
}

/// `manifest.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The spec file as given on the command line.
    pub spec_file: String,
    /// SHA-256 of `spec.toml` (the spec as run).
    pub spec_sha256: String,
    /// The seed.
    pub seed: u64,
    /// Samples in the set.
    pub samples: u64,
    /// Samples per shard (the last may hold fewer).
    pub samples_per_shard: u64,
    /// Topic of each stream (`depth_image` null when not written).
    pub topics: BTreeMap<String, Option<String>>,
    /// Joint names in the order of the labels' `joints`.
    pub joint_names: Vec<String>,
    /// Per split: identities and samples.
    pub splits: BTreeMap<String, SplitEntry>,
    /// The shards in order.
    pub shards: Vec<ShardEntry>,
    /// Counts over every shard.
    pub counts: Counts,
}

/// Paths of the files of shard `index` in `dir`: (MCAP, sidecar).
pub fn shard_paths(dir: &Path, index: u64) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("shard-{index:05}.mcap")),
        dir.join(format!("shard-{index:05}.json")),
    )
}

/// SHA-256 of a file, lowercase hex.
pub fn sha256_file(path: &Path) -> anyhow::Result<String> {
    Ok(bodyscan_assets::sha256_hex(path)?)
}

/// Writes `bytes` to `path` through a temporary file renamed into place, so a reader (another shard's
/// process, a killed run's resume) sees the whole file or none.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}

/// Why shard `index` of `dir` is not done, or `Ok(entry)` if it is (file and sidecar there, hash right).
pub fn check_shard(dir: &Path, index: u64) -> anyhow::Result<Result<ShardEntry, String>> {
    let (mcap, sidecar) = shard_paths(dir, index);
    if !mcap.exists() {
        return Ok(Err(format!("{} is missing", mcap.display())));
    }
    let text = match std::fs::read_to_string(&sidecar) {
        Ok(t) => t,
        Err(_) => return Ok(Err(format!("{} is missing", sidecar.display()))),
    };
    let entry: ShardEntry = match serde_json::from_str(&text) {
        Ok(e) => e,
        Err(e) => {
            return Ok(Err(format!(
                "{} is not a shard sidecar: {e}",
                sidecar.display()
            )))
        }
    };
    let sha = sha256_file(&mcap)?;
    if sha != entry.sha256 {
        return Ok(Err(format!(
            "{} has SHA-256 {sha}, its sidecar says {}",
            mcap.display(),
            entry.sha256
        )));
    }
    Ok(Ok(entry))
}

/// The manifest of a complete set, from its shards' entries.
pub fn manifest(
    plan: &DatasetPlan,
    spec_file: &str,
    spec_toml: &str,
    identities: &[Identity],
    shards: Vec<ShardEntry>,
) -> Manifest {
    let mut counts = Counts::default();
    for s in &shards {
        counts.merge(&s.counts);
    }
    let splits = Split::ALL
        .iter()
        .map(|&split| {
            let ids = identities
                .iter()
                .filter(|i| i.split == split)
                .map(|i| i.index)
                .collect();
            let samples = counts.split.get(split.name()).copied().unwrap_or(0);
            (
                split.name().to_string(),
                SplitEntry {
                    identities: ids,
                    samples,
                },
            )
        })
        .collect();
    let topics = [
        ("points", Some(bodyscan_export::SAMPLE_POINTS_TOPIC)),
        ("labels", Some(bodyscan_export::SAMPLE_LABELS_TOPIC)),
        (
            "depth_image",
            plan.spec
                .outputs
                .depth_image
                .then_some(bodyscan_export::SAMPLE_DEPTH_TOPIC),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.map(str::to_string)))
    .collect();
    Manifest {
        format: FORMAT.to_string(),
        format_version: FORMAT_VERSION,
        spec_file: spec_file.to_string(),
        spec_sha256: bodyscan_assets::sha256_hex_of(spec_toml.as_bytes()),
        seed: plan.spec.seed,
        samples: plan.spec.samples,
        samples_per_shard: plan.spec.samples_per_shard,
        topics,
        joint_names: bodyscan_human::Joint::ALL
            .iter()
            .map(|j| j.name().to_string())
            .collect(),
        splits,
        shards,
        counts,
    }
}

/// Pretty JSON with a final newline.
pub fn to_json<T: Serialize>(value: &T) -> anyhow::Result<Vec<u8>> {
    let mut bytes = serde_json::to_vec_pretty(value)?;
    bytes.push(b'\n');
    Ok(bytes)
}
