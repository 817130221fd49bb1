//! Batch normalisation over NCHW in plain f64, as PyTorch's `BatchNorm2d`:
//! training normalises with the batch's per-channel statistics over all
//! N*H*W values (biased variance), updates the running statistics with the
//! unbiased variance; inference uses the running statistics, which fold
//! into the preceding conv. Also the fixed output layer of standardised
//! targets. The oracle of `ops::batch_norm`.

use super::conv2d::leaky_relu;

/// Added to the variance before the square root (PyTorch's default).
pub const EPS: f64 = 1e-5;
/// Weight of the new batch in the running statistics (PyTorch's default).
pub const MOMENTUM: f64 = 0.1;

/// Layout of an NCHW tensor seen per channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BnShape {
    pub batch: usize,
    pub channels: usize,
    /// H * W
    pub plane: usize,
}

impl BnShape {
    pub fn len(&self) -> usize {
        self.batch * self.channels * self.plane
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values per channel (N * H * W).
    pub fn count(&self) -> usize {
        self.batch * self.plane
    }

    fn each(&self, c: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.batch).flat_map(move |n| {
            let base = (n * self.channels + c) * self.plane;
            base..base + self.plane
        })
    }
}

/// What the training forward gives: the output, and the batch mean and
/// biased variance per channel.
pub struct BnForward {
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
}

/// Training forward: `z = gamma (x - mean) / sqrt(var + eps) + beta`,
/// `y = LeakyReLU(z)` when `leaky`, else `y = z`.
pub fn forward(s: BnShape, x: &[f64], gamma: &[f64], beta: &[f64], leaky: bool) -> BnForward {
    let m = s.count() as f64;
    let mut mean = vec![0.0; s.channels];
    let mut var = vec![0.0; s.channels];
    let mut z = vec![0.0; s.len()];
    for c in 0..s.channels {
        mean[c] = s.each(c).map(|i| x[i]).sum::<f64>() / m;
        var[c] = s.each(c).map(|i| (x[i] - mean[c]).powi(2)).sum::<f64>() / m;
        let inv = 1.0 / (var[c] + EPS).sqrt();
        for i in s.each(c) {
            z[i] = gamma[c] * (x[i] - mean[c]) * inv + beta[c];
        }
    }
    let y = if leaky {
        z.iter().map(|&v| leaky_relu(v)).collect()
    } else {
        z.clone()
    };
    BnForward { y, z, mean, var }
}

pub struct BnGrads {
    pub x: Vec<f64>,
    pub gamma: Vec<f64>,
    pub beta: Vec<f64>,
}

/// Backward of [`forward`] through the batch statistics, from `dy`.
pub fn backward(
    s: BnShape,
    x: &[f64],
    gamma: &[f64],
    fwd: &BnForward,
    dy: &[f64],
    leaky: bool,
) -> BnGrads {
    let m = s.count() as f64;
    let dz: Vec<f64> = if leaky {
        fwd.z
            .iter()
            .zip(dy)
            .map(|(&z, &g)| g * super::conv2d::leaky_relu_grad(z))
            .collect()
    } else {
        dy.to_vec()
    };
    let mut g = BnGrads {
        x: vec![0.0; s.len()],
        gamma: vec![0.0; s.channels],
        beta: vec![0.0; s.channels],
    };
    for c in 0..s.channels {
        let inv = 1.0 / (fwd.var[c] + EPS).sqrt();
        let xhat = |i: usize| (x[i] - fwd.mean[c]) * inv;
        g.beta[c] = s.each(c).map(|i| dz[i]).sum();
        g.gamma[c] = s.each(c).map(|i| dz[i] * xhat(i)).sum();
        for i in s.each(c) {
            g.x[i] = gamma[c] * inv / m * (m * dz[i] - g.beta[c] - xhat(i) * g.gamma[c]);
        }
    }
    g
}

/// PyTorch's running update after one training step: `r = (1 - m) r + m b`,
/// with the unbiased batch variance (`count / (count - 1)` times the biased one).
pub fn update_running(
    count: usize,
    mean: &[f64],
    var: &[f64],
    running_mean: &mut [f64],
    running_var: &mut [f64],
) {
    let unbias = count as f64 / (count as f64 - 1.0);
    for c in 0..mean.len() {
        running_mean[c] = (1.0 - MOMENTUM) * running_mean[c] + MOMENTUM * mean[c];
        running_var[c] = (1.0 - MOMENTUM) * running_var[c] + MOMENTUM * var[c] * unbias;
    }
}

/// Inference forward with the running statistics (no activation).
pub fn inference(
    s: BnShape,
    x: &[f64],
    gamma: &[f64],
    beta: &[f64],
    running_mean: &[f64],
    running_var: &[f64],
) -> Vec<f64> {
    let mut z = vec![0.0; s.len()];
    for c in 0..s.channels {
        let inv = 1.0 / (running_var[c] + EPS).sqrt();
        for i in s.each(c) {
            z[i] = gamma[c] * (x[i] - running_mean[c]) * inv + beta[c];
        }
    }
    z
}

/// Folds inference batch norm into the conv before it: the host code that
/// loading a checkpoint runs (`ops::batch_norm::fold_into_conv`).
pub use crate::ops::batch_norm::fold_into_conv as fold;

/// The output layer of standardised targets on rows of 12: `xi = mean + std z`,
/// `s = s_z + 2 ln std`.
pub fn destandardise(raw: &[f64], mean: &[f64], std: &[f64]) -> Vec<f64> {
    raw.chunks(12)
        .flat_map(|r| {
            (0..12).map(move |j| {
                if j < 6 {
                    mean[j] + std[j] * r[j]
                } else {
                    r[j] + 2.0 * std[j - 6].ln()
                }
            })
        })
        .collect()
}

/// Backward of [`destandardise`] to the raw outputs (mean and std are fixed).
pub fn destandardise_backward(grad: &[f64], std: &[f64]) -> Vec<f64> {
    grad.chunks(12)
        .flat_map(|r| (0..12).map(move |j| if j < 6 { std[j] * r[j] } else { r[j] }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::finite_diff::{assert_grad_close, numeric_grad, rand_vec};

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    #[test]
    fn backward_matches_finite_differences_with_and_without_leaky() {
        let s = BnShape {
            batch: 3,
            channels: 5,
            plane: 7 * 9,
        };
        let x: Vec<f64> = rand_vec(s.len(), 1).iter().map(|v| 2.0 * v + 0.3).collect();
        let gamma: Vec<f64> = rand_vec(s.channels, 2)
            .iter()
            .map(|v| 1.0 + 0.5 * v)
            .collect();
        let beta = rand_vec(s.channels, 3);
        let dy = rand_vec(s.len(), 4);
        for leaky in [false, true] {
            let fwd = forward(s, &x, &gamma, &beta, leaky);
            let g = backward(s, &x, &gamma, &fwd, &dy, leaky);
            let loss = |x: &[f64], gm: &[f64], b: &[f64]| dot(&forward(s, x, gm, b, leaky).y, &dy);
            assert_grad_close(
                &g.x,
                &numeric_grad(&x, |v| loss(v, &gamma, &beta)),
                1e-6,
                "dx",
            );
            assert_grad_close(
                &g.gamma,
                &numeric_grad(&gamma, |v| loss(&x, v, &beta)),
                1e-6,
                "dgamma",
            );
            assert_grad_close(
                &g.beta,
                &numeric_grad(&beta, |v| loss(&x, &gamma, v)),
                1e-6,
                "dbeta",
            );
        }
    }

    #[test]
    fn batch_output_is_normalised_and_folding_equals_inference() {
        let s = BnShape {
            batch: 2,
            channels: 3,
            plane: 11,
        };
        let x = rand_vec(s.len(), 5);
        let fwd = forward(s, &x, &[1.0; 3], &[0.0; 3], false);
        for c in 0..3 {
            let vals: Vec<f64> = s.each(c).map(|i| fwd.y[i]).collect();
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64;
            assert!(mean.abs() < 1e-12 && (var - fwd.var[c] / (fwd.var[c] + EPS)).abs() < 1e-12);
        }
        // A 1x1 conv with identity-like weights: folding must give inference BN.
        let w: Vec<f64> = rand_vec(3 * 4, 6);
        let (gamma, beta, rm, rv) = (
            rand_vec(3, 7),
            rand_vec(3, 8),
            rand_vec(3, 9),
            vec![0.5, 1.5, 2.0],
        );
        let (wf, bf) = fold(&w, &gamma, &beta, &rm, &rv);
        let input = rand_vec(4, 10);
        let conv = |w: &[f64], b: Option<&[f64]>| -> Vec<f64> {
            (0..3)
                .map(|c| dot(&w[c * 4..c * 4 + 4], &input) + b.map_or(0.0, |b| b[c]))
                .collect()
        };
        let plain = conv(&w, None);
        let want = inference(
            BnShape {
                batch: 1,
                channels: 3,
                plane: 1,
            },
            &plain,
            &gamma,
            &beta,
            &rm,
            &rv,
        );
        assert_grad_close(&conv(&wf, Some(&bf)), &want, 1e-12, "folded");
    }

    #[test]
    fn running_update_is_pytorchs() {
        let (mut rm, mut rv) = (vec![0.0, 1.0], vec![1.0, 2.0]);
        update_running(5, &[2.0, -1.0], &[4.0, 0.8], &mut rm, &mut rv);
        assert_grad_close(&rm, &[0.2, 0.8], 1e-15, "mean");
        assert_grad_close(
            &rv,
            &[0.9 + 0.1 * 4.0 * 1.25, 1.8 + 0.1 * 0.8 * 1.25],
            1e-15,
            "var",
        );
    }

    #[test]
    fn destandardise_backward_matches_finite_differences() {
        let raw = rand_vec(24, 11);
        let mean = rand_vec(6, 12);
        let std: Vec<f64> = rand_vec(6, 13).iter().map(|v| 0.5 + v.abs()).collect();
        let g = rand_vec(24, 14);
        let num = numeric_grad(&raw, |r| dot(&destandardise(r, &mean, &std), &g));
        assert_grad_close(
            &destandardise_backward(&g, &std),
            &num,
            1e-7,
            "destandardise",
        );
    }
}
