//! f64 forward of the flow network of `model::flow_network` (encoder,
//! FlowNetS decoder, multi-scale weighted EPE), built from the per-op
//! references: the oracle the whole-network gradient check differentiates
//! by finite differences.

use super::{conv2d, conv_transpose2d, epe, layout};
use crate::model::config::CONV_LAYERS;
use crate::model::flow_decoder::{LEVELS, SCALE_WEIGHTS};
use crate::model::Parameters;
use crate::ops::conv2d::Conv2dShape;
use crate::ops::conv_transpose2d::ConvTranspose2dShape;
use crate::ops::epe_loss::EPE_EPS;

/// An NCHW activation with its shape.
#[derive(Clone)]
struct Map {
    c: usize,
    h: usize,
    w: usize,
    data: Vec<f64>,
}

pub struct FlowForward {
    pub loss: f64,
    /// Weighted EPE per scale, flow6..flow2.
    pub epe: [f64; 5],
    /// flow6..flow2, `[N, 2, h, w]`.
    pub flows: Vec<Vec<f64>>,
}

fn param(p: &Parameters, name: &str) -> Vec<f64> {
    p.get(name)
        .unwrap_or_else(|| panic!("parameter {name}"))
        .data
        .iter()
        .map(|&v| v as f64)
        .collect()
}

fn conv(
    p: &Parameters,
    n: usize,
    x: &Map,
    name: &str,
    k: usize,
    stride: usize,
    leaky: bool,
) -> Map {
    let w = p
        .get(&format!("{name}.weight"))
        .unwrap_or_else(|| panic!("parameter {name}.weight"));
    let s = Conv2dShape {
        batch: n,
        in_channels: x.c,
        in_h: x.h,
        in_w: x.w,
        out_channels: w.shape[0],
        kernel_h: k,
        kernel_w: k,
        stride,
        padding: k / 2,
    };
    let data = conv2d::forward(
        &s,
        &x.data,
        &param(p, &format!("{name}.weight")),
        &param(p, &format!("{name}.bias")),
        leaky,
    );
    Map {
        c: s.out_channels,
        h: s.out_h(),
        w: s.out_w(),
        data,
    }
}

fn deconv(p: &Parameters, n: usize, x: &Map, name: &str, bias: bool, leaky: bool) -> Map {
    let w = p
        .get(&format!("{name}.weight"))
        .unwrap_or_else(|| panic!("parameter {name}.weight"));
    let s = ConvTranspose2dShape {
        batch: n,
        in_channels: x.c,
        in_h: x.h,
        in_w: x.w,
        out_channels: w.shape[1],
        kernel: 4,
        stride: 2,
        padding: 1,
    };
    let b = if bias {
        param(p, &format!("{name}.bias"))
    } else {
        Vec::new()
    };
    let data =
        conv_transpose2d::forward(&s, &x.data, &param(p, &format!("{name}.weight")), &b, leaky);
    Map {
        c: s.out_channels,
        h: s.out_h(),
        w: s.out_w(),
        data,
    }
}

fn crop(n: usize, x: &Map, h: usize, w: usize) -> Map {
    Map {
        c: x.c,
        h,
        w,
        data: layout::crop(n, x.c, x.h, x.w, &x.data, h, w),
    }
}

/// `pairs [n, 6, H, W]`; per scale `targets [n, 2, h, w]` and `weights [n, h, w]`.
pub fn forward(
    p: &Parameters,
    n: usize,
    pairs: &[f64],
    targets: &[Vec<f64>],
    weights: &[Vec<f64>],
) -> FlowForward {
    let cfg = &p.config;
    let mut x = Map {
        c: 6,
        h: cfg.image_height,
        w: cfg.image_width,
        data: pairs.to_vec(),
    };
    let mut layers = Vec::new();
    for &(layer, k, stride) in CONV_LAYERS.iter() {
        x = conv(p, n, &x, &format!("encoder.{layer}"), k, stride, true);
        layers.push(x.clone());
    }
    let mut flow = conv(p, n, &x, "decoder.predict_flow6", 3, 1, false);
    let mut flows = vec![flow.clone()];
    for &(level, skip) in LEVELS.iter() {
        let skip = &layers[skip];
        let de = crop(
            n,
            &deconv(p, n, &x, &format!("decoder.deconv{level}"), true, true),
            skip.h,
            skip.w,
        );
        let up = crop(
            n,
            &deconv(
                p,
                n,
                &flow,
                &format!("decoder.upsampled_flow{}_to_{level}", level + 1),
                false,
                false,
            ),
            skip.h,
            skip.w,
        );
        let channels = [skip.c, de.c, up.c];
        x = Map {
            c: channels.iter().sum(),
            h: skip.h,
            w: skip.w,
            data: layout::concat(
                n,
                &channels,
                skip.h * skip.w,
                &[&skip.data, &de.data, &up.data],
            ),
        };
        flow = conv(
            p,
            n,
            &x,
            &format!("decoder.predict_flow{level}"),
            3,
            1,
            false,
        );
        flows.push(flow.clone());
    }
    let mut e = [0.0; 5];
    let mut loss = 0.0;
    for s in 0..5 {
        e[s] = epe::weighted_epe(
            n,
            flows[s].h * flows[s].w,
            &flows[s].data,
            &targets[s],
            &weights[s],
            EPE_EPS as f64,
        );
        loss += SCALE_WEIGHTS[s] as f64 * e[s];
    }
    FlowForward {
        loss,
        epe: e,
        flows: flows.into_iter().map(|m| m.data).collect(),
    }
}
