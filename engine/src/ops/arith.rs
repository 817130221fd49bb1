//! `a + alpha * b` (add, subtract) and `alpha * x` (scale).

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::elementwise::{binary, unary, Binary, Unary};
use anyhow::{bail, Result};

/// `a + alpha * b` for equal shapes.
pub struct AddScaled(pub f32);

impl Op for AddScaled {
    fn name(&self) -> &'static str {
        "add"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [a, b] if a == b => Ok(vec![a.clone()]),
            _ => bail!("add wants two inputs of one shape, got {inputs:?}"),
        }
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        false
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        Ok(vec![binary(
            c.gpu,
            Binary::Add(self.0),
            c.inputs[0].numel(),
            c.inputs[0].buffer,
            c.inputs[1].buffer,
            c.outputs[0].buffer,
        )?])
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let dy = c.grad_outputs[0];
        let mut d = Vec::new();
        if let Some(da) = c.grad_inputs[0] {
            d.push(unary(
                c.gpu,
                Unary::Scale(1.0),
                dy.numel(),
                dy.buffer,
                da.buffer,
            )?);
        }
        if let Some(db) = c.grad_inputs[1] {
            d.push(unary(
                c.gpu,
                Unary::Scale(self.0),
                dy.numel(),
                dy.buffer,
                db.buffer,
            )?);
        }
        Ok(d)
    }
}

/// `alpha * x`.
pub struct Scale(pub f32);

impl Op for Scale {
    fn name(&self) -> &'static str {
        "scale"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [x] => Ok(vec![x.clone()]),
            _ => bail!("scale takes one input, got {}", inputs.len()),
        }
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        false
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        Ok(vec![unary(
            c.gpu,
            Unary::Scale(self.0),
            c.inputs[0].numel(),
            c.inputs[0].buffer,
            c.outputs[0].buffer,
        )?])
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dx) = c.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        Ok(vec![unary(
            c.gpu,
            Unary::Scale(self.0),
            dx.numel(),
            c.grad_outputs[0].buffer,
            dx.buffer,
        )?])
    }
}
