//! Shorthands on [`Graph`] to record the engine's own ops (`crate::ops`).

use super::tape::{Graph, TensorId};
use crate::ops::activation::Activation;
use crate::ops::reduce::Reduction;
use crate::ops::{arith, concat, conv2d_op, conv_transpose2d_op, crop, linear, pool_op, reduce_op};
use anyhow::Result;

impl Graph {
    /// `x W^T + b` with W `[out, in]`.
    pub fn linear(&mut self, x: TensorId, w: TensorId, b: TensorId) -> Result<TensorId> {
        self.apply1(linear::Linear, &[x, w, b])
    }

    /// conv2d of x `[N, Ci, H, W]` with w `[Co, Ci, Kh, Kw]` and b `[Co]`,
    /// followed by LeakyReLU(0.1) when `leaky`.
    pub fn conv2d(
        &mut self,
        x: TensorId,
        w: TensorId,
        b: TensorId,
        stride: usize,
        padding: usize,
        leaky: bool,
    ) -> Result<TensorId> {
        self.apply1(
            conv2d_op::Conv2d {
                stride,
                padding,
                leaky,
            },
            &[x, w, b],
        )
    }

    /// Transposed convolution of x `[N, Ci, H, W]` with w `[Ci, Co, k, k]`
    /// (PyTorch layout) and an optional bias `[Co]`, followed by
    /// LeakyReLU(0.1) when `leaky`.
    pub fn conv_transpose2d(
        &mut self,
        x: TensorId,
        w: TensorId,
        b: Option<TensorId>,
        stride: usize,
        padding: usize,
        leaky: bool,
    ) -> Result<TensorId> {
        let op = conv_transpose2d_op::ConvTranspose2d {
            stride,
            padding,
            leaky,
        };
        match b {
            Some(b) => self.apply1(op, &[x, w, b]),
            None => self.apply1(op, &[x, w]),
        }
    }

    /// Channel concatenation (`torch.cat(dim=1)`) of NCHW tensors.
    pub fn concat(&mut self, xs: &[TensorId]) -> Result<TensorId> {
        self.apply1(concat::Concat, xs)
    }

    /// The top-left `h x w` window of an NCHW tensor.
    pub fn crop(&mut self, x: TensorId, h: usize, w: usize) -> Result<TensorId> {
        self.apply1(crop::Crop { h, w }, &[x])
    }

    pub fn leaky_relu(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(
            Activation::LeakyRelu(crate::ops::elementwise::LEAKY_SLOPE),
            &[x],
        )
    }

    pub fn tanh(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(Activation::Tanh, &[x])
    }

    pub fn sigmoid(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(Activation::Sigmoid, &[x])
    }

    pub fn add(&mut self, a: TensorId, b: TensorId) -> Result<TensorId> {
        self.apply1(arith::AddScaled(1.0), &[a, b])
    }

    pub fn sub(&mut self, a: TensorId, b: TensorId) -> Result<TensorId> {
        self.apply1(arith::AddScaled(-1.0), &[a, b])
    }

    pub fn scale(&mut self, x: TensorId, alpha: f32) -> Result<TensorId> {
        self.apply1(arith::Scale(alpha), &[x])
    }

    pub fn global_avg_pool(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(pool_op::GlobalAvgPool, &[x])
    }

    pub fn sum(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(reduce_op::Reduce(Reduction::Sum), &[x])
    }

    pub fn mean(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(reduce_op::Reduce(Reduction::Mean), &[x])
    }

    pub fn sum_squares(&mut self, x: TensorId) -> Result<TensorId> {
        self.apply1(reduce_op::Reduce(Reduction::SumSquares), &[x])
    }

    /// Mean squared error `mean((a - b)^2)`, a scalar.
    pub fn mse(&mut self, a: TensorId, b: TensorId) -> Result<TensorId> {
        let n = crate::tensor::numel(self.shape(a));
        let d = self.sub(a, b)?;
        let s = self.sum_squares(d)?;
        self.scale(s, 1.0 / n as f32)
    }
}
