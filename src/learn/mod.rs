//! `bodyscan train` and `bodyscan eval`: seed 001's CNNs trained on a training set's depth images and scored
//! on its test identities against the labels.

pub mod angles_eval;
pub mod drift_eval;
pub mod eval;
pub mod foot_eval;
pub mod height_eval;
pub mod posture_eval;
pub mod recording_eval;
pub mod tracking_eval;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use serde::Serialize;

use bodyscan_estimators::seed001::{
    DepthImageSpec, Examples, Seed001Cnn, Seed001Target, TrainingEpoch, TrainingOptions,
    TrainingProgress,
};
use bodyscan_export::{read_shard, ShardSample};

use crate::generate::shards::Manifest;
use crate::plot::{line_chart, Line, PALETTE};

/// The estimator names `--estimator` takes.
pub fn parse_estimator(name: &str) -> anyhow::Result<Seed001Target> {
    match name {
        "seed001_angle" => Ok(Seed001Target::BodyAngle),
        "seed001_gender" => Ok(Seed001Target::Sex),
        other => bail!(
            "--estimator {other}: not an estimator; the trainable ones are seed001_angle (body angle) \
             and seed001_gender"
        ),
    }
}

/// A training set read back: its manifest and every sample's label and depth image, in sample order.
pub struct LoadedDataset {
    /// The folder.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// Every sample.
    pub samples: Vec<ShardSample>,
}

/// Reads `dir` (a folder `bodyscan generate` made and finished): the manifest, then every shard it lists.
pub fn load_dataset(dir: &Path) -> anyhow::Result<LoadedDataset> {
    let manifest_path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&manifest_path).with_context(|| {
        format!(
            "cannot read {}: is {} a finished dataset? (`bodyscan dataset verify {}` writes the manifest \
             of a sharded run)",
            manifest_path.display(),
            dir.display(),
            dir.display()
        )
    })?;
    let manifest: Manifest = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a dataset manifest", manifest_path.display()))?;
    let mut samples = Vec::with_capacity(manifest.samples as usize);
    for shard in &manifest.shards {
        samples.extend(read_shard(&dir.join(&shard.file))?);
    }
    if let Some(s) = samples.iter().find(|s| s.depth_image.is_none()) {
        bail!(
            "{}: sample {} has no depth image; seed 001's CNNs read depth images: set `depth_image = true` \
             under [outputs] in the spec and generate again",
            dir.display(),
            s.label.sample
        );
    }
    Ok(LoadedDataset {
        dir: dir.to_path_buf(),
        manifest,
        samples,
    })
}

/// The depth-image geometry of a dataset's images: the default one, checked against every image's size.
pub fn input_spec(data: &LoadedDataset) -> anyhow::Result<DepthImageSpec> {
    let spec = DepthImageSpec::default();
    for s in &data.samples {
        if let Some((w, h, _)) = &s.depth_image {
            if (*w as usize, *h as usize) != (spec.width_px, spec.height_px) {
                bail!(
                    "{}: sample {}'s depth image is {w}×{h}, seed 001's CNNs read {}×{}",
                    data.dir.display(),
                    s.label.sample,
                    spec.width_px,
                    spec.height_px
                );
            }
        }
    }
    Ok(spec)
}

/// The training target of one label: the body angle (radians) or 1 = male / 0 = female.
pub fn target_value(target: Seed001Target, label: &bodyscan_export::SampleLabel) -> f32 {
    match target {
        Seed001Target::BodyAngle => label.body_angle_rad,
        Seed001Target::Sex => f32::from(u8::from(label.sex == "male")),
    }
}

/// The examples of one split.
pub fn examples(
    data: &LoadedDataset,
    split: &str,
    target: Seed001Target,
    spec: &DepthImageSpec,
) -> Examples {
    let mut examples = Examples::new(spec.width_px * spec.height_px);
    for s in data.samples.iter().filter(|s| s.label.split == split) {
        if let Some((_, _, pixels)) = &s.depth_image {
            examples.push(pixels, target_value(target, &s.label));
        }
    }
    examples
}

/// What `bodyscan train` was asked.
pub struct TrainRequest {
    /// Which network.
    pub target: Seed001Target,
    /// The dataset folder.
    pub dataset: PathBuf,
    /// The model file to write (`.safetensors`).
    pub output: PathBuf,
    /// Training options.
    pub options: TrainingOptions,
    /// No progress bar.
    pub quiet: bool,
}

/// What a training run wrote beside the model: `<model>.training.json`.
#[derive(Serialize)]
struct TrainingRecord<'a> {
    estimator: &'a str,
    dataset: String,
    spec_sha256: &'a str,
    train_examples: usize,
    val_examples: usize,
    seed: u64,
    batch_size: usize,
    learning_rate: f64,
    max_epochs: usize,
    patience: usize,
    best_epoch: usize,
    seconds: f64,
    epochs: &'a [TrainingEpoch],
}

/// Trains one network and writes the model, its training record and its training curve.
pub fn train(request: &TrainRequest) -> anyhow::Result<()> {
    // The curves need a font: find out before the training, not after.
    crate::plot::check_font()?;
    let started = Instant::now();
    if let Some(parent) = request
        .output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
    {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot make the folder {}", parent.display()))?;
    }
    let data = load_dataset(&request.dataset)?;
    let spec = input_spec(&data)?;
    let target = request.target;
    let train_set = examples(&data, "train", target, &spec);
    let val_set = examples(&data, "val", target, &spec);
    if train_set.len() < 2 || val_set.is_empty() {
        bail!(
            "{}: {} training and {} validation samples; training needs both splits (spec [splits] train \
             and val above 0, and enough samples)",
            request.dataset.display(),
            train_set.len(),
            val_set.len()
        );
    }
    let name = target.estimator_name();
    eprintln!(
        "{name}: {} training and {} validation samples (other people) from {}",
        train_set.len(),
        val_set.len(),
        request.dataset.display()
    );
    let bar = crate::progress::bar(
        !request.quiet,
        request.options.max_epochs as u64,
        "{spinner} epoch {pos}/{len} [{elapsed_precise}] {msg}",
    );
    let metric = target.metric_name();
    let mut last = String::new();
    let (mut cnn, history) = Seed001Cnn::train(
        target,
        spec,
        &train_set,
        &val_set,
        &request.options,
        |p| match p {
            TrainingProgress::Batch { done, of, loss, .. } => {
                bar.set_message(format!("batch {done}/{of} loss {loss:.4}{last}"))
            }
            TrainingProgress::Epoch(e) => {
                last = format!(
                    " | last epoch: train loss {:.4}, val loss {:.4}, val {metric} {:.3}",
                    e.train_loss, e.val_loss, e.val_metric
                );
                bar.set_position(e.epoch as u64);
            }
        },
    )?;
    bar.finish_and_clear();
    let best = history
        .iter()
        .min_by(|a, b| a.val_loss.total_cmp(&b.val_loss))
        .copied()
        .context("no epoch ran (--epochs 0?)")?;
    let seconds = started.elapsed().as_secs_f64();
    let record = TrainingRecord {
        estimator: name,
        dataset: request.dataset.display().to_string(),
        spec_sha256: &data.manifest.spec_sha256,
        train_examples: train_set.len(),
        val_examples: val_set.len(),
        seed: request.options.seed,
        batch_size: request.options.batch_size,
        learning_rate: request.options.learning_rate,
        max_epochs: request.options.max_epochs,
        patience: request.options.patience,
        best_epoch: best.epoch,
        seconds,
        epochs: &history,
    };
    // The model card carries the provenance but not the timing, so the same run writes the same model.
    let mut provenance = serde_json::to_value(&record)?;
    if let Some(map) = provenance.as_object_mut() {
        map.remove("seconds");
    }
    cnn.set_provenance(provenance);
    cnn.save(&request.output)?;
    let record_path = sibling(&request.output, "training.json");
    std::fs::write(&record_path, serde_json::to_string_pretty(&record)? + "\n")
        .with_context(|| format!("cannot write {}", record_path.display()))?;
    let curve_path = sibling(&request.output, "training.png");
    training_curve(&curve_path, name, metric, &history)?;
    println!(
        "{}: {name} trained in {seconds:.0} s, {} epochs, best epoch {} (val loss {:.4}, val {metric} {:.3}); \
         wrote {} and {}",
        request.output.display(),
        history.len(),
        best.epoch,
        best.val_loss,
        best.val_metric,
        record_path.display(),
        curve_path.display()
    );
    Ok(())
}

/// `models/angle.safetensors` + `training.png` → `models/angle.training.png`.
fn sibling(model: &Path, suffix: &str) -> PathBuf {
    let stem = model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    model.with_file_name(format!("{stem}.{suffix}"))
}

fn training_curve(
    path: &Path,
    name: &str,
    metric: &str,
    history: &[TrainingEpoch],
) -> anyhow::Result<()> {
    let line = |label: &str, color, f: fn(&TrainingEpoch) -> f32| Line {
        name: label.to_string(),
        points: history
            .iter()
            .map(|e| (e.epoch as f64, f64::from(f(e))))
            .collect(),
        color,
        markers: history.len() < 30,
    };
    line_chart(
        path,
        &format!("{name}: loss per epoch"),
        ("epoch", "loss"),
        &[
            line("training loss", PALETTE[0], |e| e.train_loss),
            line("validation loss", PALETTE[1], |e| e.val_loss),
        ],
        None,
    )?;
    let metric_path = path.with_file_name(format!(
        "{}.metric.png",
        path.file_stem()
            .map(|s| s.to_string_lossy())
            .unwrap_or_default()
    ));
    line_chart(
        &metric_path,
        &format!("{name}: validation {metric} per epoch"),
        ("epoch", metric),
        &[line(&format!("validation {metric}"), PALETTE[2], |e| {
            e.val_metric
        })],
        None,
    )
}
