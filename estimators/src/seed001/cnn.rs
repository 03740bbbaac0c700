//! Seed 001's CNNs (§4.2): one network for the body angle, one for the sex, each reading one depth image
//! ([`super::DepthImage`]) and trained on its own.
//!
//! **Architecture.** As the paper has it: two 3 × 3 convolutions with ReLU, a fully connected layer with
//! ReLU and an output layer, batch normalisation and dropout after each hidden layer; sizes from its
//! random search (angle 64, 96, 96; sex 32, 64, 128). The paper does not name the kernel size, padding
//! or pooling: here a convolution keeps the image size ("same" padding) and is followed by 2 × 2 max
//! pooling (30 × 15 → 15 × 7 → 7 × 3), which makes a training step five times cheaper than without pooling;
//! dropout drops [`DROPOUT`] of a layer's outputs.
//!
//! **Outputs.** The angle network predicts (sin, cos) of the body angle with a linear output and is trained
//! with the mean squared error; the angle is `atan2(sin, cos)`, which has no seam at ±π. The sex network
//! gives two logits (female, male), trained with the cross-entropy of their softmax; its estimate is the
//! probability of *male*, the `z_k(m)` that [`super::SexBayesFilter`] takes.
//!
//! **Training** is the paper's: Adam (Keras's defaults: learning rate 10⁻³, β = 0.9 / 0.999, ε = 10⁻⁷),
//! batches of 512, at most 200 epochs, early stopping when the validation loss has not improved for 10
//! epochs, here keeping the best epoch's weights. The paper names no learning rate, so it is an option
//! ([`TrainingOptions::learning_rate`]): a run cut to a few epochs learns faster with a larger one. Weights start as Keras's (Glorot uniform, zero biases).
//! Everything random (initial weights, the order of the examples, dropout) comes from one seed through
//! ChaCha8, so a training run is reproducible: the same examples, options and seed give the same model
//! file, byte for byte, at any thread count.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Module, ModuleT, Tensor, Var, D};
use candle_nn::{
    batch_norm, linear, AdamW, BatchNorm, BatchNormConfig, Linear, Optimizer, ParamsAdamW,
    VarBuilder, VarMap,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::conv_block::conv3x3_relu_pool2;
use super::DepthImageSpec;

/// Share of a hidden layer's outputs that dropout zeroes during training.
pub const DROPOUT: f32 = 0.2;

/// Metadata key of the model card in a saved model's safetensors header.
pub const MODEL_CARD_KEY: &str = "bodyscan.model";

/// What a network estimates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Seed001Target {
    /// The body angle: 0 = facing the sensor, radians in (−π, π] (the dataset's `body_angle_rad`).
    BodyAngle,
    /// The sex, as the probability of male.
    Sex,
}

impl Seed001Target {
    /// The estimator's name on the command line: `seed001_angle` or `seed001_gender`.
    pub fn estimator_name(self) -> &'static str {
        match self {
            Seed001Target::BodyAngle => "seed001_angle",
            Seed001Target::Sex => "seed001_gender",
        }
    }

    /// The layer sizes the paper's random search chose for this target.
    pub fn paper_layers(self) -> LayerSizes {
        match self {
            Seed001Target::BodyAngle => LayerSizes {
                conv1: 64,
                conv2: 96,
                dense: 96,
            },
            Seed001Target::Sex => LayerSizes {
                conv1: 32,
                conv2: 64,
                dense: 128,
            },
        }
    }

    /// Width of the output layer: (sin, cos) or (female, male) logits.
    fn outputs(self) -> usize {
        2
    }

    /// Name of the validation metric [`TrainingEpoch::val_metric`] reports.
    pub fn metric_name(self) -> &'static str {
        match self {
            Seed001Target::BodyAngle => "MAE (deg)",
            Seed001Target::Sex => "accuracy",
        }
    }
}

/// Numbers of filters and neurons of the hidden layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerSizes {
    /// Filters of the first convolution.
    pub conv1: usize,
    /// Filters of the second convolution.
    pub conv2: usize,
    /// Neurons of the fully connected hidden layer.
    pub dense: usize,
}

/// Everything a saved model needs besides its weights: what it estimates, the input it reads (so a user
/// renders the same image) and how it was made. Stored as JSON in the safetensors header under
/// [`MODEL_CARD_KEY`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    /// What the network estimates.
    pub target: Seed001Target,
    /// The depth image it reads (its input definition): 1 channel, `height_px` × `width_px`, values in
    /// [0, 1].
    pub input: DepthImageSpec,
    /// Hidden layer sizes.
    pub layers: LayerSizes,
    /// Free-form provenance (dataset, its spec hash, epochs, ...), written by whoever trains.
    #[serde(default)]
    pub provenance: serde_json::Value,
}

/// Labelled depth images: `images` holds `len()` images of `pixels` values each, row-major.
#[derive(Clone, Debug, Default)]
pub struct Examples {
    /// Values per image (width × height).
    pub pixels: usize,
    /// The images, one after the other.
    pub images: Vec<f32>,
    /// One target per image: the body angle in radians, or 1 = male / 0 = female.
    pub targets: Vec<f32>,
}

impl Examples {
    /// Empty, for images of `pixels` values.
    pub fn new(pixels: usize) -> Examples {
        Examples {
            pixels,
            ..Examples::default()
        }
    }

    /// Appends one image and its target.
    pub fn push(&mut self, image: &[f32], target: f32) {
        assert_eq!(image.len(), self.pixels, "an image of the wrong size");
        self.images.extend_from_slice(image);
        self.targets.push(target);
    }

    /// Number of examples.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    fn image(&self, i: usize) -> &[f32] {
        &self.images[i * self.pixels..(i + 1) * self.pixels]
    }
}

/// How to train.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainingOptions {
    /// Most epochs (the paper's 200).
    pub max_epochs: usize,
    /// Epochs without a better validation loss before stopping (the paper's 10).
    pub patience: usize,
    /// Examples per step (the paper's 512).
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Seed of the initial weights, the example order and dropout.
    pub seed: u64,
}

impl Default for TrainingOptions {
    fn default() -> Self {
        TrainingOptions {
            max_epochs: 200,
            patience: 10,
            batch_size: 512,
            learning_rate: 1e-3,
            seed: 1,
        }
    }
}

/// One epoch of training, as [`Seed001Cnn::train`] reports it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingEpoch {
    /// From 1.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches (dropout on).
    pub train_loss: f32,
    /// Loss on the validation examples (dropout off, batch statistics from training).
    pub val_loss: f32,
    /// Validation MAE in degrees (angle) or accuracy in [0, 1] (sex).
    pub val_metric: f32,
}

/// Progress of a training run, for a progress bar.
#[derive(Clone, Copy, Debug)]
pub enum TrainingProgress {
    /// A batch of `epoch` is done.
    Batch {
        /// From 1.
        epoch: usize,
        /// Batches done in this epoch.
        done: usize,
        /// Batches in an epoch.
        of: usize,
        /// This batch's loss.
        loss: f32,
    },
    /// An epoch is done and validated.
    Epoch(TrainingEpoch),
}

/// Why a network could not be trained, saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum CnnError {
    /// The tensor library failed.
    #[error("{0}")]
    Tensor(#[from] candle_core::Error),
    /// A model file could not be read or written.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The examples cannot train a network.
    #[error("{0}")]
    Examples(String),
}

/// One of seed 001's CNNs with its weights.
pub struct Seed001Cnn {
    card: ModelCard,
    vars: VarMap,
    net: Net,
}

struct Net {
    conv1: Conv3x3,
    bn1: BatchNorm,
    conv2: Conv3x3,
    bn2: BatchNorm,
    dense: Linear,
    bn3: BatchNorm,
    out: Linear,
}

/// A 3 × 3 convolution with "same" padding on channels-last images (batch, rows, columns, channels),
/// followed by ReLU and 2 × 2 max pooling ([`conv3x3_relu_pool2`]): a (9 · in, out) weight matrix whose
/// rows run over the taps (row-major, top-left first), then the input channels.
///
/// Written out rather than candle's `conv2d` because the latter's backward pass finds the kernel's
/// gradient as a convolution of the whole batch with itself, which on a CPU made a training step ten
/// times slower than matrix products.
struct Conv3x3 {
    weight: Tensor,
    bias: Tensor,
}

impl Conv3x3 {
    fn new(inputs: usize, outputs: usize, vb: VarBuilder) -> candle_core::Result<Conv3x3> {
        Ok(Conv3x3 {
            weight: vb.get((9 * inputs, outputs), "weight")?,
            bias: vb.get(outputs, "bias")?,
        })
    }

    /// `x` (n, h, w, in) to (n, h / 2, w / 2, out): convolution, ReLU, pooling.
    fn forward_relu_pool(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        conv3x3_relu_pool2(x, &self.weight, &self.bias)
    }
}

/// Batch normalisation of channels-last images: every pixel of the batch is one observation of its
/// channels.
fn batch_norm_channels(bn: &BatchNorm, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
    let dims = x.dims().to_vec();
    let c = dims[dims.len() - 1];
    bn.forward_t(&x.reshape(((), c))?, train)?.reshape(dims)
}

/// Dropout masks for one training step: 0 or 1 / (1 − p), drawn from the run's RNG.
struct Masks {
    conv1: Tensor,
    conv2: Tensor,
    dense: Tensor,
}

impl Net {
    fn new(card: &ModelCard, vb: VarBuilder) -> candle_core::Result<Net> {
        // ε = 10⁻³ as Keras; the moving averages for inference take a tenth of each batch (PyTorch's
        // default). Keras's hundredth needs hundreds of steps to forget its start, more than a small
        // training set's few epochs have.
        let bn = BatchNormConfig {
            eps: 1e-3,
            remove_mean: true,
            affine: true,
            momentum: 0.1,
        };
        let l = card.layers;
        let (h, w) = pooled_size(card.input.height_px, card.input.width_px);
        Ok(Net {
            conv1: Conv3x3::new(1, l.conv1, vb.pp("conv1"))?,
            bn1: batch_norm(l.conv1, bn, vb.pp("bn1"))?,
            conv2: Conv3x3::new(l.conv1, l.conv2, vb.pp("conv2"))?,
            bn2: batch_norm(l.conv2, bn, vb.pp("bn2"))?,
            dense: linear(l.conv2 * h * w, l.dense, vb.pp("dense"))?,
            bn3: batch_norm(l.dense, bn, vb.pp("bn3"))?,
            out: linear(l.dense, card.target.outputs(), vb.pp("out"))?,
        })
    }

    /// `x`: (batch, rows, columns, 1). Masks on = training.
    fn forward(&self, x: &Tensor, masks: Option<&Masks>) -> candle_core::Result<Tensor> {
        let train = masks.is_some();
        let drop = |x: Tensor, m: Option<&Tensor>| match m {
            Some(m) => x.broadcast_mul(m),
            None => Ok(x),
        };
        // Pooling before normalising: the same features, a quarter of the element-wise work.
        let x = self.conv1.forward_relu_pool(x)?;
        let x = drop(
            batch_norm_channels(&self.bn1, &x, train)?,
            masks.map(|m| &m.conv1),
        )?;
        let x = self.conv2.forward_relu_pool(&x)?;
        let x = drop(
            batch_norm_channels(&self.bn2, &x, train)?,
            masks.map(|m| &m.conv2),
        )?;
        let x = self.dense.forward(&x.flatten_from(1)?)?;
        let x = self.bn3.forward_t(&x, train)?.relu()?;
        let x = drop(x, masks.map(|m| &m.dense))?;
        self.out.forward(&x)
    }
}

/// Image size after the two 2 × 2 poolings (rows, columns).
fn pooled_size(height: usize, width: usize) -> (usize, usize) {
    (height / 2 / 2, width / 2 / 2)
}

impl Seed001Cnn {
    /// A network with fresh (seeded) weights for `target`, reading images of `input`.
    pub fn new(
        target: Seed001Target,
        input: DepthImageSpec,
        seed: u64,
    ) -> Result<Seed001Cnn, CnnError> {
        let card = ModelCard {
            target,
            input,
            layers: target.paper_layers(),
            provenance: serde_json::Value::Null,
        };
        if pooled_size(input.height_px, input.width_px).0 == 0
            || pooled_size(input.height_px, input.width_px).1 == 0
        {
            return Err(CnnError::Examples(format!(
                "a {}×{} image is too small for two 2×2 poolings (at least 4×4)",
                input.width_px, input.height_px
            )));
        }
        let vars = VarMap::new();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        {
            let mut data = vars.data().lock().expect("a fresh map");
            for Parameter { name, shape, fans } in parameter_shapes(&card) {
                let t = match fans {
                    // Glorot uniform: U(±√(6 / (fan_in + fan_out))).
                    Some((fan_in, fan_out)) => {
                        let bound = (6.0 / (fan_in + fan_out) as f32).sqrt();
                        let n: usize = shape.iter().product();
                        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
                        Tensor::from_vec(v, shape.as_slice(), &Device::Cpu)?
                    }
                    // Batch-norm scales and variances start at 1; shifts, means and biases at 0.
                    None if name.ends_with("running_var")
                        || (name.starts_with("bn") && name.ends_with(".weight")) =>
                    {
                        Tensor::ones(shape.as_slice(), DType::F32, &Device::Cpu)?
                    }
                    None => Tensor::zeros(shape.as_slice(), DType::F32, &Device::Cpu)?,
                };
                data.insert(name, Var::from_tensor(&t)?);
            }
        }
        Self::with_vars(card, vars)
    }

    fn with_vars(card: ModelCard, vars: VarMap) -> Result<Seed001Cnn, CnnError> {
        let vb = VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu);
        let net = Net::new(&card, vb)?;
        Ok(Seed001Cnn { card, vars, net })
    }

    /// What the network estimates, what it reads and how it was made.
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    /// Sets the provenance saved with the model.
    pub fn set_provenance(&mut self, provenance: serde_json::Value) {
        self.card.provenance = provenance;
    }

    /// Trains a fresh network on `train`, early-stopping on `val` (other people than `train`'s), and
    /// returns the best epoch's network and every epoch's figures.
    pub fn train(
        target: Seed001Target,
        input: DepthImageSpec,
        train: &Examples,
        val: &Examples,
        options: &TrainingOptions,
        mut progress: impl FnMut(TrainingProgress),
    ) -> Result<(Seed001Cnn, Vec<TrainingEpoch>), CnnError> {
        let pixels = input.width_px * input.height_px;
        if train.pixels != pixels || val.pixels != pixels {
            return Err(CnnError::Examples(format!(
                "the examples have {} values an image, the input {}×{} needs {pixels}",
                train.pixels, input.width_px, input.height_px
            )));
        }
        if train.len() < 2 || val.is_empty() {
            return Err(CnnError::Examples(format!(
                "training needs at least 2 training and 1 validation examples (got {} and {})",
                train.len(),
                val.len()
            )));
        }
        let mut cnn = Seed001Cnn::new(target, input, options.seed)?;
        let params = ParamsAdamW {
            lr: options.learning_rate,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-7,
            weight_decay: 0.0,
        };
        // Only the learned parameters, in name order (the map's own order is a hash's).
        let mut trainable: Vec<(String, Var)> = cnn
            .vars
            .data()
            .lock()
            .expect("not shared")
            .iter()
            .filter(|(name, _)| !name.contains("running_"))
            .map(|(n, v)| (n.clone(), v.clone()))
            .collect();
        trainable.sort_by(|a, b| a.0.cmp(&b.0));
        let mut adam = AdamW::new(trainable.into_iter().map(|(_, v)| v).collect(), params)?;

        let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x7261_696e);
        let mut order: Vec<usize> = (0..train.len()).collect();
        let batch = options.batch_size.max(2);
        // A last batch of one example has no batch statistics: drop it, as it is re-drawn next epoch.
        let batches = (train.len() / batch) + usize::from(train.len() % batch >= 2);
        let mut history = Vec::new();
        let mut best: Option<(f32, HashMap<String, Tensor>)> = None;
        let mut since_best = 0;
        for epoch in 1..=options.max_epochs {
            order.shuffle(&mut rng);
            let mut loss_sum = 0.0f64;
            for b in 0..batches {
                let ids = &order[b * batch..((b + 1) * batch).min(train.len())];
                let (x, y) = cnn.batch(train, ids)?;
                let masks = cnn.masks(ids.len(), &mut rng)?;
                let out = cnn.net.forward(&x, Some(&masks))?;
                let loss = target_loss(target, &out, &y)?;
                adam.backward_step(&loss)?;
                let loss = loss.to_scalar::<f32>()?;
                loss_sum += f64::from(loss);
                progress(TrainingProgress::Batch {
                    epoch,
                    done: b + 1,
                    of: batches,
                    loss,
                });
            }
            let (val_loss, val_metric) = cnn.evaluate(val)?;
            let report = TrainingEpoch {
                epoch,
                train_loss: (loss_sum / batches as f64) as f32,
                val_loss,
                val_metric,
            };
            history.push(report);
            progress(TrainingProgress::Epoch(report));
            if best.as_ref().is_none_or(|(l, _)| val_loss < *l) {
                best = Some((val_loss, cnn.snapshot()?));
                since_best = 0;
            } else {
                since_best += 1;
                if since_best >= options.patience {
                    break;
                }
            }
        }
        if let Some((_, weights)) = best {
            cnn.restore(&weights)?;
        }
        Ok((cnn, history))
    }

    /// The estimates for `images` (`n` images one after the other): body angles in radians in (−π, π],
    /// or probabilities of male in [0, 1].
    pub fn predict(&self, images: &[f32]) -> Result<Vec<f32>, CnnError> {
        let pixels = self.card.input.width_px * self.card.input.height_px;
        if !images.len().is_multiple_of(pixels) {
            return Err(CnnError::Examples(format!(
                "{} values are not whole {}×{} images",
                images.len(),
                self.card.input.width_px,
                self.card.input.height_px
            )));
        }
        let mut estimates = Vec::with_capacity(images.len() / pixels);
        for chunk in images.chunks(pixels * 2048) {
            let n = chunk.len() / pixels;
            let x = Tensor::from_slice(
                chunk,
                (n, self.card.input.height_px, self.card.input.width_px, 1),
                &Device::Cpu,
            )?;
            let out = self.net.forward(&x, None)?;
            estimates.extend(outputs_to_estimates(self.card.target, &out)?);
        }
        Ok(estimates)
    }

    /// Saves the weights and the [`ModelCard`] as one safetensors file (written as `path.partial`, then
    /// renamed).
    pub fn save(&self, path: &Path) -> Result<(), CnnError> {
        let file_error = |message: String| CnnError::File {
            path: path.display().to_string(),
            message,
        };
        let card = serde_json::to_string(&self.card).map_err(|e| file_error(e.to_string()))?;
        let tensors: Vec<(String, Tensor)> = self.snapshot()?.into_iter().collect();
        // One metadata key: the header's map then has one order whatever the hashing.
        let metadata = HashMap::from([(MODEL_CARD_KEY.to_string(), card)]);
        let bytes = safetensors::serialize(tensors.iter().map(|(n, t)| (n, t)), Some(metadata))
            .map_err(|e| file_error(e.to_string()))?;
        // Written beside and renamed into place, so a file at `path` is always a whole model.
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = std::path::PathBuf::from(partial);
        std::fs::write(&partial, bytes).map_err(|e| file_error(e.to_string()))?;
        std::fs::rename(&partial, path).map_err(|e| file_error(e.to_string()))
    }

    /// Loads a model [`Seed001Cnn::save`] wrote.
    pub fn load(path: &Path) -> Result<Seed001Cnn, CnnError> {
        let file_error = |message: String| CnnError::File {
            path: path.display().to_string(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| file_error(e.to_string()))?;
        let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| file_error(format!("not a safetensors file ({e})")))?;
        let card = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get(MODEL_CARD_KEY))
            .ok_or_else(|| {
                file_error(format!(
                    "no `{MODEL_CARD_KEY}` in the header: not a model `bodyscan train` wrote"
                ))
            })?;
        let card: ModelCard = serde_json::from_str(card)
            .map_err(|e| file_error(format!("its model card does not parse ({e})")))?;
        let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)
            .map_err(|e| file_error(e.to_string()))?;
        let vars = VarMap::new();
        {
            let mut data = vars.data().lock().expect("a fresh map");
            for Parameter { name, shape, .. } in parameter_shapes(&card) {
                let t = tensors
                    .get(&name)
                    .ok_or_else(|| file_error(format!("the tensor `{name}` is missing")))?;
                if t.dims() != shape.as_slice() {
                    return Err(file_error(format!(
                        "the tensor `{name}` is {:?}, the model card's network needs {shape:?}",
                        t.dims()
                    )));
                }
                data.insert(name, Var::from_tensor(&t.to_dtype(DType::F32)?)?);
            }
        }
        Self::with_vars(card, vars)
    }

    /// Loss and metric over `examples`, in batches, dropout off.
    fn evaluate(&self, examples: &Examples) -> Result<(f32, f32), CnnError> {
        let mut loss_sum = 0.0f64;
        let mut metric_sum = 0.0f64;
        let ids: Vec<usize> = (0..examples.len()).collect();
        for chunk in ids.chunks(2048) {
            let (x, y) = self.batch(examples, chunk)?;
            let out = self.net.forward(&x, None)?;
            loss_sum += f64::from(target_loss(self.card.target, &out, &y)?.to_scalar::<f32>()?)
                * chunk.len() as f64;
            let estimates = outputs_to_estimates(self.card.target, &out)?;
            for (&i, e) in chunk.iter().zip(estimates) {
                let truth = examples.targets[i];
                metric_sum += f64::from(match self.card.target {
                    Seed001Target::BodyAngle => angle_error_rad(e, truth).abs().to_degrees(),
                    Seed001Target::Sex => f32::from(u8::from((e >= 0.5) == (truth >= 0.5))),
                });
            }
        }
        let n = examples.len() as f64;
        Ok(((loss_sum / n) as f32, (metric_sum / n) as f32))
    }

    /// The images and training targets of `ids`: (sin, cos) of the angle, or the class index.
    fn batch(&self, examples: &Examples, ids: &[usize]) -> Result<(Tensor, Tensor), CnnError> {
        let mut pixels = Vec::with_capacity(ids.len() * examples.pixels);
        for &i in ids {
            pixels.extend_from_slice(examples.image(i));
        }
        let x = Tensor::from_vec(
            pixels,
            (
                ids.len(),
                self.card.input.height_px,
                self.card.input.width_px,
                1,
            ),
            &Device::Cpu,
        )?;
        let y = match self.card.target {
            Seed001Target::BodyAngle => {
                let v: Vec<f32> = ids
                    .iter()
                    .flat_map(|&i| {
                        let a = examples.targets[i];
                        [a.sin(), a.cos()]
                    })
                    .collect();
                Tensor::from_vec(v, (ids.len(), 2), &Device::Cpu)?
            }
            Seed001Target::Sex => {
                let v: Vec<u32> = ids
                    .iter()
                    .map(|&i| u32::from(examples.targets[i] >= 0.5))
                    .collect();
                Tensor::from_vec(v, ids.len(), &Device::Cpu)?
            }
        };
        Ok((x, y))
    }

    fn masks(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Masks, CnnError> {
        let l = self.card.layers;
        let (h, w) = (self.card.input.height_px, self.card.input.width_px);
        let mut mask = |shape: &[usize]| {
            let keep = 1.0 / (1.0 - DROPOUT);
            let count: usize = shape.iter().product();
            let v: Vec<f32> = (0..count)
                .map(|_| {
                    if rng.random::<f32>() < DROPOUT {
                        0.0
                    } else {
                        keep
                    }
                })
                .collect();
            Tensor::from_vec(v, shape, &Device::Cpu)
        };
        Ok(Masks {
            conv1: mask(&[n, h / 2, w / 2, l.conv1])?,
            conv2: mask(&[n, h / 4, w / 4, l.conv2])?,
            dense: mask(&[n, l.dense])?,
        })
    }

    fn snapshot(&self) -> Result<HashMap<String, Tensor>, CnnError> {
        let data = self.vars.data().lock().expect("not shared");
        data.iter()
            .map(|(n, v)| Ok((n.clone(), v.as_tensor().copy()?)))
            .collect()
    }

    fn restore(&mut self, weights: &HashMap<String, Tensor>) -> Result<(), CnnError> {
        let data = self.vars.data().lock().expect("not shared");
        for (name, var) in data.iter() {
            if let Some(t) = weights.get(name) {
                var.set(t)?;
            }
        }
        Ok(())
    }
}

/// One tensor of the network.
struct Parameter {
    name: String,
    shape: Vec<usize>,
    /// (fan in, fan out) of a weight, for its Glorot range; `None` for biases and batch-norm state.
    fans: Option<(usize, usize)>,
}

/// Every tensor of the network, in one fixed order.
fn parameter_shapes(card: &ModelCard) -> Vec<Parameter> {
    let l = card.layers;
    let (h, w) = pooled_size(card.input.height_px, card.input.width_px);
    let flat = l.conv2 * h * w;
    let outputs = card.target.outputs();
    let p = |name: &str, shape: Vec<usize>, fans: Option<(usize, usize)>| Parameter {
        name: name.to_string(),
        shape,
        fans,
    };
    let mut all = vec![
        p("conv1.weight", vec![9, l.conv1], Some((9, 9 * l.conv1))),
        p("conv1.bias", vec![l.conv1], None),
        p(
            "conv2.weight",
            vec![9 * l.conv1, l.conv2],
            Some((9 * l.conv1, 9 * l.conv2)),
        ),
        p("conv2.bias", vec![l.conv2], None),
        p("dense.weight", vec![l.dense, flat], Some((flat, l.dense))),
        p("dense.bias", vec![l.dense], None),
        p(
            "out.weight",
            vec![outputs, l.dense],
            Some((l.dense, outputs)),
        ),
        p("out.bias", vec![outputs], None),
    ];
    for (bn, n) in [("bn1", l.conv1), ("bn2", l.conv2), ("bn3", l.dense)] {
        for part in ["weight", "bias", "running_mean", "running_var"] {
            all.push(p(&format!("{bn}.{part}"), vec![n], None));
        }
    }
    all
}

fn target_loss(target: Seed001Target, out: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
    match target {
        Seed001Target::BodyAngle => candle_nn::loss::mse(out, y),
        Seed001Target::Sex => candle_nn::loss::cross_entropy(out, y),
    }
}

fn outputs_to_estimates(target: Seed001Target, out: &Tensor) -> candle_core::Result<Vec<f32>> {
    Ok(match target {
        Seed001Target::BodyAngle => out
            .to_vec2::<f32>()?
            .into_iter()
            .map(|sc| wrap(sc[0].atan2(sc[1])))
            .collect(),
        Seed001Target::Sex => candle_nn::ops::softmax(out, D::Minus1)?
            .to_vec2::<f32>()?
            .into_iter()
            .map(|p| p[1])
            .collect(),
    })
}

/// `a` in (−π, π].
fn wrap(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

/// Signed difference `estimate − truth`, wrapped to (−π, π], radians.
pub fn angle_error_rad(estimate: f32, truth: f32) -> f32 {
    wrap(estimate - truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's 30 × 15 image.
    fn spec() -> DepthImageSpec {
        DepthImageSpec::default()
    }

    /// A 3 × 3 blob of 0.8 centred on (row, column), on a faint noise floor.
    fn blob(row: usize, col: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
        let mut image: Vec<f32> = (0..450)
            .map(|_| if rng.random::<f32>() < 0.05 { 0.3 } else { 0.0 })
            .collect();
        for r in row - 1..=row + 1 {
            for c in col - 1..=col + 1 {
                image[r * 30 + c] = 0.8;
            }
        }
        image
    }

    /// Class 1 = a blob in the left half, 0 = in the right half.
    fn sides(n: usize, seed: u64) -> Examples {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ex = Examples::new(450);
        for i in 0..n {
            let male = i % 2 == 0;
            let col = if male {
                rng.random_range(1..13)
            } else {
                rng.random_range(17..29)
            };
            let row = rng.random_range(1..14);
            ex.push(&blob(row, col, &mut rng), f32::from(u8::from(male)));
        }
        ex
    }

    /// The angle is where the blob sits on a circle around the image's centre.
    fn dial(n: usize, seed: u64) -> Examples {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ex = Examples::new(450);
        for _ in 0..n {
            let a: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            let row = (7.0 - 5.0 * a.sin()).round() as usize;
            let col = (15.0 + 10.0 * a.cos()).round() as usize;
            ex.push(&blob(row, col, &mut rng), a);
        }
        ex
    }

    fn options(epochs: usize) -> TrainingOptions {
        TrainingOptions {
            max_epochs: epochs,
            patience: epochs,
            batch_size: 64,
            learning_rate: 1e-3,
            seed: 3,
        }
    }

    #[test]
    fn the_sex_network_learns_which_side_a_blob_is_on() {
        let (train, val) = (sides(1024, 1), sides(256, 2));
        let (cnn, history) = Seed001Cnn::train(
            Seed001Target::Sex,
            spec(),
            &train,
            &val,
            &options(4),
            |_| {},
        )
        .unwrap();
        let best = history.iter().map(|e| e.val_metric).fold(0.0, f32::max);
        assert!(best > 0.95, "validation accuracy {best}");
        let p = cnn.predict(&val.images).unwrap();
        let correct = p
            .iter()
            .zip(&val.targets)
            .filter(|(p, t)| (**p >= 0.5) == (**t >= 0.5))
            .count();
        assert!(correct as f32 / val.len() as f32 > 0.95);
        assert!(p.iter().all(|p| (0.0..=1.0).contains(p)));
    }

    #[test]
    fn the_angle_network_reads_a_dial_across_the_seam_at_180_degrees() {
        let (train, val) = (dial(2048, 1), dial(256, 2));
        let (cnn, _) = Seed001Cnn::train(
            Seed001Target::BodyAngle,
            spec(),
            &train,
            &val,
            &options(8),
            |_| {},
        )
        .unwrap();
        let estimates = cnn.predict(&val.images).unwrap();
        let errors: Vec<f32> = estimates
            .iter()
            .zip(&val.targets)
            .map(|(&e, &t)| angle_error_rad(e, t).abs().to_degrees())
            .collect();
        let mae = errors.iter().sum::<f32>() / errors.len() as f32;
        assert!(mae < 20.0, "MAE {mae}° (chance: 90°)");
        // Angles near ±180° are read as well as the rest: no seam.
        let near_seam: Vec<f32> = val
            .targets
            .iter()
            .zip(&errors)
            .filter(|(t, _)| t.abs() > 2.8)
            .map(|(_, e)| *e)
            .collect();
        assert!(!near_seam.is_empty());
        let seam_mae = near_seam.iter().sum::<f32>() / near_seam.len() as f32;
        assert!(seam_mae < 30.0, "MAE near ±180°: {seam_mae}°");
        assert!(estimates
            .iter()
            .all(|a| *a > -std::f32::consts::PI && *a <= std::f32::consts::PI));
    }

    #[test]
    fn training_is_reproducible_and_a_saved_model_predicts_the_same() {
        let (train, val) = (sides(300, 1), sides(64, 2));
        let dir = std::env::temp_dir().join(format!("bodyscan-cnn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut bytes = Vec::new();
        for run in 0..2 {
            let (mut cnn, _) = Seed001Cnn::train(
                Seed001Target::Sex,
                spec(),
                &train,
                &val,
                &options(2),
                |_| {},
            )
            .unwrap();
            cnn.set_provenance(serde_json::json!({"run": "test"}));
            let path = dir.join(format!("m{run}.safetensors"));
            cnn.save(&path).unwrap();
            bytes.push(std::fs::read(&path).unwrap());
            let loaded = Seed001Cnn::load(&path).unwrap();
            assert_eq!(loaded.card(), cnn.card());
            assert_eq!(
                loaded.predict(&val.images).unwrap(),
                cnn.predict(&val.images).unwrap()
            );
        }
        assert_eq!(
            bytes[0], bytes[1],
            "same data, options and seed, other bytes"
        );
        // Another seed, another model.
        let mut other = options(2);
        other.seed = 4;
        let (cnn, _) =
            Seed001Cnn::train(Seed001Target::Sex, spec(), &train, &val, &other, |_| {}).unwrap();
        let path = dir.join("other.safetensors");
        cnn.save(&path).unwrap();
        assert_ne!(std::fs::read(&path).unwrap(), bytes[0]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_model_files_and_examples_are_refused_with_the_reason() {
        let dir = std::env::temp_dir().join(format!("bodyscan-cnn-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let junk = dir.join("junk.safetensors");
        std::fs::write(&junk, b"not a model").unwrap();
        let e = Seed001Cnn::load(&junk).err().unwrap().to_string();
        assert!(
            e.contains("junk.safetensors") && e.contains("not a safetensors"),
            "{e}"
        );
        let e = Seed001Cnn::load(&dir.join("missing.safetensors"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("missing.safetensors"), "{e}");
        // A safetensors file without a model card.
        let t = Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap();
        let bare = dir.join("bare.safetensors");
        candle_core::safetensors::save(&HashMap::from([("x".to_string(), t)]), &bare).unwrap();
        let e = Seed001Cnn::load(&bare).err().unwrap().to_string();
        assert!(e.contains(MODEL_CARD_KEY), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();

        let tiny = sides(1, 1);
        let e = Seed001Cnn::train(
            Seed001Target::Sex,
            spec(),
            &tiny,
            &tiny,
            &options(1),
            |_| {},
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("at least 2"), "{e}");
        let cnn = Seed001Cnn::new(Seed001Target::Sex, spec(), 1).unwrap();
        assert!(cnn.predict(&[0.0; 451]).is_err());
    }
}
