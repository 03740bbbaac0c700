//! `bodyscan generate` and `bodyscan dataset verify`: training sets of per-person LiDAR samples.
//!
//! A dataset spec (`datasets/*.toml`, [`spec`]) says what to randomise; [`pool`] draws its identities
//! and builds each body once; sample `i` is drawn from its own stream ([`draw`]) and measured
//! ([`sample`]) in parallel, then written in index order into fixed shard files ([`shards`]), so any
//! sharding (`--shard I/N`, a Slurm job array) and any thread count give the same files, byte for byte.

pub mod draw;
pub mod pool;
pub mod sample;
pub mod shards;
pub mod spec;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use rayon::prelude::*;

use bodyscan_export::{SampleRecord, ShardWriter};

use crate::bodies::BodyFactory;
use crate::scenario::{load_as, KeyPath, Override};
use crate::signals::{self, Stop};
use pool::{identities, BodyPool};
use sample::{Generator, Sample, Scratch};
use shards::{check_shard, manifest, shard_paths, to_json, write_atomically, Counts, ShardEntry};
use spec::{resolve, shard_count, DatasetPlan, DatasetSpec, DATASET_SPEC};

/// Samples made in parallel before they are written in order: large enough to keep every core busy,
/// small enough that a stop request is answered within a fraction of a second.
const BATCH: u64 = 512;

/// Which shards one process makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShardSelection {
    /// This process's number, 0 ≤ `index` < `count`.
    pub index: u64,
    /// Number of processes.
    pub count: u64,
}

impl ShardSelection {
    /// Parses `I/N` (I from 0, as Slurm's `SLURM_ARRAY_TASK_ID` and Kubernetes' `JOB_COMPLETION_INDEX`).
    pub fn parse(text: &str) -> Result<ShardSelection, String> {
        let bad = || {
            format!(
                "--shard {text}: expected I/N with 0 <= I < N, e.g. --shard 0/4 (I counts from 0, as \
                 SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX do)"
            )
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<u64>().map_err(|_| bad())?,
            n.trim().parse::<u64>().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(ShardSelection { index, count })
    }

    /// Whether shard file `shard` is this process's.
    fn takes(&self, shard: u64) -> bool {
        shard % self.count == self.index
    }
}

/// What `bodyscan generate` was asked to do.
pub struct GenerateRequest {
    /// The spec file.
    pub spec: PathBuf,
    /// The dataset folder.
    pub out: PathBuf,
    /// Overrides the spec's sample count.
    pub samples: Option<u64>,
    /// Overrides the spec's seed.
    pub seed: Option<u64>,
    /// Overrides of spec values (`--set bodies.identities=5000`), applied before `samples` and `seed`.
    pub set: Vec<Override>,
    /// Only some shards.
    pub shard: Option<ShardSelection>,
    /// Keep the shards already done.
    pub resume: bool,
    /// No progress bar.
    pub quiet: bool,
    /// MakeHuman asset cache.
    pub cache_dir: Option<PathBuf>,
}

/// What a generation did.
#[derive(Debug, Default)]
pub struct GenerateReport {
    /// Shards written now.
    pub shards_written: u64,
    /// Shards found done and kept.
    pub shards_kept: u64,
    /// Samples written now.
    pub samples: u64,
    /// Rays cast for them.
    pub rays: u64,
    /// Points on their people.
    pub person_points: u64,
    /// Bytes of shard files written.
    pub bytes: u64,
    /// Seconds building the body pool.
    pub pool_s: f64,
    /// Seconds making and writing samples.
    pub samples_s: f64,
    /// The signal that stopped the run early, if any.
    pub stopped_by: Option<i32>,
}

/// The spec of `file` with `--set`, `--samples` and `--seed` (in that order, so the named flags win),
/// checked.
pub fn load_plan(
    file: &Path,
    set: &[Override],
    samples: Option<u64>,
    seed: Option<u64>,
) -> anyhow::Result<(DatasetPlan, String)> {
    let mut overrides = set.to_vec();
    overrides.extend(samples.map(|n| Override {
        path: KeyPath::default().key("samples"),
        value: toml_edit::Value::from(n as i64),
        text: format!("samples={n} (from --samples)"),
    }));
    let loaded = load_as::<DatasetSpec>(DATASET_SPEC, file, &overrides, seed)?;
    let plan = resolve(&loaded).map_err(|problems| loaded.error(&problems))?;
    Ok((plan, loaded.effective_toml))
}

/// Runs `bodyscan generate`.
pub fn generate(request: &GenerateRequest, stop: &Arc<Stop>) -> anyhow::Result<GenerateReport> {
    let (plan, spec_toml) = load_plan(&request.spec, &request.set, request.samples, request.seed)?;
    let dir = &request.out;
    prepare_folder(dir, &spec_toml)?;
    let seed = plan.spec.seed;
    let ids = identities(&plan, seed);
    let count = shard_count(&plan.spec);
    let selection = request
        .shard
        .unwrap_or(ShardSelection { index: 0, count: 1 });
    let mine: Vec<u64> = (0..count).filter(|&s| selection.takes(s)).collect();

    let mut report = GenerateReport::default();
    let mut todo = Vec::new();
    for &s in &mine {
        let (mcap, sidecar) = shard_paths(dir, s);
        let partial = partial_of(&mcap);
        if request.resume {
            match check_shard(dir, s)? {
                Ok(_) => report.shards_kept += 1,
                Err(_) => {
                    for p in [&mcap, &sidecar, &partial] {
                        remove_if_there(p)?;
                    }
                    todo.push(s);
                }
            }
        } else {
            if let Some(p) = [&mcap, &sidecar, &partial].into_iter().find(|p| p.exists()) {
                anyhow::bail!(
                    "{} is already there: continue that dataset with --resume (done shards are kept, \
                     unfinished ones made again), or write to another folder",
                    p.display()
                );
            }
            todo.push(s);
        }
    }

    if !todo.is_empty() {
        let factory = BodyFactory::new(request.cache_dir.as_deref());
        let started = Instant::now();
        let pool = build_pool(&plan, &ids, &factory, request.quiet)?;
        report.pool_s = started.elapsed().as_secs_f64();
        stop.set_unfinished_hint(
            "the same command with --resume makes that shard again and keeps the finished ones",
        );
        if let Err(signal) = stop.begin_writing() {
            report.stopped_by = Some(signal);
            return Ok(report);
        }
        let generator = Generator::new(&plan, seed, &ids, &pool);
        make_shards(
            dir,
            &plan,
            &generator,
            &todo,
            stop,
            request.quiet,
            &mut report,
        )?;
    }

    if request.shard.is_none() && report.stopped_by.is_none() {
        if let Err(problems) = write_manifest(dir, &plan, &spec_toml, &ids)? {
            anyhow::bail!(
                "{} is not complete after generating: {}",
                dir.display(),
                problems.join("; ")
            );
        }
    }
    Ok(report)
}

/// Makes and writes the shards `todo` into `dir` (each with its sidecar), with a progress bar, until done
/// or a signal asks to stop.
///
/// Samples are made a batch at a time on every core while one writer thread packs, compresses and
/// writes the batch before in sample order, finishes each shard (summary, SHA-256, sidecar) and starts
/// the next: writing costs a tenth of making, and done in between it would leave every core but one idle.
pub fn make_shards(
    dir: &Path,
    plan: &DatasetPlan,
    generator: &Generator,
    todo: &[u64],
    stop: &Stop,
    quiet: bool,
    report: &mut GenerateReport,
) -> anyhow::Result<()> {
    let total: u64 = todo.iter().map(|&s| shard_range(&plan.spec, s).1).sum();
    let bar = crate::progress::bar(
        !quiet,
        total,
        "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} samples ({rate} samples/s, {eta} left) {msg}",
    );
    let started = Instant::now();
    let (batches, to_write) = std::sync::mpsc::sync_channel::<Batch>(1);
    let written = std::thread::scope(|scope| {
        let writing = scope.spawn(|| write_batches(dir, to_write, &bar));
        'shards: for &s in todo {
            let (first, n) = shard_range(&plan.spec, s);
            let mut next = first;
            while next < first + n {
                if stop.requested.load(std::sync::atomic::Ordering::SeqCst) {
                    break 'shards;
                }
                let end = (next + BATCH).min(first + n);
                let samples: Vec<Sample> = (next..end)
                    .into_par_iter()
                    .map_init(Scratch::default, |scratch, i| generator.sample(i, scratch))
                    .collect();
                let batch = Batch {
                    shard: s,
                    first_sample: first,
                    last: end == first + n,
                    samples,
                };
                if batches.send(batch).is_err() {
                    // The writer stopped on an error; joining it reports it.
                    break 'shards;
                }
                next = end;
            }
        }
        drop(batches);
        writing
            .join()
            .map_err(|_| anyhow::anyhow!("the shard writer thread panicked"))
    });
    bar.finish_and_clear();
    let written = written??;
    for entry in written.entries {
        report.shards_written += 1;
        report.bytes += entry.bytes;
        report.samples += entry.samples;
    }
    report.rays += written.rays;
    report.person_points += written.person_points;
    report.samples_s = started.elapsed().as_secs_f64();
    report.stopped_by = stop.signal();
    Ok(())
}

/// Samples of one shard, made together, in index order.
struct Batch {
    shard: u64,
    first_sample: u64,
    /// The shard's last batch: finish the file after it.
    last: bool,
    samples: Vec<Sample>,
}

/// What the writer thread wrote: the finished shards' entries (their sidecars written) and the
/// finished shards' rays and points.
#[derive(Default)]
struct Written {
    entries: Vec<ShardEntry>,
    rays: u64,
    person_points: u64,
}

/// The writer thread: batches in, shard files and sidecars out. A shard whose last batch never comes (a
/// signal stopped the makers) is dropped unfinished, which removes its `.partial`.
fn write_batches(
    dir: &Path,
    batches: std::sync::mpsc::Receiver<Batch>,
    bar: &indicatif::ProgressBar,
) -> anyhow::Result<Written> {
    let mut written = Written::default();
    let mut open: Option<(u64, ShardWriter, Counts, u64, u64)> = None;
    for batch in batches {
        if open.as_ref().is_none_or(|(s, ..)| *s != batch.shard) {
            let (mcap, _) = shard_paths(dir, batch.shard);
            bar.set_message(format!("shard {}", batch.shard));
            open = Some((
                batch.shard,
                ShardWriter::create(&mcap)?,
                Counts::default(),
                0,
                0,
            ));
        }
        let Some((s, writer, counts, rays, points)) = open.as_mut() else {
            unreachable!("a shard was opened above");
        };
        for sample in &batch.samples {
            let depth = sample
                .depth_image
                .as_ref()
                .map(|d| (d.width as u32, d.height as u32, d.pixels.as_slice()));
            writer.write(&SampleRecord {
                label: &sample.label,
                points: &sample.points,
                depth_image: depth,
            })?;
            counts.add(&sample.label);
            *rays += u64::from(sample.label.rays);
            *points += u64::from(sample.label.num_points);
        }
        bar.inc(batch.samples.len() as u64);
        if batch.last {
            let s = *s;
            let Some((_, writer, counts, rays, points)) = open.take() else {
                unreachable!("the shard is open");
            };
            let (mcap, sidecar) = shard_paths(dir, s);
            let summary = writer.finish()?;
            let entry = ShardEntry {
                index: s,
                file: mcap
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                first_sample: batch.first_sample,
                samples: summary
                    .messages_per_topic
                    .get(bodyscan_export::SAMPLE_LABELS_TOPIC)
                    .copied()
                    .unwrap_or(0),
                bytes: summary.bytes,
                sha256: shards::sha256_file(&mcap)?,
                counts,
            };
            write_atomically(&sidecar, &to_json(&entry)?)?;
            written.entries.push(entry);
            written.rays += rays;
            written.person_points += points;
        }
    }
    Ok(written)
}

/// Builds the pool with a progress bar.
pub fn build_pool(
    plan: &DatasetPlan,
    ids: &[pool::Identity],
    factory: &BodyFactory,
    quiet: bool,
) -> anyhow::Result<BodyPool> {
    let bar = crate::progress::bar(
        !quiet,
        ids.len() as u64,
        "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} bodies ({rate}/s, {eta} left)",
    );
    let pool = BodyPool::build(plan, ids, factory, || bar.inc(1))?;
    bar.finish_and_clear();
    Ok(pool)
}

/// `(first sample, samples)` of shard `s`.
fn shard_range(spec: &DatasetSpec, s: u64) -> (u64, u64) {
    let first = s * spec.samples_per_shard;
    (first, spec.samples_per_shard.min(spec.samples - first))
}

/// Makes `dir` (or checks it) and writes `spec.toml`; a folder holding another spec's dataset is refused.
fn prepare_folder(dir: &Path, spec_toml: &str) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!(
            "-o {}: not a folder; a dataset is a folder of shard files, e.g. -o data/seed001",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the dataset folder {}", dir.display()))?;
    let spec_path = dir.join("spec.toml");
    match std::fs::read_to_string(&spec_path) {
        Ok(existing) if existing != spec_toml => anyhow::bail!(
            "{} holds a dataset of another spec (its spec.toml differs from this one, or from this \
             --samples/--seed): write to another folder",
            dir.display()
        ),
        Ok(_) => Ok(()),
        Err(_) => write_atomically(&spec_path, spec_toml.as_bytes()),
    }
}

fn partial_of(path: &Path) -> PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(".partial");
    PathBuf::from(p)
}

fn remove_if_there(path: &Path) -> anyhow::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("cannot remove {}", path.display()))
        }
        _ => Ok(()),
    }
}

/// Checks every shard of `dir` and writes the manifest; the problems found otherwise.
fn write_manifest(
    dir: &Path,
    plan: &DatasetPlan,
    spec_toml: &str,
    ids: &[pool::Identity],
) -> anyhow::Result<Result<shards::Manifest, Vec<String>>> {
    let mut entries = Vec::new();
    let mut problems = Vec::new();
    for s in 0..shard_count(&plan.spec) {
        match check_shard(dir, s)? {
            Ok(entry) => {
                let (first, n) = shard_range(&plan.spec, s);
                if entry.first_sample != first || entry.samples != n || entry.index != s {
                    problems.push(format!(
                        "shard {s}'s sidecar says samples {}..{}, the spec makes {first}..{}",
                        entry.first_sample,
                        entry.first_sample + entry.samples,
                        first + n
                    ));
                }
                entries.push(entry);
            }
            Err(problem) => problems.push(problem),
        }
    }
    if !problems.is_empty() {
        return Ok(Err(problems));
    }
    let m = manifest(plan, "spec.toml", spec_toml, ids, entries);
    write_atomically(&dir.join("manifest.json"), &to_json(&m)?)?;
    Ok(Ok(m))
}

/// Runs `bodyscan dataset verify DIR`: every shard there and whole, then the manifest written.
pub fn verify(dir: &Path) -> anyhow::Result<Result<shards::Manifest, Vec<String>>> {
    let spec_path = dir.join("spec.toml");
    if !spec_path.exists() {
        anyhow::bail!(
            "{} has no spec.toml: it is not a dataset folder of `bodyscan generate`",
            dir.display()
        );
    }
    let (plan, spec_toml) = load_plan(&spec_path, &[], None, None)?;
    let ids = identities(&plan, plan.spec.seed);
    write_manifest(dir, &plan, &spec_toml, &ids)
}

/// The exit status of a generation stopped by `signal`, with its message.
pub fn stopped(signal: i32, dir: &Path) -> std::process::ExitCode {
    eprintln!(
        "bodyscan: {} : stopped; the shards finished so far are kept (the one being written was \
         removed): continue with the same command and --resume (-o {})",
        signals::signal_name(signal),
        dir.display()
    );
    std::process::ExitCode::from(signals::exit_status(signal))
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use glam::Vec3;

    use super::*;
    use bodyscan_human::Joint;
    use bodyscan_sim::geometry::wrap_angle;

    /// The CI spec (procedural bodies, every posture, occluders, walls, background, two LiDARs).
    fn ci_plan() -> DatasetPlan {
        let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/ci_small.toml");
        load_plan(&spec, &[], None, None)
            .expect("the CI spec is valid")
            .0
    }

    #[test]
    fn labels_agree_with_the_points_and_the_geometry() {
        let plan = ci_plan();
        let ids = identities(&plan, plan.spec.seed);
        let pool = BodyPool::build(&plan, &ids, &BodyFactory::new(None), || {}).unwrap();
        let generator = Generator::new(&plan, plan.spec.seed, &ids, &pool);
        let mut scratch = Scratch::default();
        let mut seen_occluded = false;
        for i in 0..200 {
            let s = generator.sample(i, &mut scratch);
            let l = &s.label;
            assert_eq!(l.sample, i);
            let on_person: Vec<Vec3> = s
                .points
                .iter()
                .filter(|p| p.instance == 1)
                .map(|p| p.position)
                .collect();
            assert_eq!(on_person.len() as u32, l.num_points, "sample {i}");
            assert_eq!(
                (s.points.len() - on_person.len()) as u32,
                l.num_background_points
            );
            // The floor point is mount_height below the sensor, at the labelled distance and bearing.
            let p = Vec3::from(l.position_m);
            assert!((p.z + l.mount_height_m).abs() < 1e-5);
            assert!((p.truncate().length() - l.ground_distance_m).abs() < 1e-4);
            assert!((p.length() - l.distance_m).abs() < 1e-4);
            assert!(wrap_angle(p.y.atan2(p.x) - l.bearing_rad).abs() < 1e-4);
            // Body angle 0 = facing the sensor: the hips' left-to-right axis turned to forward (z × …)
            // makes the labelled angle with the line of sight back to the sensor.
            let [left, right] = [Joint::LeftHip, Joint::RightHip]
                .map(|j| Vec3::from(l.joints[Joint::ALL.iter().position(|&k| k == j).unwrap()]));
            let forward = (left - right).cross(Vec3::Z).truncate().normalize();
            let to_sensor = (-p).truncate().normalize();
            let angle = to_sensor.angle_to(forward);
            if l.posture != "lying" {
                assert!(
                    wrap_angle(angle - l.body_angle_rad).abs() < 0.15,
                    "sample {i} ({}): hips face {angle:.3} rad from the sensor, label {:.3}",
                    l.posture,
                    l.body_angle_rad
                );
            }
            // Every point on the person lies near their joints, in the sensor frame.
            for q in &on_person {
                let nearest = l
                    .joints
                    .iter()
                    .map(|&j| Vec3::from(j).distance(*q))
                    .fold(f32::INFINITY, f32::min);
                assert!(
                    nearest < 0.45,
                    "sample {i}: a point {nearest:.2} m from every joint"
                );
            }
            assert!((0.0..=1.0).contains(&l.visible_fraction));
            seen_occluded |= l.visible_fraction < 0.9;
            if let Some(d) = &s.depth_image {
                assert_eq!((d.width, d.height), (30, 15));
                assert_eq!(d.pixels.iter().any(|&v| v > 0.0), !on_person.is_empty());
            }
        }
        assert!(seen_occluded, "the CI spec's occluders never hid anyone");
    }

    #[test]
    fn a_sample_is_the_same_whatever_came_before_it() {
        let plan = ci_plan();
        let ids = identities(&plan, plan.spec.seed);
        let pool = BodyPool::build(&plan, &ids, &BodyFactory::new(None), || {}).unwrap();
        let generator = Generator::new(&plan, plan.spec.seed, &ids, &pool);
        let (mut forward, mut backward) = (Scratch::default(), Scratch::default());
        let a: Vec<_> = (0..40).map(|i| generator.sample(i, &mut forward)).collect();
        let b: Vec<_> = (0..40)
            .rev()
            .map(|i| generator.sample(i, &mut backward))
            .collect();
        for (x, y) in a.iter().zip(b.iter().rev()) {
            assert_eq!(x.label, y.label);
            assert_eq!(x.points, y.points);
            assert_eq!(x.depth_image, y.depth_image);
        }
    }

    #[test]
    fn identities_never_share_a_split_and_every_split_has_some() {
        let plan = ci_plan();
        let ids = identities(&plan, plan.spec.seed);
        let mut seen = BTreeSet::new();
        for split in pool::Split::ALL {
            let members: BTreeSet<u32> = ids
                .iter()
                .filter(|i| i.split == split)
                .map(|i| i.index)
                .collect();
            assert!(!members.is_empty(), "{} is empty", split.name());
            assert!(seen.is_disjoint(&members));
            seen.extend(members);
        }
        assert_eq!(seen.len(), ids.len());
        // 40 identities at 0.7 / 0.15 / 0.15.
        let count = |s| ids.iter().filter(|i| i.split == s).count();
        assert_eq!(
            [
                count(pool::Split::Train),
                count(pool::Split::Val),
                count(pool::Split::Test)
            ],
            [28, 6, 6]
        );
    }

    #[test]
    fn shard_selections_parse_from_zero_and_cover_every_shard_once() {
        assert!(ShardSelection::parse("4/4").is_err());
        assert!(ShardSelection::parse("0/0").is_err());
        assert!(ShardSelection::parse("1-4").is_err());
        let all: Vec<ShardSelection> = (0..3)
            .map(|i| ShardSelection::parse(&format!("{i}/3")).unwrap())
            .collect();
        for shard in 0..10 {
            assert_eq!(all.iter().filter(|s| s.takes(shard)).count(), 1);
        }
    }
}
