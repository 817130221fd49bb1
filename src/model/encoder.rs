//! The FlowNetS-shaped encoder on the graph: the nine convolutions of
//! [`CONV_LAYERS`], each followed by LeakyReLU(0.1) — with `batch_norm`, a
//! conv without bias, then training batch norm with the LeakyReLU fused
//! (PyTorch `Conv2d(bias=False) -> BatchNorm2d -> LeakyReLU`). Shared by the
//! odometry network (which pools the last layer's features) and by flow
//! pretraining (whose decoder reads the intermediate layers as skip
//! connections).
//!
//! Batch norm here always normalises with the batch's statistics (training
//! mode). Inference does not record it: it runs the plain encoder on
//! parameters whose running statistics were folded into the convs
//! ([`super::params::Parameters::folded`]).

use super::config::{NetworkConfig, CONV_LAYERS};
use super::layers::{BatchNorm, ConvNoBias};
use crate::graph::{Graph, TensorId};
use crate::ops::conv2d_op::Conv2d;
use anyhow::Result;

/// The recorded encoder.
#[derive(Clone, Debug)]
pub struct Encoder {
    /// Every layer's activation in [`CONV_LAYERS`] order (the last is conv6).
    pub layers: Vec<TensorId>,
    /// With `batch_norm`: per layer the batch statistics `[2, C]` (mean,
    /// biased variance) that the running statistics are updated from (see
    /// `ops::batch_norm::running_update`); empty otherwise.
    pub batch_stats: Vec<TensorId>,
}

/// Records the encoder on `pairs [N, 6, H, W]`; `param` maps a parameter name
/// (`encoder.conv1.weight`, `encoder.conv1.bn.weight`, ...) to its tensor.
/// Returns every layer's activation in [`CONV_LAYERS`] order (the last one is
/// conv6). A caller that trains with batch norm and keeps running
/// statistics uses [`build_encoder_with_stats`].
pub fn build_encoder(
    g: &mut Graph,
    cfg: &NetworkConfig,
    pairs: TensorId,
    param: &dyn Fn(&str) -> TensorId,
) -> Result<Vec<TensorId>> {
    Ok(build_encoder_with_stats(g, cfg, pairs, param)?.layers)
}

/// [`build_encoder`], also returning the batch statistics of each batch norm.
pub fn build_encoder_with_stats(
    g: &mut Graph,
    cfg: &NetworkConfig,
    pairs: TensorId,
    param: &dyn Fn(&str) -> TensorId,
) -> Result<Encoder> {
    debug_assert_eq!(cfg.conv_widths.len(), CONV_LAYERS.len());
    let mut x = pairs;
    let mut layers = Vec::with_capacity(CONV_LAYERS.len());
    let mut batch_stats = Vec::new();
    for &(layer, k, stride) in CONV_LAYERS.iter() {
        let w = param(&format!("encoder.{layer}.weight"));
        if cfg.batch_norm {
            let z = g.apply1(
                ConvNoBias {
                    stride,
                    padding: k / 2,
                },
                &[x, w],
            )?;
            let outs = g.apply(
                BatchNorm { leaky: true },
                &[
                    z,
                    param(&format!("encoder.{layer}.bn.weight")),
                    param(&format!("encoder.{layer}.bn.bias")),
                ],
            )?;
            x = outs[0];
            batch_stats.push(outs[1]);
        } else {
            x = g.apply1(
                Conv2d {
                    stride,
                    padding: k / 2,
                    leaky: true,
                },
                &[x, w, param(&format!("encoder.{layer}.bias"))],
            )?;
        }
        layers.push(x);
    }
    Ok(Encoder {
        layers,
        batch_stats,
    })
}
