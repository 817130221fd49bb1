//! Global average pooling `[N, C, H, W] -> [N, C]`.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::pool;
use anyhow::{bail, Result};

pub struct GlobalAvgPool;

fn planes(x: &[usize]) -> Result<(usize, usize)> {
    match x {
        [n, c, h, w] if h * w > 0 => Ok((n * c, h * w)),
        _ => bail!("global_avg_pool wants [N, C, H, W] with H*W > 0, got {x:?}"),
    }
}

impl Op for GlobalAvgPool {
    fn name(&self) -> &'static str {
        "global_avg_pool"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [x] => {
                planes(x)?;
                Ok(vec![vec![x[0], x[1]]])
            }
            _ => bail!("global_avg_pool takes one input, got {}", inputs.len()),
        }
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        false
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let (p, size) = planes(c.inputs[0].shape)?;
        Ok(vec![pool::forward(
            c.gpu,
            p,
            size,
            c.inputs[0].buffer,
            c.outputs[0].buffer,
        )?])
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dx) = c.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        let (p, size) = planes(c.inputs[0].shape)?;
        Ok(vec![pool::backward(
            c.gpu,
            p,
            size,
            c.grad_outputs[0].buffer,
            dx.buffer,
        )?])
    }
}
