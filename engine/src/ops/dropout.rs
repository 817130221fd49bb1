//! Inverted dropout as a graph [`Op`]: inputs `x` (any shape) and `seed`
//! `[1]` (an integer-valued f32 the caller advances per step or per Monte
//! Carlo sample; not differentiable). Usable at inference for MC dropout:
//! N passes with N seeds give samples whose covariance is the epistemic part.

use super::launch::{grid_for, word};
use crate::gpu::{Dispatch, KernelSpec};
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use anyhow::{bail, Result};

const FORWARD: &str = crate::shaders::DROPOUT.source;
const BACKWARD: &str = crate::shaders::DROPOUT_BACKWARD.source;
const WG: u32 = 256;

crate::kernel_params! {
    /// `shaders/dropout.wgsl`
    struct DropoutParams { n: u32, row_threads: u32, p: f32, _pad: u32 }
}

crate::kernel_params! {
    /// `shaders/dropout_backward.wgsl`
    struct DropoutBackwardParams { n: u32, row_threads: u32, _pad: [u32; 2] }
}

pub fn shader_sources() -> [(&'static str, &'static str); 2] {
    [("dropout", FORWARD), ("dropout_backward", BACKWARD)]
}

/// Drops each element with probability `p` and scales the rest by `1/(1-p)`.
#[derive(Clone, Copy, Debug)]
pub struct Dropout {
    pub p: f32,
}

impl Dropout {
    pub fn new(p: f32) -> Result<Self> {
        if !(0.0..1.0).contains(&p) {
            bail!("dropout probability {p} must lie in [0, 1)");
        }
        Ok(Self { p })
    }
}

impl Op for Dropout {
    fn name(&self) -> &'static str {
        "dropout"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        if inputs.len() != 2 || inputs[1] != [1] {
            bail!("dropout: expected inputs (x, seed [1]), got {inputs:?}");
        }
        Ok(vec![inputs[0].clone()])
    }

    fn saved_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        vec![inputs[0].clone()]
    }

    fn differentiable_input(&self, i: usize) -> bool {
        i == 0
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let n = ctx.inputs[0].numel();
        let (grid, row_threads) = grid_for(ctx.gpu, n, WG)?;
        let spec = KernelSpec::new("dropout", FORWARD, "dropout_forward").with("WG", WG as f64);
        let bufs = [
            ctx.inputs[0].buffer,
            ctx.inputs[1].buffer,
            ctx.outputs[0].buffer,
            ctx.saved[0].buffer,
        ];
        Ok(vec![ctx.gpu.dispatch(
            &spec,
            &DropoutParams {
                n: word(n, "dropout n")?,
                row_threads,
                p: self.p,
                _pad: 0,
            },
            &bufs,
            grid,
        )?])
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dx) = ctx.grad_inputs.first().and_then(|g| g.as_ref()) else {
            return Ok(Vec::new());
        };
        let n = ctx.inputs[0].numel();
        let (grid, row_threads) = grid_for(ctx.gpu, n, WG)?;
        let spec =
            KernelSpec::new("dropout_backward", BACKWARD, "dropout_backward").with("WG", WG as f64);
        Ok(vec![ctx.gpu.dispatch(
            &spec,
            &DropoutBackwardParams {
                n: word(n, "dropout n")?,
                row_threads,
                _pad: [0; 2],
            },
            &[ctx.grad_outputs[0].buffer, ctx.saved[0].buffer, dx.buffer],
            grid,
        )?])
    }
}
