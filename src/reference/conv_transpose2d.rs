//! Transposed convolution in plain f64 (PyTorch `ConvTranspose2d`: NCHW,
//! weights `[in, out, k, k]`, zero padding trimmed from the output), written
//! as the scatter its definition is, independent of the conv2d reuse the GPU
//! path makes: input (ih, iw) adds `x * w[.., kh, kw]` to output
//! `(ih * stride - padding + kh, iw * stride - padding + kw)`.

use crate::ops::conv_transpose2d::ConvTranspose2dShape;

fn x_index(s: &ConvTranspose2dShape, n: usize, c: usize, h: usize, w: usize) -> usize {
    ((n * s.in_channels + c) * s.in_h + h) * s.in_w + w
}

fn y_index(s: &ConvTranspose2dShape, n: usize, c: usize, h: usize, w: usize) -> usize {
    ((n * s.out_channels + c) * s.out_h() + h) * s.out_w() + w
}

fn w_index(s: &ConvTranspose2dShape, ci: usize, co: usize, kh: usize, kw: usize) -> usize {
    ((ci * s.out_channels + co) * s.kernel + kh) * s.kernel + kw
}

/// Every (input position, tap, output position) the scatter touches.
fn for_each_tap(
    s: &ConvTranspose2dShape,
    mut f: impl FnMut(usize, usize, usize, usize, usize, usize),
) {
    for ih in 0..s.in_h {
        for iw in 0..s.in_w {
            for kh in 0..s.kernel {
                for kw in 0..s.kernel {
                    let Some(oh) = (ih * s.stride + kh).checked_sub(s.padding) else {
                        continue;
                    };
                    let Some(ow) = (iw * s.stride + kw).checked_sub(s.padding) else {
                        continue;
                    };
                    if oh < s.out_h() && ow < s.out_w() {
                        f(ih, iw, kh, kw, oh, ow);
                    }
                }
            }
        }
    }
}

/// The pre-activation `z = conv_transpose(x, w) + b` (b may be empty: no bias).
pub fn forward_linear(s: &ConvTranspose2dShape, x: &[f64], w: &[f64], b: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; s.output_len()];
    for n in 0..s.batch {
        for co in 0..s.out_channels {
            let bias = b.get(co).copied().unwrap_or(0.0);
            for oh in 0..s.out_h() {
                for ow in 0..s.out_w() {
                    y[y_index(s, n, co, oh, ow)] = bias;
                }
            }
        }
        for ci in 0..s.in_channels {
            for co in 0..s.out_channels {
                for_each_tap(s, |ih, iw, kh, kw, oh, ow| {
                    y[y_index(s, n, co, oh, ow)] +=
                        x[x_index(s, n, ci, ih, iw)] * w[w_index(s, ci, co, kh, kw)];
                });
            }
        }
    }
    y
}

/// `y = act(z)`, act = LeakyReLU(0.1) when `leaky`.
pub fn forward(s: &ConvTranspose2dShape, x: &[f64], w: &[f64], b: &[f64], leaky: bool) -> Vec<f64> {
    let z = forward_linear(s, x, w, b);
    if leaky {
        z.into_iter().map(super::conv2d::leaky_relu).collect()
    } else {
        z
    }
}

/// (dx, dw, db) from x, w and dz, the gradient of the pre-activation.
pub fn backward(
    s: &ConvTranspose2dShape,
    x: &[f64],
    w: &[f64],
    dz: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut dx = vec![0.0; s.input_len()];
    let mut dw = vec![0.0; s.weight_len()];
    let mut db = vec![0.0; s.out_channels];
    for n in 0..s.batch {
        for co in 0..s.out_channels {
            for oh in 0..s.out_h() {
                for ow in 0..s.out_w() {
                    db[co] += dz[y_index(s, n, co, oh, ow)];
                }
            }
        }
        for ci in 0..s.in_channels {
            for co in 0..s.out_channels {
                for_each_tap(s, |ih, iw, kh, kw, oh, ow| {
                    let g = dz[y_index(s, n, co, oh, ow)];
                    dx[x_index(s, n, ci, ih, iw)] += w[w_index(s, ci, co, kh, kw)] * g;
                    dw[w_index(s, ci, co, kh, kw)] += x[x_index(s, n, ci, ih, iw)] * g;
                });
            }
        }
    }
    (dx, dw, db)
}
