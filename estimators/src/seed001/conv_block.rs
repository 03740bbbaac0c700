//! The CNNs' convolution block, a 3 × 3 convolution ("same" zero padding) with its bias, ReLU and 2 × 2
//! max pooling, as one candle custom operation with its own backward pass.
//!
//! Images are channels-last: (batch, rows, columns, channels), row-major, `f32`. The convolution is one
//! matrix product: each pixel's 3 × 3 neighbourhood gathered into a row (the taps row-major from the top
//! left, each tap's channels together) times a (9 · in, out) weight matrix.
//!
//! **Why one operation.** Built from candle's own operations, the block took two paddings, an index
//! tensor of nine entries a pixel, a gather, the ReLU and two reductions at full resolution, and,
//! backward, comparisons, masks, a scatter-add, and for every intermediate a zeroed gradient buffer that
//! the gradient was then added into: half of a training step, twice the matrix products. Here the forward
//! pass keeps the neighbourhood matrix and, for each pooled value, the pixel it came from; the backward
//! pass is a scatter and one matrix product (two where the input needs a gradient).
//!
//! **Pooling.** ReLU commutes with the maximum, so `relu(max(y + bias))` equals pooling after ReLU. A
//! pooled value's gradient goes to the first (row-major) of its window's maxima, as in Keras and PyTorch;
//! candle's own maximum gives it to every tie, and ties are common where a window lies in the image's
//! empty background. An odd last row or column is dropped.
//!
//! Each image of a batch is one task for the worker threads, and the bias gradient adds the images' own
//! sums in image order, so results do not depend on the number of threads.

use std::sync::OnceLock;

use candle_core::{bail, CpuStorage, CustomOp3, Device, Layout, Shape, Storage, Tensor};
use rayon::prelude::*;

/// `relu(max over each 2 × 2 window of (conv3x3(x, weight) + bias))`: `x` (n, h, w, in), `weight`
/// (9 · in, out), `bias` (out) to (n, h / 2, w / 2, out).
pub fn conv3x3_relu_pool2(
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op3(
        &weight.contiguous()?,
        &bias.contiguous()?,
        ConvBlock::default(),
    )
}

/// One application of the block; it keeps what its backward pass needs.
#[derive(Default)]
struct ConvBlock {
    saved: OnceLock<Saved>,
}

struct Saved {
    /// The neighbourhood matrix (n · h · w, 9 · in).
    patches: Tensor,
    /// For each pooled value, the index in the convolution's output (n, h, w, out) of the value it
    /// took; [`INACTIVE`] where ReLU gave 0.
    source: Vec<u32>,
}

/// A pooled value that ReLU set to 0: it passes no gradient.
const INACTIVE: u32 = u32::MAX;

impl CustomOp3 for ConvBlock {
    fn name(&self) -> &'static str {
        "conv3x3_relu_pool2"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, weight, bias) = (
            contiguous_f32(s1, l1)?,
            contiguous_f32(s2, l2)?,
            contiguous_f32(s3, l3)?,
        );
        let (n, h, w, cin) = l1.shape().dims4()?;
        let (rows, cout) = l2.shape().dims2()?;
        if rows != 9 * cin || bias.len() != cout {
            bail!(
                "conv3x3_relu_pool2: a ({rows}, {cout}) weight and {} biases for {cin} input channels",
                bias.len()
            );
        }
        let (h2, w2) = (h / 2, w / 2);
        if h2 * w2 * cin * cout == 0 {
            bail!("conv3x3_relu_pool2: a {h} × {w} × {cin} image has no 2 × 2 window");
        }
        if n * h * w * cout > INACTIVE as usize {
            bail!("conv3x3_relu_pool2: a batch too large to index ({n} images)");
        }
        let patches = Tensor::from_vec(
            neighbourhoods(x, n, h, w, cin),
            (n * h * w, 9 * cin),
            &Device::Cpu,
        )?;
        let y = patches.matmul(&Tensor::from_slice(weight, (9 * cin, cout), &Device::Cpu)?)?;
        let (ys, yl) = y.storage_and_layout();
        let y = cpu_f32(&ys, yl)?;

        let window = [0, cout, w * cout, (w + 1) * cout];
        let mut out = vec![0f32; n * h2 * w2 * cout];
        let mut source = vec![INACTIVE; n * h2 * w2 * cout];
        out.par_chunks_mut(h2 * w2 * cout)
            .zip(source.par_chunks_mut(h2 * w2 * cout))
            .enumerate()
            .for_each(|(b, (out, source))| {
                let image = b * h * w * cout;
                for p in 0..h2 * w2 {
                    let corner = image + (2 * (p / w2) * w + 2 * (p % w2)) * cout;
                    for (k, bias) in bias.iter().enumerate() {
                        let first_max = window
                            .iter()
                            .map(|o| corner + o + k)
                            .reduce(|best, at| if y[at] > y[best] { at } else { best })
                            .expect("four pixels");
                        let v = y[first_max] + bias;
                        if v > 0.0 {
                            out[p * cout + k] = v;
                            source[p * cout + k] = first_max as u32;
                        }
                    }
                }
            });
        // A second forward pass through the same operation would be a caller's bug.
        if self.saved.set(Saved { patches, source }).is_err() {
            bail!("conv3x3_relu_pool2: one operation applied twice");
        }
        Ok((CpuStorage::F32(out), Shape::from((n, h2, w2, cout))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        weight: &Tensor,
        _bias: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let Some(saved) = self.saved.get() else {
            bail!("conv3x3_relu_pool2: backward before forward");
        };
        let (n, h, w, cin) = x.dims4()?;
        let cout = weight.dim(1)?;
        let per_image = (h / 2) * (w / 2) * cout;
        let grad_res = grad_res.contiguous()?;
        let (gs, gl) = grad_res.storage_and_layout();
        let g = cpu_f32(&gs, gl)?;

        // The convolution's output gradient: each pooled value's at the pixel it came from.
        let mut dy = vec![0f32; n * h * w * cout];
        let mut image_dbias = vec![0f32; n * cout];
        dy.par_chunks_mut(h * w * cout)
            .zip(image_dbias.par_chunks_mut(cout))
            .zip(
                saved
                    .source
                    .par_chunks(per_image)
                    .zip(g.par_chunks(per_image)),
            )
            .enumerate()
            .for_each(|(b, ((dy, dbias), (source, g)))| {
                let image = b * h * w * cout;
                for (q, (&s, &g)) in source.iter().zip(g).enumerate() {
                    if s != INACTIVE {
                        dy[s as usize - image] = g;
                        dbias[q % cout] += g;
                    }
                }
            });
        let mut dbias = vec![0f32; cout];
        for image in image_dbias.chunks_exact(cout) {
            for (d, s) in dbias.iter_mut().zip(image) {
                *d += s;
            }
        }
        let dy = Tensor::from_vec(dy, (n * h * w, cout), &Device::Cpu)?;
        let dweight = saved.patches.t()?.matmul(&dy)?;
        let dx = if x.track_op() {
            let dpatches = dy.matmul(&weight.detach().t()?)?;
            let (ps, pl) = dpatches.storage_and_layout();
            let dx = scatter_neighbourhoods(cpu_f32(&ps, pl)?, n, h, w, cin);
            Some(Tensor::from_vec(dx, (n, h, w, cin), &Device::Cpu)?)
        } else {
            None
        };
        Ok((
            dx,
            Some(dweight),
            Some(Tensor::from_vec(dbias, cout, &Device::Cpu)?),
        ))
    }
}

/// Each pixel's 3 × 3 neighbourhood of the images `x` (n, h, w, c) as one row (n · h · w, 9 · c);
/// outside the image reads 0.
fn neighbourhoods(x: &[f32], n: usize, h: usize, w: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; n * h * w * 9 * c];
    out.par_chunks_mut(h * w * 9 * c)
        .zip(x.par_chunks(h * w * c))
        .for_each(|(rows, image)| {
            for (p, row) in rows.chunks_exact_mut(9 * c).enumerate() {
                for (tap, dst) in row.chunks_exact_mut(c).enumerate() {
                    if let Some(src) = neighbour(p / w, p % w, tap, h, w) {
                        dst.copy_from_slice(&image[src * c..(src + 1) * c]);
                    }
                }
            }
        });
    out
}

/// The transpose of [`neighbourhoods`]: every pixel sums the entries of the rows that read it, in row
/// order.
fn scatter_neighbourhoods(rows: &[f32], n: usize, h: usize, w: usize, c: usize) -> Vec<f32> {
    let mut x = vec![0f32; n * h * w * c];
    x.par_chunks_mut(h * w * c)
        .zip(rows.par_chunks(h * w * 9 * c))
        .for_each(|(image, rows)| {
            for (p, row) in rows.chunks_exact(9 * c).enumerate() {
                for (tap, src) in row.chunks_exact(c).enumerate() {
                    if let Some(to) = neighbour(p / w, p % w, tap, h, w) {
                        for (d, s) in image[to * c..(to + 1) * c].iter_mut().zip(src) {
                            *d += s;
                        }
                    }
                }
            }
        });
    x
}

/// The pixel index (row · w + column) that tap `tap` (0..9, row-major) of pixel (i, j) reads, or `None`
/// in the padding.
fn neighbour(i: usize, j: usize, tap: usize, h: usize, w: usize) -> Option<usize> {
    let (r, c) = ((i + tap / 3).checked_sub(1)?, (j + tap % 3).checked_sub(1)?);
    (r < h && c < w).then_some(r * w + c)
}

/// The values of a contiguous `f32` CPU tensor.
fn contiguous_f32<'a>(storage: &'a CpuStorage, layout: &Layout) -> candle_core::Result<&'a [f32]> {
    let Some((start, end)) = layout.contiguous_offsets() else {
        bail!("conv3x3_relu_pool2 needs contiguous tensors");
    };
    Ok(&storage.as_slice::<f32>()?[start..end])
}

fn cpu_f32<'a>(storage: &'a Storage, layout: &Layout) -> candle_core::Result<&'a [f32]> {
    match storage {
        Storage::Cpu(cpu) => contiguous_f32(cpu, layout),
        _ => bail!("conv3x3_relu_pool2 runs on the CPU only"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(shape: &[usize], rng: &mut ChaCha8Rng) -> Tensor {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    }

    fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }

    /// The block against candle's own convolution, ReLU and pooling, values and the gradients of the
    /// input, the weights and the bias, on an odd-sized image (7 × 5: the last row and column are pooled
    /// away) with random values, so no window has a tie.
    #[test]
    fn the_block_equals_candles_convolution_relu_and_pooling_and_their_gradients() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (n, h, w, cin, cout) = (3, 7, 5, 4, 6);
        let x = Var::from_tensor(&random(&[n, h, w, cin], &mut rng)).unwrap();
        let weight = Var::from_tensor(&random(&[9 * cin, cout], &mut rng)).unwrap();
        let bias = Var::from_tensor(&random(&[cout], &mut rng)).unwrap();
        // A fixed random projection of the output makes the loss, so every output gets its own gradient.
        let probe = random(&[n, h / 2, w / 2, cout], &mut rng);

        let block = conv3x3_relu_pool2(&x, &weight, &bias).unwrap();

        // Our (9 · in, out) weight, taps row-major, as candle's (out, in, 3, 3) kernel.
        let kernel = weight
            .reshape((3, 3, cin, cout))
            .unwrap()
            .permute((3, 2, 0, 1))
            .unwrap();
        let activations = x
            .permute((0, 3, 1, 2))
            .unwrap()
            .conv2d(&kernel, 1, 1, 1, 1)
            .unwrap()
            .broadcast_add(&bias.reshape((1, cout, 1, 1)).unwrap())
            .unwrap()
            .relu()
            .unwrap()
            .permute((0, 2, 3, 1))
            .unwrap();
        // Pooled by reshaping and reducing: candle's `max_pool2d` routes gradients wrongly on odd sizes
        // (it upsamples the pooled map to the full size).
        let reference = activations
            .narrow(1, 0, h / 2 * 2)
            .unwrap()
            .narrow(2, 0, w / 2 * 2)
            .unwrap()
            .reshape((n, h / 2, 2, w / 2, 2, cout))
            .unwrap()
            .max(4)
            .unwrap()
            .max(2)
            .unwrap();
        assert_eq!(block.dims(), &[n, h / 2, w / 2, cout]);
        assert!(max_abs_diff(&block, &reference) < 1e-5);

        let loss = |t: &Tensor| (t * &probe).unwrap().sum_all().unwrap();
        let (gb, gr) = (
            loss(&block).backward().unwrap(),
            loss(&reference).backward().unwrap(),
        );
        for (name, var) in [("input", &x), ("weight", &weight), ("bias", &bias)] {
            let (b, r) = (gb.get(var).unwrap(), gr.get(var).unwrap());
            let d = max_abs_diff(b, r);
            assert!(d < 1e-4, "{name} gradient off by {d}");
            assert!(
                values(r).iter().any(|v| v.abs() > 1e-3),
                "{name}: no gradient"
            );
        }
    }

    /// Where a window holds equal maxima, one of them (the first) takes the whole gradient; where ReLU
    /// gives 0, nothing does.
    #[test]
    fn a_tied_window_passes_its_gradient_to_its_first_maximum_only() {
        let image = |v: [f32; 4]| {
            Var::from_tensor(&Tensor::from_vec(v.to_vec(), (1, 2, 2, 1), &Device::Cpu).unwrap())
                .unwrap()
        };
        // Only the centre tap: the convolution is the identity.
        let mut taps = vec![0f32; 9];
        taps[4] = 1.0;
        let weight =
            Var::from_tensor(&Tensor::from_vec(taps, (9, 1), &Device::Cpu).unwrap()).unwrap();
        let bias =
            Var::from_tensor(&Tensor::from_vec(vec![0.25f32], 1, &Device::Cpu).unwrap()).unwrap();

        let x = image([0.5, 0.5, 0.5, 0.1]);
        let out = conv3x3_relu_pool2(&x, &weight, &bias).unwrap();
        assert_eq!(values(&out), [0.75]);
        let grads = (out * 2.0).unwrap().sum_all().unwrap().backward().unwrap();
        assert_eq!(values(grads.get(&x).unwrap()), [2.0, 0.0, 0.0, 0.0]);
        assert_eq!(values(grads.get(&bias).unwrap()), [2.0]);

        let low = image([-0.5; 4]);
        let out = conv3x3_relu_pool2(&low, &weight, &bias).unwrap();
        assert_eq!(values(&out), [0.0]);
        let grads = out.sum_all().unwrap().backward().unwrap();
        assert_eq!(values(grads.get(&bias).unwrap()), [0.0]);
        assert_eq!(values(grads.get(&low).unwrap()), [0.0; 4]);
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let x = Tensor::zeros((1, 1, 1, 1), candle_core::DType::F32, &Device::Cpu).unwrap();
        let weight = Tensor::zeros((9, 2), candle_core::DType::F32, &Device::Cpu).unwrap();
        let bias = Tensor::zeros(2, candle_core::DType::F32, &Device::Cpu).unwrap();
        let e = conv3x3_relu_pool2(&x, &weight, &bias)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no 2 × 2 window"), "{e}");
        let x = Tensor::zeros((1, 4, 4, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let e = conv3x3_relu_pool2(&x, &weight, &bias)
            .unwrap_err()
            .to_string();
        assert!(e.contains("3 input channels"), "{e}");
    }
}
