//! The FlowNetS-shaped encoder on the graph: the nine convolutions of
//! [`CONV_LAYERS`], each followed by LeakyReLU(0.1). Shared by the odometry
//! network (which pools the last layer's features) and by flow pretraining
//! (whose decoder reads the intermediate layers as skip connections).

use super::config::{NetworkConfig, CONV_LAYERS};
use super::layers::ConvLeaky;
use crate::graph::{Graph, TensorId};
use anyhow::Result;

/// Records the encoder on `pairs [N, 6, H, W]`; `param` maps a parameter name
/// (`encoder.conv1.weight`, ...) to its tensor. Returns every layer's
/// activation in [`CONV_LAYERS`] order (the last one is conv6).
pub fn build_encoder(g: &mut Graph, cfg: &NetworkConfig, pairs: TensorId, param: &dyn Fn(&str) -> TensorId) -> Result<Vec<TensorId>> {
    debug_assert_eq!(cfg.conv_widths.len(), CONV_LAYERS.len());
    let mut x = pairs;
    let mut layers = Vec::with_capacity(CONV_LAYERS.len());
    for &(layer, k, stride) in CONV_LAYERS.iter() {
        x = g.apply1(ConvLeaky { stride, padding: k / 2 }, &[x, param(&format!("encoder.{layer}.weight")), param(&format!("encoder.{layer}.bias"))])?;
        layers.push(x);
    }
    Ok(layers)
}
