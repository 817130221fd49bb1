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

use super::config::CONV_LAYERS;
use super::params::Parameters;
use super::tensor_file::TensorFile;
use anyhow::{bail, Result};
use std::path::Path;

/// Replaces the encoder's weights and biases with the file's; returns how
/// many tensors were loaded.
pub fn load_encoder(params: &mut Parameters, path: &Path) -> Result<usize> {
    let f = TensorFile::read(path)?;
    let mut loaded = 0;
    for (layer, _, _) in CONV_LAYERS {
        for part in ["weight", "bias"] {
            let name = format!("encoder.{layer}.{part}");
            let t = f.f32(&name, path)?;
            let want = &params.get(&name).expect("encoder parameter").shape;
            if &t.shape != want {
                bail!(
                    "{}: tensor {name} has shape {:?} but the network config needs {:?} (is the config's conv_widths the FlowNetS one?)",
                    path.display(),
                    t.shape,
                    want
                );
            }
            params.set(&name, t.clone())?;
            loaded += 1;
        }
    }
    Ok(loaded)
}
