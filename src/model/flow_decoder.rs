//! FlowNetS's refinement network (its decoder) on the encoder's layers, at
//! the preset's widths. From conv6: `predict_flow6` (3x3 conv to 2
//! channels); then per level l = 5, 4, 3, 2, with the skip layer
//! conv5_1, conv4_1, conv3_1, conv2:
//!
//! ```text
//! deconv_l   = crop(LeakyReLU(conv_transpose(x, k 4, s 2, p 1) + b), skip)
//! flow_up    = crop(conv_transpose(flow_{l+1}, k 4, s 2, p 1), skip)   (2 -> 2, no bias)
//! x          = concat(skip, deconv_l, flow_up)
//! flow_l     = predict_flow_l(x)                                       (3x3 conv to 2)
//! ```
//!
//! `crop` is FlowNetS's `crop_like` (top-left): doubling an odd size gives
//! one more than the skip. flow2 lies at conv2's resolution (1/4 of the
//! input). Flows are in input pixels divided by [`DIV_FLOW`] at every scale.
//!
//! Widths: FlowNetS's deconv5..deconv2 (512, 256, 128, 64, with encoder
//! widths 64..1024) are its skip layers' widths times 1, 1/2, 1/2, 1/2
//! (conv5_1 512, conv4_1 512, conv3_1 256, conv2 128); the same factors of
//! the preset's widths (rounded up) give the decoder of every preset, and
//! FlowNetS's own at the paper's widths. The deconvs carry a bias, as in the
//! original FlowNet (the PyTorch port drops it); the flow upsamplings do not.

use super::config::{NetworkConfig, CONV_LAYERS};
use super::params::{ParamInit, ParamSpec};
use crate::graph::{Graph, TensorId};
use anyhow::{ensure, Result};

/// FlowNet's `div_flow`: the network predicts flow / 20.
pub const DIV_FLOW: f32 = 20.0;

/// FlowNetS's multi-scale loss weights of flow6, flow5, flow4, flow3, flow2.
pub const SCALE_WEIGHTS: [f32; 5] = [0.32, 0.08, 0.02, 0.01, 0.005];

/// Names of the five predictions, coarse to fine.
pub const SCALE_NAMES: [&str; 5] = ["flow6", "flow5", "flow4", "flow3", "flow2"];

/// Refinement levels, coarse to fine: level number and the index in
/// [`CONV_LAYERS`] of its skip layer.
pub const LEVELS: [(usize, usize); 4] = [(5, 7), (4, 5), (3, 3), (2, 1)];

/// Index of conv6 in [`CONV_LAYERS`].
const CONV6: usize = 8;

/// Output channels of deconv5, deconv4, deconv3, deconv2 (see the module doc).
pub fn deconv_widths(cfg: &NetworkConfig) -> [usize; 4] {
    let w = &cfg.conv_widths;
    [w[7], w[5].div_ceil(2), w[3].div_ceil(2), w[1].div_ceil(2)]
}

/// Channels of the input of predict_flow6..predict_flow2 (conv6, then each concatenation).
pub fn predict_inputs(cfg: &NetworkConfig) -> [usize; 5] {
    let d = deconv_widths(cfg);
    let w = &cfg.conv_widths;
    let mut out = [w[CONV6], 0, 0, 0, 0];
    for (i, &(_, skip)) in LEVELS.iter().enumerate() {
        out[i + 1] = w[skip] + d[i] + 2;
    }
    out
}

/// Spatial size `(h, w)` of flow6..flow2: the sizes of conv6 and the skip layers.
pub fn flow_sizes(cfg: &NetworkConfig) -> [(usize, usize); 5] {
    let s = cfg.conv_output_sizes();
    [
        s[CONV6],
        s[LEVELS[0].1],
        s[LEVELS[1].1],
        s[LEVELS[2].1],
        s[LEVELS[3].1],
    ]
}

/// The decoder's parameters in PyTorch layout (`Conv2d [out, in, k, k]`,
/// `ConvTranspose2d [in, out, k, k]`) with PyTorch's default init bounds
/// (`1 / sqrt(fan_in)`, fan_in from dimension 1 times k^2, as PyTorch
/// computes it for both module types).
pub fn decoder_param_specs(cfg: &NetworkConfig) -> Vec<ParamSpec> {
    let mut specs = Vec::new();
    let mut push = |name: String, shape: Vec<usize>, fan_in: usize| {
        specs.push(ParamSpec {
            name,
            shape,
            init: ParamInit::Uniform(1.0 / (fan_in as f32).sqrt()),
        })
    };
    let d = deconv_widths(cfg);
    let ins = predict_inputs(cfg);
    push(
        "decoder.predict_flow6.weight".into(),
        vec![2, ins[0], 3, 3],
        ins[0] * 9,
    );
    push("decoder.predict_flow6.bias".into(), vec![2], ins[0] * 9);
    for (i, &(level, _)) in LEVELS.iter().enumerate() {
        push(
            format!("decoder.deconv{level}.weight"),
            vec![ins[i], d[i], 4, 4],
            d[i] * 16,
        );
        push(format!("decoder.deconv{level}.bias"), vec![d[i]], d[i] * 16);
        push(
            format!("decoder.upsampled_flow{}_to_{level}.weight", level + 1),
            vec![2, 2, 4, 4],
            2 * 16,
        );
        push(
            format!("decoder.predict_flow{level}.weight"),
            vec![2, ins[i + 1], 3, 3],
            ins[i + 1] * 9,
        );
        push(
            format!("decoder.predict_flow{level}.bias"),
            vec![2],
            ins[i + 1] * 9,
        );
    }
    specs
}

/// Records the decoder on the encoder's activations (`layers`, in
/// [`CONV_LAYERS`] order, as `build_encoder` returns them); `param` maps a
/// `decoder.*` name to its tensor. Returns flow6, flow5, flow4, flow3, flow2.
pub fn build_decoder(
    g: &mut Graph,
    layers: &[TensorId],
    param: &dyn Fn(&str) -> TensorId,
) -> Result<[TensorId; 5]> {
    ensure!(
        layers.len() == CONV_LAYERS.len(),
        "decoder: {} encoder layers given, {} expected",
        layers.len(),
        CONV_LAYERS.len()
    );
    let mut x = layers[CONV6];
    let mut flow = g.conv2d(
        x,
        param("decoder.predict_flow6.weight"),
        param("decoder.predict_flow6.bias"),
        1,
        1,
        false,
    )?;
    let mut flows = [flow; 5];
    for (i, &(level, skip)) in LEVELS.iter().enumerate() {
        let skip = layers[skip];
        let (h, w) = (g.shape(skip)[2], g.shape(skip)[3]);
        let deconv = g.conv_transpose2d(
            x,
            param(&format!("decoder.deconv{level}.weight")),
            Some(param(&format!("decoder.deconv{level}.bias"))),
            2,
            1,
            true,
        )?;
        let deconv = crop_to(g, deconv, h, w)?;
        let up = g.conv_transpose2d(
            flow,
            param(&format!(
                "decoder.upsampled_flow{}_to_{level}.weight",
                level + 1
            )),
            None,
            2,
            1,
            false,
        )?;
        let up = crop_to(g, up, h, w)?;
        x = g.concat(&[skip, deconv, up])?;
        flow = g.conv2d(
            x,
            param(&format!("decoder.predict_flow{level}.weight")),
            param(&format!("decoder.predict_flow{level}.bias")),
            1,
            1,
            false,
        )?;
        flows[i + 1] = flow;
    }
    Ok(flows)
}

/// `crop_like`, recorded only where the sizes differ.
fn crop_to(g: &mut Graph, x: TensorId, h: usize, w: usize) -> Result<TensorId> {
    let s = g.shape(x);
    ensure!(
        s[2] >= h && s[3] >= w,
        "decoder: an upsampled map of {}x{} is smaller than its skip {h}x{w}",
        s[2],
        s[3]
    );
    if s[2] == h && s[3] == w {
        Ok(x)
    } else {
        g.crop(x, h, w)
    }
}
