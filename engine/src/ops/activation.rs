//! Pointwise activations: LeakyReLU, tanh, sigmoid.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::elementwise::{binary, unary, Binary, Unary};
use anyhow::{bail, Result};

#[derive(Clone, Copy, Debug)]
pub enum Activation {
    LeakyRelu(f32),
    Tanh,
    Sigmoid,
}

impl Op for Activation {
    fn name(&self) -> &'static str {
        match self {
            Activation::LeakyRelu(_) => "leaky_relu",
            Activation::Tanh => "tanh",
            Activation::Sigmoid => "sigmoid",
        }
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [x] => Ok(vec![x.clone()]),
            _ => bail!("{} takes one input, got {}", self.name(), inputs.len()),
        }
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        matches!(self, Activation::LeakyRelu(_))
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        !matches!(self, Activation::LeakyRelu(_))
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let op = match *self {
            Activation::LeakyRelu(s) => Unary::LeakyRelu(s),
            Activation::Tanh => Unary::Tanh,
            Activation::Sigmoid => Unary::Sigmoid,
        };
        Ok(vec![unary(
            c.gpu,
            op,
            c.inputs[0].numel(),
            c.inputs[0].buffer,
            c.outputs[0].buffer,
        )?])
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dx) = c.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        // LeakyReLU needs the input; tanh and sigmoid their output.
        let (op, x) = match *self {
            Activation::LeakyRelu(s) => (Binary::LeakyReluBwd(s), c.inputs[0].buffer),
            Activation::Tanh => (Binary::TanhBwd, c.outputs[0].buffer),
            Activation::Sigmoid => (Binary::SigmoidBwd, c.outputs[0].buffer),
        };
        Ok(vec![binary(
            c.gpu,
            op,
            dx.numel(),
            x,
            c.grad_outputs[0].buffer,
            dx.buffer,
        )?])
    }
}
