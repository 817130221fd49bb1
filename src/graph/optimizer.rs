//! Optimizers as plan steps. An optimizer records, once per parameter, the
//! dispatches that update it from its gradient; its per-parameter state
//! (e.g. Adam moments) lives in persistent zero-initialised buffers, and its
//! hyper-parameters (learning rate, step counter, ...) in one small storage
//! buffer the host may rewrite between steps ([`crate::graph::Plan::set_hyper`]).

use super::op::Shape;
use crate::gpu::{Dispatch, Gpu};
use crate::ops::sgd;
use crate::tensor::TensorRef;
use anyhow::Result;

pub trait Optimizer {
    fn name(&self) -> &'static str;

    /// Initial contents of the hyper-parameter buffer.
    fn hyper(&self) -> Vec<f32>;

    /// Shapes of the state buffers of a parameter of shape `param`.
    fn state_shapes(&self, _param: &[usize]) -> Vec<Shape> {
        Vec::new()
    }

    /// Records the in-place update of `param` (read-write) from `grad`.
    fn update(
        &self,
        gpu: &Gpu,
        param: TensorRef,
        grad: TensorRef,
        state: &[TensorRef],
        hyper: &wgpu::Buffer,
    ) -> Result<Vec<Dispatch>>;
}

/// `param -= lr * grad`; hyper = `[lr]`.
#[derive(Clone, Copy, Debug)]
pub struct Sgd {
    pub lr: f32,
}

impl Optimizer for Sgd {
    fn name(&self) -> &'static str {
        "sgd"
    }

    fn hyper(&self) -> Vec<f32> {
        vec![self.lr]
    }

    fn update(
        &self,
        gpu: &Gpu,
        param: TensorRef,
        grad: TensorRef,
        _state: &[TensorRef],
        hyper: &wgpu::Buffer,
    ) -> Result<Vec<Dispatch>> {
        Ok(vec![sgd::sgd(
            gpu,
            param.numel(),
            param.buffer,
            grad.buffer,
            hyper,
        )?])
    }
}
