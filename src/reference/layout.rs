//! Channel concatenation and the top-left crop of NCHW tensors in f64, with
//! their backwards: the oracle of `ops::{concat, crop}`.

/// `torch.cat(xs, dim=1)` for inputs `[n, c_i, h, w]`.
pub fn concat(n: usize, channels: &[usize], plane: usize, xs: &[&[f64]]) -> Vec<f64> {
    let total: usize = channels.iter().sum();
    let mut y = Vec::with_capacity(n * total * plane);
    for b in 0..n {
        for (x, &c) in xs.iter().zip(channels) {
            y.extend_from_slice(&x[b * c * plane..(b + 1) * c * plane]);
        }
    }
    y
}

/// The gradient of each input of [`concat()`].
pub fn concat_backward(n: usize, channels: &[usize], plane: usize, dy: &[f64]) -> Vec<Vec<f64>> {
    let total: usize = channels.iter().sum();
    let mut out: Vec<Vec<f64>> = channels
        .iter()
        .map(|&c| Vec::with_capacity(n * c * plane))
        .collect();
    for b in 0..n {
        let mut first = 0;
        for (o, &c) in out.iter_mut().zip(channels) {
            o.extend_from_slice(&dy[(b * total + first) * plane..(b * total + first + c) * plane]);
            first += c;
        }
    }
    out
}

/// `x[:, :, :h, :w]` of `x [n, c, big_h, big_w]`.
pub fn crop(
    n: usize,
    c: usize,
    big_h: usize,
    big_w: usize,
    x: &[f64],
    h: usize,
    w: usize,
) -> Vec<f64> {
    let mut y = Vec::with_capacity(n * c * h * w);
    for nc in 0..n * c {
        for r in 0..h {
            let row = (nc * big_h + r) * big_w;
            y.extend_from_slice(&x[row..row + w]);
        }
    }
    y
}

/// The gradient of [`crop`]'s input: `dy` in the window, zero elsewhere.
pub fn crop_backward(
    n: usize,
    c: usize,
    big_h: usize,
    big_w: usize,
    dy: &[f64],
    h: usize,
    w: usize,
) -> Vec<f64> {
    let mut dx = vec![0.0; n * c * big_h * big_w];
    for nc in 0..n * c {
        for r in 0..h {
            let row = (nc * big_h + r) * big_w;
            dx[row..row + w].copy_from_slice(&dy[(nc * h + r) * w..(nc * h + r + 1) * w]);
        }
    }
    dx
}
