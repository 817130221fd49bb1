//! conv2d in plain f64 (NCHW, weights `[Co, Ci, Kh, Kw]`, zero padding): the
//! oracle for the GPU kernels of `ops::conv2d`. Written as the textbook
//! loops so that it is obviously right, not fast.

use crate::ops::conv2d::Conv2dShape;

/// LeakyReLU slope for negative inputs: the network's one constant.
pub const LEAKY_SLOPE: f64 = crate::ops::elementwise::LEAKY_SLOPE as f64;

pub fn leaky_relu(v: f64) -> f64 {
    if v < 0.0 {
        LEAKY_SLOPE * v
    } else {
        v
    }
}

/// Derivative of [`leaky_relu`] at the pre-activation `z` (1 at z = 0, as
/// the kernels' `z < 0` test gives).
pub fn leaky_relu_grad(z: f64) -> f64 {
    if z < 0.0 {
        LEAKY_SLOPE
    } else {
        1.0
    }
}

/// The input index read by output (oh, ow) through tap (kh, kw), or None in
/// the zero padding.
fn tap(s: &Conv2dShape, oh: usize, ow: usize, kh: usize, kw: usize) -> Option<(usize, usize)> {
    let ih = (oh * s.stride + kh).checked_sub(s.padding)?;
    let iw = (ow * s.stride + kw).checked_sub(s.padding)?;
    (ih < s.in_h && iw < s.in_w).then_some((ih, iw))
}

fn x_index(s: &Conv2dShape, n: usize, c: usize, h: usize, w: usize) -> usize {
    ((n * s.in_channels + c) * s.in_h + h) * s.in_w + w
}

fn y_index(s: &Conv2dShape, n: usize, c: usize, h: usize, w: usize) -> usize {
    ((n * s.out_channels + c) * s.out_h() + h) * s.out_w() + w
}

fn w_index(s: &Conv2dShape, co: usize, ci: usize, kh: usize, kw: usize) -> usize {
    ((co * s.in_channels + ci) * s.kernel_h + kh) * s.kernel_w + kw
}

/// The pre-activation z = conv(x, w) + b.
pub fn forward_linear(s: &Conv2dShape, x: &[f64], w: &[f64], b: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; s.output_len()];
    for n in 0..s.batch {
        for co in 0..s.out_channels {
            for oh in 0..s.out_h() {
                for ow in 0..s.out_w() {
                    let mut acc = b[co];
                    for ci in 0..s.in_channels {
                        for kh in 0..s.kernel_h {
                            for kw in 0..s.kernel_w {
                                if let Some((ih, iw)) = tap(s, oh, ow, kh, kw) {
                                    acc += w[w_index(s, co, ci, kh, kw)]
                                        * x[x_index(s, n, ci, ih, iw)];
                                }
                            }
                        }
                    }
                    y[y_index(s, n, co, oh, ow)] = acc;
                }
            }
        }
    }
    y
}

/// y = act(conv(x, w) + b), act = LeakyReLU(0.1) when `leaky`.
pub fn forward(s: &Conv2dShape, x: &[f64], w: &[f64], b: &[f64], leaky: bool) -> Vec<f64> {
    let z = forward_linear(s, x, w, b);
    if leaky {
        z.into_iter().map(leaky_relu).collect()
    } else {
        z
    }
}

/// dx from dz, the gradient of the pre-activation.
pub fn backward_data(s: &Conv2dShape, dz: &[f64], w: &[f64]) -> Vec<f64> {
    let mut dx = vec![0.0; s.input_len()];
    for n in 0..s.batch {
        for co in 0..s.out_channels {
            for oh in 0..s.out_h() {
                for ow in 0..s.out_w() {
                    let g = dz[y_index(s, n, co, oh, ow)];
                    for ci in 0..s.in_channels {
                        for kh in 0..s.kernel_h {
                            for kw in 0..s.kernel_w {
                                if let Some((ih, iw)) = tap(s, oh, ow, kh, kw) {
                                    dx[x_index(s, n, ci, ih, iw)] +=
                                        w[w_index(s, co, ci, kh, kw)] * g;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    dx
}

/// (dw, db) from x and dz, the gradient of the pre-activation.
pub fn backward_weight(s: &Conv2dShape, x: &[f64], dz: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut dw = vec![0.0; s.weight_len()];
    let mut db = vec![0.0; s.out_channels];
    for n in 0..s.batch {
        for co in 0..s.out_channels {
            for oh in 0..s.out_h() {
                for ow in 0..s.out_w() {
                    let g = dz[y_index(s, n, co, oh, ow)];
                    db[co] += g;
                    for ci in 0..s.in_channels {
                        for kh in 0..s.kernel_h {
                            for kw in 0..s.kernel_w {
                                if let Some((ih, iw)) = tap(s, oh, ow, kh, kw) {
                                    dw[w_index(s, co, ci, kh, kw)] +=
                                        x[x_index(s, n, ci, ih, iw)] * g;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    (dw, db)
}

/// dz = dy * act'(z) for a LeakyReLU output (identity when not `leaky`).
pub fn activation_backward(z: &[f64], dy: &[f64], leaky: bool) -> Vec<f64> {
    z.iter()
        .zip(dy)
        .map(|(&z, &g)| if leaky { g * leaky_relu_grad(z) } else { g })
        .collect()
}
