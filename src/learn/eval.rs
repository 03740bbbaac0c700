//! `bodyscan eval`: seed 001's CNNs run on a training set's test identities (people no model saw), scored
//! against the labels, written as a report folder: `metrics.json`, `summary.md` and PNG plots.
//!
//! Distance bins are 1 m of ground distance (the label's `ground_distance_m`), body-angle bins 30°; a bin
//! lists its sample count, and one with no sample is left out.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde::Serialize;

use bodyscan_estimators::seed001::{angle_error_rad, Seed001Cnn, Seed001Target};

use super::{input_spec, load_dataset, target_value, LoadedDataset};
use crate::plot::{bar_chart, confusion_matrix, line_chart, Bar, Line, PALETTE};

/// What `bodyscan eval` was asked.
pub struct EvalRequest {
    /// A dataset folder, or a recorded scenario (`.mcap`, see [`super::recording_eval`]).
    pub input: PathBuf,
    /// The split to score (normally `test`).
    pub split: String,
    /// The body-angle model, if any.
    pub angle_model: Option<PathBuf>,
    /// The gender model, if any.
    pub gender_model: Option<PathBuf>,
    /// The report folder.
    pub output: PathBuf,
    /// The sequential filters' constants (recordings only).
    pub filters: FilterSettings,
}

/// Constants of seed 001's sequential filters (§4.3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FilterSettings {
    /// Kalman process noise Q per sweep, rad².
    pub angle_q: f32,
    /// Kalman measurement noise R, rad².
    pub angle_r: f32,
    /// Bayes filter's pull back to 0.5 per sweep.
    pub gender_alpha: f32,
}

impl Default for FilterSettings {
    /// The paper's grid-searched values: Q = 0.04, R = 1, α = 0.01.
    fn default() -> Self {
        FilterSettings {
            angle_q: 0.04,
            angle_r: 1.0,
            gender_alpha: 0.01,
        }
    }
}

/// One bin of a binned metric.
#[derive(Clone, Debug, Serialize)]
pub struct BinMetric {
    /// Lower edge (metres or degrees).
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Samples in the bin.
    pub count: usize,
    /// The metric over them (MAE in degrees, or accuracy in [0, 1]).
    pub value: f64,
}

/// The body-angle figures.
#[derive(Clone, Debug, Serialize)]
pub struct AngleMetrics {
    /// The model file.
    pub model: String,
    /// Samples scored.
    pub samples: usize,
    /// Mean absolute error, degrees.
    pub mae_deg: f64,
    /// Median absolute error, degrees.
    pub median_abs_error_deg: f64,
    /// MAE per 1 m of ground distance.
    pub mae_by_distance: Vec<BinMetric>,
    /// Share of samples per 10° of signed error (estimate − truth, wrapped to (−180°, 180°]).
    pub error_histogram: Vec<BinMetric>,
}

/// The gender figures.
#[derive(Clone, Debug, Serialize)]
pub struct GenderMetrics {
    /// The model file.
    pub model: String,
    /// Samples scored.
    pub samples: usize,
    /// Share of samples whose more probable sex is the true one.
    pub accuracy: f64,
    /// Accuracy per 1 m of ground distance.
    pub accuracy_by_distance: Vec<BinMetric>,
    /// Accuracy per 30° of body angle.
    pub accuracy_by_body_angle: Vec<BinMetric>,
    /// Accuracy per age group ([`AGE_EDGES_YEARS`]): children's bodies carry fewer cues of sex.
    pub accuracy_by_age: Vec<BinMetric>,
    /// Accuracy per 1 m of ground distance of the adults (18 years and over) alone.
    pub adult_accuracy_by_distance: Vec<BinMetric>,
    /// Accuracy from 1 to 5 m ([`CLOSE_RANGE_M`]), where the paper finds its best: everyone, then adults.
    pub close_range: [BinMetric; 2],
    /// `confusion[truth][estimate]`, 0 = female, 1 = male.
    pub confusion: [[u64; 2]; 2],
}

/// Edges of the age groups gender accuracy is also broken down by, years: children (the `civilian`
/// population's 4–17-year-olds) first, then adults in four groups.
pub const AGE_EDGES_YEARS: [f64; 6] = [0.0, 18.0, 30.0, 45.0, 60.0, 120.0];

/// The ground distances, metres, of [`GenderMetrics::close_range`]: seed 001's Fig. 8 is best between 1
/// and 2 m and above 0.8 out to 5 m.
pub const CLOSE_RANGE_M: (f64, f64) = (1.0, 5.0);

/// `metrics.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Metrics {
    /// The dataset folder.
    pub dataset: String,
    /// Its spec's SHA-256.
    pub spec_sha256: String,
    /// The split scored.
    pub split: String,
    /// Its identities.
    pub identities: usize,
    /// Body angle, when a model was given.
    pub angle: Option<AngleMetrics>,
    /// Gender, when a model was given.
    pub gender: Option<GenderMetrics>,
}

/// What `eval` measured: on a dataset's split, or on a recording.
pub enum Evaluation {
    /// A dataset's split.
    Dataset(Metrics),
    /// A recorded scenario, with sequential estimates.
    Recording(super::recording_eval::RecordingMetrics),
}

/// Runs the models on a dataset's split or a recording and writes the report.
pub fn eval(request: &EvalRequest) -> anyhow::Result<Evaluation> {
    if request.angle_model.is_none() && request.gender_model.is_none() {
        bail!("nothing to evaluate: give --angle-model and/or --gender-model");
    }
    crate::plot::check_font()?;
    if request.input.is_file() {
        return super::recording_eval::eval_recording(request).map(Evaluation::Recording);
    }
    eval_dataset(request).map(Evaluation::Dataset)
}

/// A model of `want`'s kind that reads `spec`'s images, or why not.
pub(super) fn load_model(
    path: &Path,
    want: Seed001Target,
    spec: &bodyscan_estimators::seed001::DepthImageSpec,
) -> anyhow::Result<Seed001Cnn> {
    let cnn = Seed001Cnn::load(path)?;
    if cnn.card().target != want {
        bail!(
            "{}: a {} model, not a {} one",
            path.display(),
            cnn.card().target.estimator_name(),
            want.estimator_name()
        );
    }
    if *spec != cnn.card().input {
        bail!(
            "{}: the model reads another depth image than the input's",
            path.display()
        );
    }
    Ok(cnn)
}

fn eval_dataset(request: &EvalRequest) -> anyhow::Result<Metrics> {
    let data = load_dataset(&request.input)?;
    let spec = input_spec(&data)?;
    let samples: Vec<_> = data
        .samples
        .iter()
        .filter(|s| request.split == "all" || s.label.split == request.split)
        .collect();
    if samples.is_empty() {
        bail!(
            "{}: no sample in split `{}` (the splits are train, val and test)",
            request.input.display(),
            request.split
        );
    }
    let mut identities: Vec<u32> = samples.iter().map(|s| s.label.identity).collect();
    identities.sort_unstable();
    identities.dedup();
    let images: Vec<f32> = samples
        .iter()
        .flat_map(|s| {
            s.depth_image
                .as_ref()
                .map(|d| d.2.as_slice())
                .unwrap_or(&[])
        })
        .copied()
        .collect();
    std::fs::create_dir_all(&request.output)
        .with_context(|| format!("cannot make {}", request.output.display()))?;

    let distance = |i: usize| f64::from(samples[i].label.ground_distance_m);
    let body_angle_deg = |i: usize| f64::from(samples[i].label.body_angle_rad.to_degrees());

    let angle = match &request.angle_model {
        None => None,
        Some(path) => {
            let cnn = load_model(path, Seed001Target::BodyAngle, &spec)?;
            let estimates = cnn.predict(&images)?;
            let errors: Vec<f64> = estimates
                .iter()
                .zip(&samples)
                .map(|(&e, s)| {
                    f64::from(
                        angle_error_rad(e, target_value(Seed001Target::BodyAngle, &s.label))
                            .to_degrees(),
                    )
                })
                .collect();
            let abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
            let mut sorted = abs.clone();
            sorted.sort_by(f64::total_cmp);
            Some(AngleMetrics {
                model: path.display().to_string(),
                samples: abs.len(),
                mae_deg: mean(&abs),
                median_abs_error_deg: sorted[sorted.len() / 2],
                mae_by_distance: binned(abs.len(), 1.0, distance, |i| abs[i]),
                error_histogram: histogram(&errors, -180.0, 180.0, 10.0),
            })
        }
    };
    let gender = match &request.gender_model {
        None => None,
        Some(path) => {
            let cnn = load_model(path, Seed001Target::Sex, &spec)?;
            let p_male = cnn.predict(&images)?;
            let mut confusion = [[0u64; 2]; 2];
            let correct: Vec<f64> = p_male
                .iter()
                .zip(&samples)
                .map(|(&p, s)| {
                    let truth = usize::from(s.label.sex == "male");
                    let estimate = usize::from(p >= 0.5);
                    confusion[truth][estimate] += 1;
                    f64::from(u8::from(truth == estimate))
                })
                .collect();
            let adult = |i: usize| samples[i].label.age_years >= AGE_EDGES_YEARS[1] as f32;
            let near = |i: usize| (CLOSE_RANGE_M.0..CLOSE_RANGE_M.1).contains(&distance(i));
            let adults: Vec<usize> = (0..samples.len()).filter(|&i| adult(i)).collect();
            let close: Vec<usize> = (0..samples.len()).filter(|&i| near(i)).collect();
            let close_adults: Vec<usize> = adults.iter().copied().filter(|&i| near(i)).collect();
            Some(GenderMetrics {
                model: path.display().to_string(),
                samples: correct.len(),
                accuracy: mean(&correct),
                accuracy_by_distance: binned(correct.len(), 1.0, distance, |i| correct[i]),
                accuracy_by_body_angle: binned(correct.len(), 30.0, body_angle_deg, |i| correct[i]),
                accuracy_by_age: binned_at(
                    &AGE_EDGES_YEARS,
                    correct.len(),
                    |i| f64::from(samples[i].label.age_years),
                    |i| correct[i],
                ),
                adult_accuracy_by_distance: binned(
                    adults.len(),
                    1.0,
                    |k| distance(adults[k]),
                    |k| correct[adults[k]],
                ),
                close_range: [&close[..], &close_adults[..]].map(|group| BinMetric {
                    lo: CLOSE_RANGE_M.0,
                    hi: CLOSE_RANGE_M.1,
                    count: group.len(),
                    value: mean(&group.iter().map(|&i| correct[i]).collect::<Vec<_>>()),
                }),
                confusion,
            })
        }
    };
    let metrics = Metrics {
        dataset: request.input.display().to_string(),
        spec_sha256: data.manifest.spec_sha256.clone(),
        split: request.split.clone(),
        identities: identities.len(),
        angle,
        gender,
    };
    write_report(&request.output, &metrics, &data)?;
    Ok(metrics)
}

pub(super) fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Mean of `value(i)` over the samples, in bins of `width` of `key(i)` (bins start at multiples of
/// `width`); empty bins are left out.
pub(super) fn binned(
    n: usize,
    width: f64,
    key: impl Fn(usize) -> f64,
    value: impl Fn(usize) -> f64,
) -> Vec<BinMetric> {
    let mut bins: std::collections::BTreeMap<i64, (usize, f64)> = Default::default();
    for i in 0..n {
        let b = (key(i) / width).floor() as i64;
        let e = bins.entry(b).or_default();
        e.0 += 1;
        e.1 += value(i);
    }
    bins.into_iter()
        .map(|(b, (count, sum))| BinMetric {
            lo: b as f64 * width,
            hi: (b + 1) as f64 * width,
            count,
            value: sum / count as f64,
        })
        .collect()
}

/// Mean of `value(i)` over the samples, in the bins between consecutive `edges` (ascending; a key
/// outside them joins the nearest end bin); empty bins are left out.
pub(super) fn binned_at(
    edges: &[f64],
    n: usize,
    key: impl Fn(usize) -> f64,
    value: impl Fn(usize) -> f64,
) -> Vec<BinMetric> {
    let bins = edges.len().saturating_sub(1);
    let mut sums = vec![(0usize, 0.0f64); bins];
    for i in 0..n {
        let k = key(i);
        let b = edges[1..bins].partition_point(|&e| e <= k);
        sums[b].0 += 1;
        sums[b].1 += value(i);
    }
    sums.into_iter()
        .enumerate()
        .filter(|(_, (count, _))| *count > 0)
        .map(|(b, (count, sum))| BinMetric {
            lo: edges[b],
            hi: edges[b + 1],
            count,
            value: sum / count as f64,
        })
        .collect()
}

/// Share of `values` per bin of `width` over `[lo, hi)`, every bin listed.
pub(super) fn histogram(values: &[f64], lo: f64, hi: f64, width: f64) -> Vec<BinMetric> {
    let bins = ((hi - lo) / width).round() as usize;
    let mut counts = vec![0usize; bins];
    for &v in values {
        let b = (((v - lo) / width).floor() as i64).clamp(0, bins as i64 - 1) as usize;
        counts[b] += 1;
    }
    counts
        .into_iter()
        .enumerate()
        .map(|(b, count)| BinMetric {
            lo: lo + b as f64 * width,
            hi: lo + (b + 1) as f64 * width,
            count,
            value: count as f64 / values.len().max(1) as f64,
        })
        .collect()
}

fn table(md: &mut String, key: &str, metric: &str, bins: &[BinMetric], digits: usize) {
    let _ = writeln!(md, "| {key} | samples | {metric} |\n|---|---:|---:|");
    for b in bins {
        let _ = writeln!(
            md,
            "| {} – {} | {} | {:.*} |",
            b.lo, b.hi, b.count, digits, b.value
        );
    }
    md.push('\n');
}

/// Binned metrics as lines through their bins' centres, one line per `(legend, bins)`, in palette order.
pub(super) fn binned_chart(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    lines: &[(&str, &[BinMetric])],
    y_range: (f64, f64),
) -> anyhow::Result<()> {
    let lines: Vec<Line> = lines
        .iter()
        .zip(PALETTE.iter().cycle())
        .map(|(&(name, bins), &color)| Line {
            name: name.to_string(),
            points: bins
                .iter()
                .map(|b| (0.5 * (b.lo + b.hi), b.value))
                .collect(),
            color,
            markers: true,
        })
        .collect();
    line_chart(path, title, axes, &lines, Some(y_range))
}

/// A histogram of signed body-angle errors: one bar per bin, its share of the samples.
pub(super) fn error_histogram_chart(
    path: &Path,
    title: &str,
    y_label: &str,
    bins: &[BinMetric],
) -> anyhow::Result<()> {
    let bars: Vec<Bar> = bins
        .iter()
        .map(|b| Bar {
            lo: b.lo,
            hi: b.hi,
            value: b.value,
        })
        .collect();
    bar_chart(path, title, ("error (degrees)", y_label), &bars, None)
}

/// Legend of the per-sample line.
const INSTANTANEOUS: &str = "instantaneous (one sample)";

fn write_report(dir: &Path, m: &Metrics, data: &LoadedDataset) -> anyhow::Result<()> {
    let json_path = dir.join("metrics.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(m)? + "\n")
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Seed 001 estimators on {} (`{}` split)\n\n{} identities no model was trained or validated on; \
         dataset spec SHA-256 `{}`, {} samples in all. Distances are ground distances; \"the paper\" is seed \
         001 (Sensors 2020), measured on real people in a shopping mall.\n",
        m.dataset,
        m.split,
        m.identities,
        m.spec_sha256,
        data.manifest.samples
    );
    if let Some(a) = &m.angle {
        let _ = writeln!(
            md,
            "## Body angle\n\nModel `{}`, {} samples: **MAE {:.1}°** (median {:.1}°). The paper: 33.5° \
             overall (trained on simulated + lab data, tested on real people).\n\n\
             ![MAE versus distance](angle_mae_vs_distance.png)\n![Error histogram](angle_error_histogram.png)\n",
            a.model, a.samples, a.mae_deg, a.median_abs_error_deg
        );
        table(&mut md, "distance (m)", "MAE (°)", &a.mae_by_distance, 1);
        error_histogram_chart(
            &dir.join("angle_error_histogram.png"),
            "Body-angle error (estimate − truth)",
            "share of samples",
            &a.error_histogram,
        )?;
        binned_chart(
            &dir.join("angle_mae_vs_distance.png"),
            "Body-angle MAE versus distance",
            ("ground distance (m, bin centre)", "MAE (degrees)"),
            &[(INSTANTANEOUS, &a.mae_by_distance)],
            (0.0, 100.0),
        )?;
    }
    if let Some(g) = &m.gender {
        let _ = writeln!(
            md,
            "## Gender\n\nModel `{}`, {} samples: **accuracy {:.3}**; from {} to {} m {:.3} ({} samples), \
             adults (18 and over) alone {:.3} ({} samples). The paper: 0.86 at 1–2 m, trained on real \
             people; trained on its 110 simulated bodies it \"did not result in a good accuracy\".\n\n\
             ![Accuracy versus distance](gender_accuracy_vs_distance.png)\n\
             ![Accuracy versus body angle](gender_accuracy_vs_body_angle.png)\n\
             ![Confusion matrix](gender_confusion.png)\n\n\
             | truth \\ estimate | female | male |\n|---|---:|---:|\n| female | {} | {} |\n| male | {} | {} |\n",
            g.model,
            g.samples,
            g.accuracy,
            g.close_range[0].lo,
            g.close_range[0].hi,
            g.close_range[0].value,
            g.close_range[0].count,
            g.close_range[1].value,
            g.close_range[1].count,
            g.confusion[0][0],
            g.confusion[0][1],
            g.confusion[1][0],
            g.confusion[1][1]
        );
        table(
            &mut md,
            "distance (m)",
            "accuracy",
            &g.accuracy_by_distance,
            3,
        );
        table(
            &mut md,
            "body angle (°)",
            "accuracy",
            &g.accuracy_by_body_angle,
            3,
        );
        table(&mut md, "age (years)", "accuracy", &g.accuracy_by_age, 3);
        table(
            &mut md,
            "distance (m), adults",
            "accuracy",
            &g.adult_accuracy_by_distance,
            3,
        );
        binned_chart(
            &dir.join("gender_accuracy_vs_distance.png"),
            "Gender accuracy versus distance",
            ("ground distance (m, bin centre)", "accuracy"),
            &[
                ("everyone", &g.accuracy_by_distance),
                ("adults (18 and over)", &g.adult_accuracy_by_distance),
            ],
            (0.0, 1.0),
        )?;
        binned_chart(
            &dir.join("gender_accuracy_vs_body_angle.png"),
            "Gender accuracy versus body angle (0 = facing the sensor)",
            ("body angle (degrees, bin centre)", "accuracy"),
            &[(INSTANTANEOUS, &g.accuracy_by_body_angle)],
            (0.0, 1.0),
        )?;
        confusion_matrix(
            &dir.join("gender_confusion.png"),
            "Gender: confusion matrix",
            ["female", "male"],
            g.confusion,
        )?;
    }
    let md_path = dir.join("summary.md");
    std::fs::write(&md_path, md).with_context(|| format!("cannot write {}", md_path.display()))
}

/// Creates a report folder and writes its `metrics.json` (pretty-printed).
pub(crate) fn write_metrics(dir: &Path, metrics: &impl Serialize) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let json = dir.join("metrics.json");
    std::fs::write(&json, serde_json::to_string_pretty(metrics)?)
        .with_context(|| format!("cannot write {}", json.display()))
}

/// Writes a report folder's `summary.md`.
pub(crate) fn write_summary(dir: &Path, markdown: &str) -> anyhow::Result<()> {
    let path = dir.join("summary.md");
    std::fs::write(&path, markdown).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::binned_at;

    #[test]
    fn edge_bins_take_their_lower_edge_and_the_ends_take_what_lies_outside() {
        let keys = [5.0, 18.0, 29.9, 200.0, -1.0, 17.99];
        let values = [1.0, 0.0, 1.0, 1.0, 0.0, 0.0];
        let edges = [0.0, 18.0, 30.0, 45.0, 60.0];
        let bins = binned_at(&edges, keys.len(), |i| keys[i], |i| values[i]);
        let got: Vec<(f64, f64, usize, f64)> = bins
            .iter()
            .map(|b| (b.lo, b.hi, b.count, b.value))
            .collect();
        // 30–45 holds nothing and is left out; 200 joins the last bin, −1 the first.
        assert_eq!(
            got,
            [
                (0.0, 18.0, 3, 1.0 / 3.0),
                (18.0, 30.0, 2, 0.5),
                (45.0, 60.0, 1, 1.0)
            ]
        );
    }
}
