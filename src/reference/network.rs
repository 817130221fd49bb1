//! f64 reference of the whole UVO network (no dropout), forward and
//! backward, built from the per-op references; the oracle of
//! `model::network`. Images `[B, T+1, 3, H, W]`, outputs `[B, T, 12]`, LSTM
//! state starting at zero.
//!
//! With `batch_norm` each conv has no bias and is followed by batch norm
//! and LeakyReLU: [`forward`] normalises with the batch's statistics
//! (training), [`forward_inference`] with the running ones (unfolded, so it
//! checks the folding of `Parameters::folded`). With `standardised_targets`
//! fc2's outputs pass the fixed output layer.

use super::batch_norm::{self as bn, BnForward, BnShape};
use super::{conv2d, elementwise, gemm, lstm, pool};
use crate::model::config::{CONV_LAYERS, LEAKY_SLOPE, OUTPUT_WIDTH};
use crate::model::params::{TARGET_MEAN, TARGET_STD};
use crate::model::Parameters;
use crate::ops::conv2d::Conv2dShape;

pub struct Cache {
    batch: usize,
    steps: usize,
    conv_shapes: Vec<Conv2dShape>,
    conv_inputs: Vec<Vec<f64>>,
    conv_pre: Vec<Vec<f64>>,
    /// Per layer with batch norm: its forward (the conv output is its input).
    bn: Vec<Option<BnForward>>,
    lstm_inputs: Vec<Vec<f64>>,
    lstm_fwd: Vec<lstm::LstmForward>,
    head_in: Vec<f64>,
    fc1_pre: Vec<f64>,
    fc1_act: Vec<f64>,
}

fn param(p: &Parameters, name: &str) -> Vec<f64> {
    p.get(name)
        .unwrap_or_else(|| panic!("parameter {name}"))
        .data
        .iter()
        .map(|&v| v as f64)
        .collect()
}

fn buffer(p: &Parameters, name: &str) -> Vec<f64> {
    p.buffer(name)
        .unwrap_or_else(|| panic!("buffer {name}"))
        .data
        .iter()
        .map(|&v| v as f64)
        .collect()
}

impl Cache {
    /// Per batch-normalised layer the batch mean and biased variance, and
    /// the number of values per channel.
    pub fn batch_statistics(&self) -> Vec<(Vec<f64>, Vec<f64>, usize)> {
        self.bn
            .iter()
            .zip(&self.conv_shapes)
            .filter_map(|(f, s)| {
                f.as_ref().map(|f| {
                    (
                        f.mean.clone(),
                        f.var.clone(),
                        s.batch * s.out_h() * s.out_w(),
                    )
                })
            })
            .collect()
    }
}

/// The forward in inference mode: batch norm with the running statistics.
pub fn forward_inference(p: &Parameters, images: &[f64], batch: usize, steps: usize) -> Vec<f64> {
    run(p, images, batch, steps, false).0
}

/// The forward in training mode (batch statistics).
pub fn forward(p: &Parameters, images: &[f64], batch: usize, steps: usize) -> (Vec<f64>, Cache) {
    run(p, images, batch, steps, true)
}

fn lstm_weights(p: &Parameters, l: usize) -> lstm::LstmWeights {
    lstm::LstmWeights {
        w_ih: param(p, &format!("lstm.weight_ih_l{l}")),
        w_hh: param(p, &format!("lstm.weight_hh_l{l}")),
        b_ih: param(p, &format!("lstm.bias_ih_l{l}")),
        b_hh: param(p, &format!("lstm.bias_hh_l{l}")),
    }
}

fn run(
    p: &Parameters,
    images: &[f64],
    batch: usize,
    steps: usize,
    training: bool,
) -> (Vec<f64>, Cache) {
    let cfg = &p.config;
    let (h, w) = (cfg.image_height, cfg.image_width);
    let plane = h * w;
    let mut x = vec![0.0; batch * steps * 6 * plane];
    for b in 0..batch {
        for t in 0..steps {
            for c in 0..6 {
                let frame = b * (steps + 1) + t + c / 3;
                let src = &images[(frame * 3 + c % 3) * plane..][..plane];
                x[((b * steps + t) * 6 + c) * plane..][..plane].copy_from_slice(src);
            }
        }
    }
    let (mut ih, mut iw, mut ic) = (h, w, 6);
    let mut cache = Cache {
        batch,
        steps,
        conv_shapes: vec![],
        conv_inputs: vec![],
        conv_pre: vec![],
        bn: vec![],
        lstm_inputs: vec![],
        lstm_fwd: vec![],
        head_in: vec![],
        fc1_pre: vec![],
        fc1_act: vec![],
    };
    for (i, &(layer, k, stride)) in CONV_LAYERS.iter().enumerate() {
        let s = Conv2dShape {
            batch: batch * steps,
            in_channels: ic,
            in_h: ih,
            in_w: iw,
            out_channels: cfg.conv_widths[i],
            kernel_h: k,
            kernel_w: k,
            stride,
            padding: k / 2,
        };
        let weight = param(p, &format!("encoder.{layer}.weight"));
        let (z, y) = if cfg.batch_norm {
            let z = conv2d::forward_linear(&s, &x, &weight, &vec![0.0; s.out_channels]);
            let bs = BnShape {
                batch: s.batch,
                channels: s.out_channels,
                plane: s.out_h() * s.out_w(),
            };
            let (gamma, beta) = (
                param(p, &format!("encoder.{layer}.bn.weight")),
                param(p, &format!("encoder.{layer}.bn.bias")),
            );
            if training {
                let f = bn::forward(bs, &z, &gamma, &beta, true);
                let y = f.y.clone();
                cache.bn.push(Some(f));
                (z, y)
            } else {
                let (rm, rv) = (
                    buffer(p, &format!("encoder.{layer}.bn.running_mean")),
                    buffer(p, &format!("encoder.{layer}.bn.running_var")),
                );
                let n = bn::inference(bs, &z, &gamma, &beta, &rm, &rv);
                cache.bn.push(None);
                (z, n.iter().map(|&v| conv2d::leaky_relu(v)).collect())
            }
        } else {
            let z = conv2d::forward_linear(
                &s,
                &x,
                &weight,
                &param(p, &format!("encoder.{layer}.bias")),
            );
            let y: Vec<f64> = z.iter().map(|&v| conv2d::leaky_relu(v)).collect();
            cache.bn.push(None);
            (z, y)
        };
        cache.conv_shapes.push(s);
        cache.conv_inputs.push(std::mem::replace(&mut x, y));
        cache.conv_pre.push(z);
        (ih, iw, ic) = (s.out_h(), s.out_w(), s.out_channels);
    }
    let mut seq = pool::global_avg_pool(&x, batch * steps * ic, ih * iw);
    let hid = cfg.lstm_hidden;
    let mut input = ic;
    for l in 0..cfg.lstm_layers {
        let d = lstm::LstmDims {
            batch,
            steps,
            input,
            hidden: hid,
        };
        let zeros = vec![0.0; batch * hid];
        let f = lstm::forward(d, &seq, &lstm_weights(p, l), &zeros, &zeros);
        cache
            .lstm_inputs
            .push(std::mem::replace(&mut seq, f.y.clone()));
        cache.lstm_fwd.push(f);
        input = hid;
    }
    let rows = batch * steps;
    let z1 = gemm::linear(
        rows,
        hid,
        cfg.fc_width,
        &seq,
        &param(p, "head.fc1.weight"),
        &param(p, "head.fc1.bias"),
    );
    let a1 = elementwise::leaky_relu(&z1, LEAKY_SLOPE as f64);
    let mut out = gemm::linear(
        rows,
        cfg.fc_width,
        OUTPUT_WIDTH,
        &a1,
        &param(p, "head.fc2.weight"),
        &param(p, "head.fc2.bias"),
    );
    if cfg.standardised_targets {
        out = bn::destandardise(&out, &buffer(p, TARGET_MEAN), &buffer(p, TARGET_STD));
    }
    cache.head_in = seq;
    cache.fc1_pre = z1;
    cache.fc1_act = a1;
    (out, cache)
}

/// Gradients of `sum(outputs * grad_outputs)` for every parameter, in parameter order.
pub fn backward(p: &Parameters, cache: &Cache, grad_outputs: &[f64]) -> Vec<Vec<f64>> {
    let cfg = &p.config;
    let (batch, steps) = (cache.batch, cache.steps);
    let rows = batch * steps;
    let hid = cfg.lstm_hidden;
    let mut grads: Vec<(String, Vec<f64>)> = Vec::new();
    let grad_raw = if cfg.standardised_targets {
        bn::destandardise_backward(grad_outputs, &buffer(p, TARGET_STD))
    } else {
        grad_outputs.to_vec()
    };
    let (da1, dw2, db2) = gemm::linear_backward(
        rows,
        cfg.fc_width,
        OUTPUT_WIDTH,
        &cache.fc1_act,
        &param(p, "head.fc2.weight"),
        &grad_raw,
    );
    let dz1 = elementwise::leaky_relu_backward(&cache.fc1_pre, &da1, LEAKY_SLOPE as f64);
    let (mut dseq, dw1, db1) = gemm::linear_backward(
        rows,
        hid,
        cfg.fc_width,
        &cache.head_in,
        &param(p, "head.fc1.weight"),
        &dz1,
    );
    grads.push(("head.fc1.weight".into(), dw1));
    grads.push(("head.fc1.bias".into(), db1));
    grads.push(("head.fc2.weight".into(), dw2));
    grads.push(("head.fc2.bias".into(), db2));
    for l in (0..cfg.lstm_layers).rev() {
        let input = if l == 0 { cfg.feature_width() } else { hid };
        let d = lstm::LstmDims {
            batch,
            steps,
            input,
            hidden: hid,
        };
        let zeros = vec![0.0; batch * hid];
        let g = lstm::backward(
            d,
            &cache.lstm_inputs[l],
            &lstm_weights(p, l),
            &cache.lstm_fwd[l],
            &dseq,
            &zeros,
            &zeros,
        );
        grads.push((format!("lstm.weight_ih_l{l}"), g.w_ih));
        grads.push((format!("lstm.weight_hh_l{l}"), g.w_hh));
        grads.push((format!("lstm.bias_ih_l{l}"), g.b_ih));
        grads.push((format!("lstm.bias_hh_l{l}"), g.b_hh));
        dseq = g.x;
    }
    let last = cache.conv_shapes.last().expect("nine convs");
    let mut dy = pool::global_avg_pool_backward(&dseq, last.out_h() * last.out_w());
    for (i, &(layer, _, _)) in CONV_LAYERS.iter().enumerate().rev() {
        let s = &cache.conv_shapes[i];
        let dz = match &cache.bn[i] {
            Some(f) => {
                let bs = BnShape {
                    batch: s.batch,
                    channels: s.out_channels,
                    plane: s.out_h() * s.out_w(),
                };
                let g = bn::backward(
                    bs,
                    &cache.conv_pre[i],
                    &param(p, &format!("encoder.{layer}.bn.weight")),
                    f,
                    &dy,
                    true,
                );
                grads.push((format!("encoder.{layer}.bn.weight"), g.gamma));
                grads.push((format!("encoder.{layer}.bn.bias"), g.beta));
                g.x
            }
            None => conv2d::activation_backward(&cache.conv_pre[i], &dy, true),
        };
        let (dw, db) = conv2d::backward_weight(s, &cache.conv_inputs[i], &dz);
        grads.push((format!("encoder.{layer}.weight"), dw));
        if cache.bn[i].is_none() {
            grads.push((format!("encoder.{layer}.bias"), db));
        }
        if i > 0 {
            dy = conv2d::backward_data(s, &dz, &param(p, &format!("encoder.{layer}.weight")));
        }
    }
    p.names
        .iter()
        .map(|n| {
            grads
                .iter()
                .find(|(g, _)| g == n)
                .map(|(_, v)| v.clone())
                .unwrap_or_else(|| panic!("no gradient for {n}"))
        })
        .collect()
}
