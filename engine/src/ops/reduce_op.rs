//! Whole-tensor reductions to a scalar `[1]`: sum, mean, sum of squares.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::elementwise::{binary, unary, Binary, Unary};
use crate::ops::reduce::{reduce, scratch_lens, Reduction};
use crate::tensor::numel;
use anyhow::{bail, Result};

pub struct Reduce(pub Reduction);

impl Op for Reduce {
    fn name(&self) -> &'static str {
        match self.0 {
            Reduction::Sum => "sum",
            Reduction::Mean => "mean",
            Reduction::SumSquares => "sum_squares",
        }
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [x] if numel(x) > 0 => Ok(vec![vec![1]]),
            _ => bail!("{} takes one non-empty input, got {inputs:?}", self.name()),
        }
    }

    fn forward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        scratch_lens(numel(&inputs[0]))
            .into_iter()
            .map(|l| vec![l])
            .collect()
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        self.0 == Reduction::SumSquares
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let scratch: Vec<&wgpu::Buffer> = c.scratch.iter().map(|s| s.buffer).collect();
        reduce(
            c.gpu,
            self.0,
            c.inputs[0].numel(),
            c.inputs[0].buffer,
            &scratch,
            c.outputs[0].buffer,
        )
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dx) = c.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        let n = dx.numel();
        let dy = c.grad_outputs[0].buffer;
        Ok(vec![match self.0 {
            Reduction::Sum => unary(c.gpu, Unary::BroadcastScalar(1.0), n, dy, dx.buffer)?,
            Reduction::Mean => unary(
                c.gpu,
                Unary::BroadcastScalar(1.0 / n as f32),
                n,
                dy,
                dx.buffer,
            )?,
            Reduction::SumSquares => binary(
                c.gpu,
                Binary::ScaleByScalar(2.0),
                n,
                c.inputs[0].buffer,
                dy,
                dx.buffer,
            )?,
        }])
    }
}
