//! `uvo forward`: run a checkpoint on images from a safetensors file and
//! write the raw outputs (and optionally every parameter's gradient).

use super::checkpoint::Checkpoint;
use super::config::OUTPUT_WIDTH;
use super::network::{Network, NetworkOptions};
use super::tensor_file::TensorFile;
use super::HostTensor;
use crate::gpu::Gpu;
use anyhow::{bail, Result};
use std::path::Path;

pub const IMAGES: &str = "images";
pub const GRAD_OUTPUTS: &str = "grad_outputs";
pub const OUTPUTS: &str = "outputs";

/// Reads `images [B, T+1, 3, H, W]` (and `grad_outputs [B, T, 12]` when
/// `grad`), runs the network with the LSTM state at zero and writes
/// `outputs [B, T, 12]` (and the gradient of `sum(outputs * grad_outputs)`
/// under each parameter's name) to `output`, atomically.
///
/// Without `grad` the network runs in inference mode (batch norm with the
/// running statistics, folded; target statistics folded into fc2); with
/// `grad` it is the training network, so batch norm normalises with the
/// statistics of the file's batch (PyTorch's `model.train()`), and the
/// gradients are those of the checkpoint's own parameters.
pub fn run(checkpoint: &Path, input: &Path, output: &Path, grad: bool) -> Result<()> {
    let ck = Checkpoint::load(checkpoint)?;
    let cfg = &ck.params.config;
    let x = TensorFile::read(input)?;
    let images = x.f32(IMAGES, input)?;
    let s = &images.shape;
    if s.len() != 5 || s[1] < 2 || s[2] != 3 || s[3] != cfg.image_height || s[4] != cfg.image_width
    {
        bail!(
            "{}: tensor {IMAGES} has shape {s:?}; the checkpoint needs [B, T+1 >= 2, 3, {}, {}]",
            input.display(),
            cfg.image_height,
            cfg.image_width
        );
    }
    let (batch, steps) = (s[0], s[1] - 1);
    if batch == 0 {
        bail!("{}: tensor {IMAGES} has an empty batch", input.display());
    }
    let grad_outputs = if grad {
        let g = x.f32(GRAD_OUTPUTS, input)?;
        if g.shape != [batch, steps, OUTPUT_WIDTH] {
            bail!("{}: tensor {GRAD_OUTPUTS} has shape {:?}, expected [{batch}, {steps}, {OUTPUT_WIDTH}]", input.display(), g.shape);
        }
        Some(g)
    } else {
        None
    };
    if let Some(bad) = images.data.iter().position(|v| !v.is_finite()) {
        bail!(
            "{}: tensor {IMAGES} holds a non-finite value at flat index {bad}",
            input.display()
        );
    }
    let gpu = Gpu::shared()?;
    let net = Network::new(
        &gpu,
        cfg,
        batch,
        steps,
        NetworkOptions {
            backward: grad,
            ..Default::default()
        },
    )?;
    net.set_parameters(&ck.params)?;
    net.write_images(&images.data)?;
    net.forward()?;
    let mut y = TensorFile::default();
    y.insert_f32(
        OUTPUTS,
        HostTensor::new(vec![batch, steps, OUTPUT_WIDTH], net.outputs()?),
    );
    if let Some(g) = grad_outputs {
        net.write_grad_outputs(&g.data)?;
        net.backward()?;
        let grads = net.gradients()?;
        for (name, t) in grads.names.into_iter().zip(grads.tensors) {
            y.insert_f32(name, t);
        }
    }
    y.write(output)
}
