//! Seed 002's posture recognition from one vertical scan line (§3.3, Fig. 9–10): the person's points of
//! one scan of the vertical scanner become a 60-bin shape context, and support vector machines tell the
//! five postures apart (standing, sitting on a chair, sitting on the floor, reaching, squatting).
//!
//! - **Clean-up**: a point farther than 300 mm from every other point of the person is noise and dropped
//!   (the paper's rule after its background subtraction).
//! - **Projection** (Fig. 10, left and middle): a vertical scan line lies in one vertical plane through
//!   the pan axis, so its points are laid into that plane: `u` along the line's mean bearing (horizontal,
//!   away from the device), `v` the height above the scanner. `u` is then shifted by the points' mean, so
//!   the person's distance from the device leaves no trace; `v` is not (the paper shifts horizontally
//!   only), so the feature keeps how high the body reaches.
//! - **Shape context** (Fig. 10, right): around the centre `(0, 0)` (the scanner's height, the points'
//!   mean `u`), 5 concentric rings 0.2 m apart by 12 pies of 30° (counter-clockwise from `+u`), 60 bins.
//!   The paper's circles end at 1 m; a point beyond counts in the outermost ring, so feet and a raised
//!   hand still vote. Bin index `ring · 12 + pie`. The counts are divided by the number of points, so
//!   the histogram sums to 1 whatever the distance (a nearer person returns more points).
//! - **Classifier**: one support vector machine per posture against the rest (linfa-svm), the posture
//!   of the largest decision value wins. The paper used libsvm's sigmoid kernel, tanh(γ⟨x, x'⟩ + r);
//!   linfa-svm 0.8 offers only the linear, polynomial and Gaussian kernels, so the Gaussian
//!   exp(−|x − x'|² / ε) is used (the sigmoid kernel is not positive semi-definite either, which is why
//!   libsvm documents it as valid only for some γ, r).
//!
//! Frame: the device's (on the pan axis, not turning; x forward, z up), metres. Training and prediction
//! are deterministic: the SMO solver draws nothing at random and the training set's order is the caller's.

use glam::{Vec2, Vec3};
use linfa::prelude::*;
use linfa_svm::Svm;
use ndarray::{Array1, Array2};

/// The five postures, in the order of Table 1 and of the classifier's classes (their label names).
pub const POSTURES: [&str; 5] = [
    "standing",
    "sitting_chair",
    "sitting_floor",
    "reaching",
    "squatting",
];

/// Rings of the shape context.
pub const RINGS: usize = 5;
/// Pies (angular sectors) of the shape context.
pub const PIES: usize = 12;
/// Bins of the shape context, `RINGS · PIES`.
pub const FEATURE_LEN: usize = RINGS * PIES;

/// One scan line's shape context: 60 shares summing to 1, bin `ring · PIES + pie`.
pub type PostureFeature = [f64; FEATURE_LEN];

/// How the feature is made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeContextSettings {
    /// Width of each ring, metres (the paper's 0.2 m).
    pub ring_width_m: f32,
    /// A point with no other point within this distance is dropped, metres (the paper's 300 mm).
    pub isolation_m: f32,
    /// Fewer points than this (after the clean-up) make no feature: the line only grazed the person.
    pub min_points: usize,
}

impl Default for ShapeContextSettings {
    fn default() -> Self {
        ShapeContextSettings {
            ring_width_m: 0.2,
            isolation_m: 0.3,
            min_points: 10,
        }
    }
}

/// The points with another point within `radius_m` (the paper's noise rule; `O(n²)`, a scan line holds a
/// few hundred points on a person).
pub fn drop_isolated(points: &[Vec3], radius_m: f32) -> Vec<Vec3> {
    let r2 = radius_m * radius_m;
    points
        .iter()
        .enumerate()
        .filter(|&(i, p)| {
            points
                .iter()
                .enumerate()
                .any(|(j, q)| j != i && p.distance_squared(*q) <= r2)
        })
        .map(|(_, p)| *p)
        .collect()
}

/// The scan line's points in its plane, `(u, v)` metres: `u` along the mean bearing, shifted to the
/// points' mean, `v` the height above the scanner. `None` for no points.
pub fn project_to_scan_plane(points: &[Vec3]) -> Option<Vec<Vec2>> {
    if points.is_empty() {
        return None;
    }
    let sum = points
        .iter()
        .fold(Vec2::ZERO, |s, p| s + Vec2::new(p.x, p.y));
    // The mean horizontal direction of the points: the scan plane's, whichever way the head points.
    let along = sum.try_normalize()?;
    let uv: Vec<Vec2> = points
        .iter()
        .map(|p| Vec2::new(Vec2::new(p.x, p.y).dot(along), p.z))
        .collect();
    let mean_u = uv.iter().map(|q| q.x).sum::<f32>() / uv.len() as f32;
    Some(
        uv.into_iter()
            .map(|q| Vec2::new(q.x - mean_u, q.y))
            .collect(),
    )
}

/// The shape context of points already in the plane, around `(0, 0)`: each point's bin by its distance
/// (ring `⌊d / ring_width⌋`, the last ring taking everything beyond) and its angle counter-clockwise
/// from `+u` (pie `⌊θ / 30°⌋`); counts divided by the number of points. `None` for no points.
pub fn shape_context(uv: &[Vec2], ring_width_m: f32) -> Option<PostureFeature> {
    if uv.is_empty() || ring_width_m <= 0.0 {
        return None;
    }
    let mut bins = [0.0; FEATURE_LEN];
    let pie_rad = std::f32::consts::TAU / PIES as f32;
    for q in uv {
        let ring = ((q.length() / ring_width_m) as usize).min(RINGS - 1);
        let angle = q.y.atan2(q.x).rem_euclid(std::f32::consts::TAU);
        let pie = ((angle / pie_rad) as usize).min(PIES - 1);
        bins[ring * PIES + pie] += 1.0;
    }
    let n = uv.len() as f64;
    for b in &mut bins {
        *b /= n;
    }
    Some(bins)
}

/// The feature of one person's points of one scan line (device frame, metres): clean-up, projection,
/// shape context. `None` if fewer than `min_points` survive the clean-up.
pub fn posture_feature(points: &[Vec3], settings: &ShapeContextSettings) -> Option<PostureFeature> {
    let kept = drop_isolated(points, settings.isolation_m);
    if kept.len() < settings.min_points.max(1) {
        return None;
    }
    shape_context(&project_to_scan_plane(&kept)?, settings.ring_width_m)
}

/// The support vector machines' constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostureSvmSettings {
    /// ε of the Gaussian kernel exp(−|x − x'|² / ε); the features are shares summing to 1, so two
    /// scan lines are at most √2 apart.
    pub gaussian_eps: f64,
    /// The soft margin's C, both classes.
    pub c: f64,
}

impl Default for PostureSvmSettings {
    fn default() -> Self {
        PostureSvmSettings {
            gaussian_eps: 0.05,
            c: 10.0,
        }
    }
}

/// Why a classifier could not be trained.
#[derive(Debug, thiserror::Error)]
pub enum PostureError {
    /// A posture has no training example, so its machine has nothing to learn.
    #[error("no training scan line of posture `{0}`")]
    MissingPosture(&'static str),
    /// A class index is not one of [`POSTURES`].
    #[error("class {0} is not one of the five postures")]
    BadClass(usize),
    /// The features and classes differ in number.
    #[error("{features} features but {classes} classes")]
    Mismatch {
        /// Features given.
        features: usize,
        /// Classes given.
        classes: usize,
    },
    /// linfa-svm refused.
    #[error("the support vector machine of `{posture}` did not train: {message}")]
    Svm {
        /// Its posture.
        posture: &'static str,
        /// linfa's message.
        message: String,
    },
}

/// Five machines, each one posture against the rest.
pub struct PostureClassifier {
    machines: Vec<Svm<f64, bool>>,
}

impl PostureClassifier {
    /// Trains on `features` with `classes[i]` the index into [`POSTURES`] of feature `i`.
    pub fn train(
        features: &[PostureFeature],
        classes: &[usize],
        settings: &PostureSvmSettings,
    ) -> Result<PostureClassifier, PostureError> {
        if features.len() != classes.len() {
            return Err(PostureError::Mismatch {
                features: features.len(),
                classes: classes.len(),
            });
        }
        if let Some(&bad) = classes.iter().find(|&&c| c >= POSTURES.len()) {
            return Err(PostureError::BadClass(bad));
        }
        if let Some(missing) = (0..POSTURES.len()).find(|k| !classes.contains(k)) {
            return Err(PostureError::MissingPosture(POSTURES[missing]));
        }
        let records = Array2::from_shape_fn((features.len(), FEATURE_LEN), |(i, j)| features[i][j]);
        let machines = POSTURES
            .iter()
            .enumerate()
            .map(|(k, &posture)| {
                let targets: Array1<bool> = classes.iter().map(|&c| c == k).collect();
                let data = Dataset::new(records.clone(), targets);
                Svm::<f64, bool>::params()
                    .gaussian_kernel(settings.gaussian_eps)
                    .pos_neg_weights(settings.c, settings.c)
                    .fit(&data)
                    .map_err(|e| PostureError::Svm {
                        posture,
                        message: e.to_string(),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(PostureClassifier { machines })
    }

    /// Each machine's decision value for `feature`, in [`POSTURES`] order (positive: that posture).
    pub fn decision_values(&self, feature: &PostureFeature) -> [f64; 5] {
        let x = Array1::from_iter(feature.iter().copied());
        let mut values = [0.0; 5];
        for (v, m) in values.iter_mut().zip(&self.machines) {
            *v = m.weighted_sum(&x) - m.rho;
        }
        values
    }

    /// The index into [`POSTURES`] of the largest decision value (the first, at a tie).
    pub fn predict(&self, feature: &PostureFeature) -> usize {
        let values = self.decision_values(feature);
        (0..values.len()).fold(0, |best, k| if values[k] > values[best] { k } else { best })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_shape_falls_in_its_bins() {
        // Three points straight up at 0.1, 0.3 and 0.5 m, one ahead at 0.9 m, one 2 m below.
        let uv = [
            Vec2::new(0.0, 0.1),
            Vec2::new(0.0, 0.3),
            Vec2::new(0.0, 0.5),
            Vec2::new(0.9, 0.001),
            Vec2::new(0.0, -2.0),
        ];
        let f = shape_context(&uv, 0.2).unwrap();
        // 90° is pie 3; rings 0, 1, 2.
        for ring in 0..3 {
            assert_eq!(f[ring * PIES + 3], 0.2, "ring {ring}");
        }
        assert_eq!(f[4 * PIES], 0.2, "0.9 m ahead: ring 4, pie 0");
        // 270° is pie 9; 2 m is beyond the last circle and counts in ring 4.
        assert_eq!(f[4 * PIES + 9], 0.2);
        assert!((f.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn projection_removes_the_distance_and_keeps_the_height() {
        let line = |d: f32| -> Vec<Vec3> {
            let dir = Vec3::new(0.6, 0.8, 0.0);
            (0..20)
                .map(|i| dir * (d + 0.01 * (i % 3) as f32) + Vec3::Z * (-0.9 + 0.1 * i as f32))
                .collect()
        };
        let settings = ShapeContextSettings::default();
        let near = posture_feature(&line(1.5), &settings).unwrap();
        let far = posture_feature(&line(3.0), &settings).unwrap();
        assert_eq!(near, far);
        let uv = project_to_scan_plane(&line(2.0)).unwrap();
        assert!((uv[0].y + 0.9).abs() < 1e-6);
        assert!(uv.iter().map(|q| q.x).sum::<f32>().abs() < 1e-4);
    }

    #[test]
    fn an_isolated_point_is_dropped() {
        let mut points: Vec<Vec3> = (0..10)
            .map(|i| Vec3::new(1.5, 0.0, 0.05 * i as f32))
            .collect();
        points.push(Vec3::new(1.5, 0.0, 1.0));
        let kept = drop_isolated(&points, 0.3);
        assert_eq!(kept.len(), 10);
        assert!(kept.iter().all(|p| p.z < 0.5));
    }

    /// A toy person of each posture: a vertical line of points in the plane 1.5 m ahead, shaped by the
    /// posture (its height, a seat, an arm ahead), with a little deterministic scatter.
    fn toy(posture: usize, jitter: usize) -> Vec<Vec3> {
        let wobble = |i: usize| 0.01 * ((i * 7 + jitter * 13) % 5) as f32;
        let column = |top: f32, bottom: f32, x: f32, n: usize| -> Vec<Vec3> {
            (0..n)
                .map(|i| {
                    let z = bottom + (top - bottom) * i as f32 / (n - 1) as f32;
                    Vec3::new(x + wobble(i), 0.0, z)
                })
                .collect()
        };
        match posture {
            0 => column(0.65, -1.0, 1.5, 60),
            1 => [column(0.3, -0.45, 1.5, 30), column(-0.45, -1.0, 1.1, 20)].concat(),
            2 => [column(-0.2, -0.95, 1.5, 30), column(-0.9, -1.0, 1.0, 20)].concat(),
            3 => [column(0.65, -1.0, 1.5, 50), column(0.4, 0.35, 1.0, 15)].concat(),
            _ => column(-0.1, -1.0, 1.5, 40),
        }
    }

    #[test]
    fn a_separable_toy_set_is_classified_right() {
        let settings = ShapeContextSettings::default();
        let mut features = Vec::new();
        let mut classes = Vec::new();
        for k in 0..POSTURES.len() {
            for j in 0..8 {
                features.push(posture_feature(&toy(k, j), &settings).unwrap());
                classes.push(k);
            }
        }
        let c =
            PostureClassifier::train(&features, &classes, &PostureSvmSettings::default()).unwrap();
        for (k, posture) in POSTURES.iter().enumerate() {
            for j in 20..24 {
                let f = posture_feature(&toy(k, j), &settings).unwrap();
                assert_eq!(c.predict(&f), k, "{posture} jitter {j}");
            }
        }
        // The same data train the same machines.
        let again =
            PostureClassifier::train(&features, &classes, &PostureSvmSettings::default()).unwrap();
        assert_eq!(
            c.decision_values(&features[3]),
            again.decision_values(&features[3])
        );
    }

    #[test]
    fn a_missing_posture_is_refused() {
        let f = [[0.0; FEATURE_LEN]; 2];
        let e = PostureClassifier::train(&f, &[0, 1], &PostureSvmSettings::default());
        assert!(matches!(
            e,
            Err(PostureError::MissingPosture("sitting_floor"))
        ));
    }
}
