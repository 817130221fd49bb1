//! Initialising the encoder from FlowNetS weights.
//!
//! Expected file: safetensors holding float32 `encoder.<layer>.weight`
//! `[out, 6 or in, k, k]` and `encoder.<layer>.bias` `[out]` for the nine
//! layers conv1, conv2, conv3, conv3_1, conv4, conv4_1, conv5, conv5_1, conv6
//! (the names and layouts of our own checkpoints, so a uvo checkpoint works
//! too). `tools/convert_flownets.py` writes such a file from a PyTorch
//! FlowNetS `.pth`/`.pth.tar` (folding batch norm into the convolution for the
//! FlowNetS-BN variant). Every conv layer must be present with the shape the
//! config needs; other tensors in the file are ignored.
//!
//! Batch norm: a file whose encoder has batch norm holds, per layer,
//! `encoder.<layer>.weight` (no bias), `encoder.<layer>.bn.weight`,
//! `.bn.bias`, `.bn.running_mean`, `.bn.running_var` (float32 `[out]`) and
//! optionally `.bn.num_batches_tracked` (int64), as our checkpoints and
//! PyTorch's `state_dict` name them. The rule:
//! - config with `batch_norm`, file with batch norm: all of them are loaded
//!   (the step counter becomes the largest of the file's, 0 if absent);
//! - config with `batch_norm`, file without (`encoder.conv1.bn.weight`
//!   absent): refused — a plain conv's bias has no batch-norm counterpart;
//! - config without `batch_norm`, file with batch norm (no
//!   `encoder.<layer>.bias`, `.bn.weight` present): the running statistics
//!   are folded into the conv weights and bias, the network inference
//!   would run (the same folding the converter does for FlowNetS-BN).

use super::checkpoint::read_counter;
use super::config::CONV_LAYERS;
use super::params::{HostTensor, Parameters};
use super::tensor_file::TensorFile;
use anyhow::{bail, Result};
use std::path::Path;

fn checked<'a>(
    f: &'a TensorFile,
    path: &Path,
    name: &str,
    want: &[usize],
) -> Result<&'a HostTensor> {
    let t = f.f32(name, path)?;
    if t.shape != want {
        bail!(
            "{}: tensor {name} has shape {:?} but the network config needs {:?} (is the config's conv_widths the FlowNetS one?)",
            path.display(),
            t.shape,
            want
        );
    }
    Ok(t)
}

/// Replaces the encoder's weights and biases (and, with batch norm, its
/// scale, shift and running statistics) with the file's; returns how many
/// tensors were loaded.
pub fn load_encoder(params: &mut Parameters, path: &Path) -> Result<usize> {
    let f = TensorFile::read(path)?;
    f.check_finite(path)?;
    let file_has_bn = f.tensors.contains_key("encoder.conv1.bn.weight");
    let cfg_bn = params.config.batch_norm;
    if cfg_bn && !file_has_bn {
        bail!(
            "{}: the network config has batch_norm = true but the file has no encoder.conv1.bn.weight (an encoder without batch norm); \
             use a config with batch_norm = false for this file, or a file pretrained with batch norm",
            path.display()
        );
    }
    let mut loaded = 0;
    let mut counter = 0u64;
    for (i, (layer, _, _)) in CONV_LAYERS.iter().enumerate() {
        let c = params.config.conv_widths[i];
        let wname = format!("encoder.{layer}.weight");
        let want = params.get(&wname).expect("encoder parameter").shape.clone();
        let w = checked(&f, path, &wname, &want)?.clone();
        let bn =
            |part: &str| checked(&f, path, &format!("encoder.{layer}.bn.{part}"), &[c]).cloned();
        if cfg_bn {
            params.set(&wname, w)?;
            params.set(&format!("encoder.{layer}.bn.weight"), bn("weight")?)?;
            params.set(&format!("encoder.{layer}.bn.bias"), bn("bias")?)?;
            params.set_buffer(
                &format!("encoder.{layer}.bn.running_mean"),
                bn("running_mean")?,
            )?;
            params.set_buffer(
                &format!("encoder.{layer}.bn.running_var"),
                bn("running_var")?,
            )?;
            let count_name = format!("encoder.{layer}.bn.num_batches_tracked");
            if f.tensors.contains_key(&count_name) {
                counter = counter.max(read_counter(&f, &count_name, path)?);
            }
            loaded += 5;
            continue;
        }
        let bname = format!("encoder.{layer}.bias");
        if f.tensors.contains_key(&bname) || !file_has_bn {
            params.set(&wname, w)?;
            params.set(&bname, checked(&f, path, &bname, &[c])?.clone())?;
            loaded += 2;
            continue;
        }
        // A batch-norm file into a plain network: fold the inference-mode batch norm.
        let f64s = |t: &HostTensor| t.data.iter().map(|&v| v as f64).collect::<Vec<f64>>();
        let (rm, rv) = (bn("running_mean")?, bn("running_var")?);
        if let Some(j) = rv.data.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            bail!(
                "{}: encoder.{layer}.bn.running_var[{j}] = {} must be finite and non-negative",
                path.display(),
                rv.data[j]
            );
        }
        let (wf, bf) = crate::ops::batch_norm::fold_into_conv(
            &f64s(&w),
            &f64s(&bn("weight")?),
            &f64s(&bn("bias")?),
            &f64s(&rm),
            &f64s(&rv),
        );
        params.set(
            &wname,
            HostTensor::new(want, wf.iter().map(|&v| v as f32).collect()),
        )?;
        params.set(
            &bname,
            HostTensor::new(vec![c], bf.iter().map(|&v| v as f32).collect()),
        )?;
        loaded += 5;
    }
    if cfg_bn {
        params.batches_tracked = counter;
        params
            .validate_buffers()
            .map_err(|e| anyhow::anyhow!("{}: {e:#}", path.display()))?;
    }
    Ok(loaded)
}
