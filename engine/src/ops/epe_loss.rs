//! The endpoint-error loss of one flow scale as a graph op: inputs the
//! predicted flow `[N, 2, h, w]`, the target `[N, 2, h, w]` and per-pixel
//! weights `[N, 1, h, w]`; output `sum weight * sqrt(du^2 + dv^2 + eps)`,
//! shape `[1]`. With weights `valid / (number of valid pixels)` (what
//! `train::flow_data` writes) it is the mean EPE over the valid pixels of
//! the batch, FlowNetS's masked EPE. Only the prediction gets a gradient.
//! Kernels: `shaders/epe_loss.wgsl`, then the deterministic tree sum.

use super::launch::{check_len, grid_for, word};
use super::reduce::{reduce, scratch_lens, Reduction};
use crate::gpu::{Dispatch, KernelSpec};
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use anyhow::{bail, Result};

const SHADER: &str = crate::shaders::EPE_LOSS.source;
const WG: u32 = 256;

/// Added under the square root: the gradient at zero error stays finite
/// (|d term / d pred| <= weight everywhere). In div_flow units (flow / 20)
/// it biases a perfect prediction's EPE by sqrt(1e-8) = 1e-4, i.e. 0.002
/// pixels, far below anything the loss resolves.
pub const EPE_EPS: f32 = 1e-8;

#[derive(Clone, Copy, Debug)]
pub struct WeightedEpe {
    pub eps: f32,
}

impl Default for WeightedEpe {
    fn default() -> Self {
        Self { eps: EPE_EPS }
    }
}

fn pixels(shape: &[usize]) -> usize {
    shape[0] * shape[2] * shape[3]
}

crate::kernel_params! {
    /// `shaders/epe_loss.wgsl`
    struct EpeParams { pixels: u32, row_threads: u32, plane: u32, eps: f32 }
}

fn params(n: usize, plane: usize, row_threads: u32, eps: f32) -> Result<EpeParams> {
    Ok(EpeParams {
        pixels: word(n, "epe pixels")?,
        row_threads,
        plane: word(plane, "epe plane")?,
        eps,
    })
}

impl Op for WeightedEpe {
    fn name(&self) -> &'static str {
        "weighted_epe"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [p, t, w] if p.len() == 4 && p[1] == 2 && t == p && w.len() == 4 && w[1] == 1 && w[0] == p[0] && w[2..] == p[2..] && pixels(p) > 0 => Ok(vec![vec![1]]),
            _ => bail!("weighted_epe wants pred [N, 2, h, w], target [N, 2, h, w], weight [N, 1, h, w]; got {inputs:?}"),
        }
    }

    fn forward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        let n = pixels(&inputs[0]);
        std::iter::once(vec![n])
            .chain(scratch_lens(n).into_iter().map(|l| vec![l]))
            .collect()
    }

    fn differentiable_input(&self, i: usize) -> bool {
        i == 0
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = c.inputs[0].shape;
        let (n, plane) = (pixels(s), s[2] * s[3]);
        for (i, want) in [2 * n, 2 * n, n].into_iter().enumerate() {
            check_len(c.inputs[i].buffer, want, "weighted_epe input")?;
        }
        let terms = c.scratch[0].buffer;
        let (grid, row_threads) = grid_for(c.gpu, n, WG)?;
        let spec = KernelSpec::new("epe_loss", SHADER, "epe_terms").with("WG", WG as f64);
        let mut d = vec![c.gpu.dispatch(
            &spec,
            &params(n, plane, row_threads, self.eps)?,
            &[
                c.inputs[0].buffer,
                c.inputs[1].buffer,
                c.inputs[2].buffer,
                terms,
            ],
            grid,
        )?];
        let partials: Vec<&wgpu::Buffer> = c.scratch[1..].iter().map(|t| t.buffer).collect();
        d.extend(reduce(
            c.gpu,
            Reduction::Sum,
            n,
            terms,
            &partials,
            c.outputs[0].buffer,
        )?);
        Ok(d)
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dp) = c.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        let s = c.inputs[0].shape;
        let (n, plane) = (pixels(s), s[2] * s[3]);
        let (grid, row_threads) = grid_for(c.gpu, n, WG)?;
        let spec = KernelSpec::new("epe_loss", SHADER, "epe_grad").with("WG", WG as f64);
        let bufs = [
            c.inputs[0].buffer,
            c.inputs[1].buffer,
            c.inputs[2].buffer,
            c.grad_outputs[0].buffer,
            dp.buffer,
        ];
        Ok(vec![c.gpu.dispatch(
            &spec,
            &params(n, plane, row_threads, self.eps)?,
            &bufs,
            grid,
        )?])
    }
}
