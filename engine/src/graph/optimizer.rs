//! The plan's optimizer hook. After the backward, an optimizer records one
//! update of the whole parameter set from its gradients (so that
//! global-norm clipping and Adam's fused update fit), with its state in
//! buffers of its own; the plan appends those dispatches to every step and
//! keeps the recorded optimizer for the host ([`crate::graph::Plan::optimizer`]).
//!
//! [`OptimizerSettings`] (Adam or SGD with momentum, weight decay, clipping,
//! warm-up and cosine schedule, on the kernels of `ops::optim`) is the
//! optimizer the network trains with; `OptimizerSettings::sgd(lr, 0.0)` is
//! plain `p -= lr * g`.

use crate::gpu::{Dispatch, Gpu};
use crate::ops::optim::{self, Method, OptimizerSettings};
use crate::tensor::TensorRef;
use anyhow::Result;
use std::any::Any;

pub trait Optimizer {
    fn name(&self) -> &'static str;

    /// Records the in-place update of every parameter from its gradient
    /// (`grads[i]` belongs to `params[i]`).
    fn record(
        &self,
        gpu: &Gpu,
        params: &[TensorRef],
        grads: &[TensorRef],
    ) -> Result<RecordedOptimizer>;
}

/// What an optimizer recorded: the dispatches of one update, the object
/// that owns its state (read through [`RecordedOptimizer::get`]) and the
/// buffer of per-step scalars (with their count) that the plan reads back
/// with every step's results ([`crate::graph::StepResults::optimizer`]).
pub struct RecordedOptimizer {
    pub dispatches: Vec<Dispatch>,
    pub state: Box<dyn Any>,
    pub scalars: Option<(wgpu::Buffer, usize)>,
}

impl RecordedOptimizer {
    /// The recorded optimizer as its own type, e.g. [`optim::Optimizer`]
    /// (step counter, learning rate, gradient norm, moments).
    pub fn get<T: 'static>(&self) -> Option<&T> {
        self.state.downcast_ref()
    }
}

impl Optimizer for OptimizerSettings {
    fn name(&self) -> &'static str {
        match self.method {
            Method::Adam { .. } => "adam",
            Method::Sgd { .. } => "sgd",
        }
    }

    fn record(
        &self,
        gpu: &Gpu,
        params: &[TensorRef],
        grads: &[TensorRef],
    ) -> Result<RecordedOptimizer> {
        let recorded = optim::Optimizer::new(gpu, *self, params, grads)?;
        Ok(RecordedOptimizer {
            dispatches: recorded.step_dispatches().to_vec(),
            scalars: Some((recorded.scalars_buffer().clone(), optim::SCALARS)),
            state: Box::new(recorded),
        })
    }
}
