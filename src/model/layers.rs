//! The network's own graph ops: frame pairing, convolution without bias
//! and batch normalisation (`ops::batch_norm`), the output layer of
//! standardised targets, and reshape. The plain convolutions with fused
//! LeakyReLU are the engine's `ops::conv2d_op::Conv2d`.

use crate::gpu::{Dispatch, KernelSpec};
use crate::graph::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::batch_norm::{self, BatchNormShape};
use crate::ops::conv2d::{self, Conv2dShape};
use crate::ops::elementwise::{self, Unary};
use crate::ops::launch::{grid_for, word};
use crate::tensor::numel;
use anyhow::{bail, Result};

const PAIRS: &str = uvo_engine::shaders::NETWORK_PAIRS.source;

crate::kernel_params! {
    /// `shaders/network_pairs.wgsl`
    struct PairsParams { batch: u32, steps: u32, plane: u32, row_threads: u32 }
}

pub fn shader_sources() -> [(&'static str, &'static str); 3] {
    let [bn, targets] = batch_norm::shader_sources();
    [("network_pairs", PAIRS), bn, targets]
}

/// `images [B, T+1, 3, H, W] -> pairs [B*T, 6, H, W]` (not differentiable:
/// images are data).
#[derive(Clone, Copy, Debug)]
pub struct FramePairs;

impl Op for FramePairs {
    fn name(&self) -> &'static str {
        "frame_pairs"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [s] if s.len() == 5 && s[1] >= 2 && s[2] == 3 => {
                Ok(vec![vec![s[0] * (s[1] - 1), 6, s[3], s[4]]])
            }
            _ => bail!("frame_pairs: images must be [B, T+1 >= 2, 3, H, W], got {inputs:?}"),
        }
    }

    fn differentiable_input(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = ctx.inputs[0].shape;
        let (batch, steps, plane) = (s[0], s[1] - 1, s[3] * s[4]);
        let (grid, row_threads) = grid_for(ctx.gpu, batch * steps * 6 * plane, 256)?;
        let spec = KernelSpec::new("network_pairs", PAIRS, "frame_pairs").with("WG", 256.0);
        let params = PairsParams {
            batch: word(batch, "batch")?,
            steps: word(steps, "steps")?,
            plane: word(plane, "plane")?,
            row_threads,
        };
        Ok(vec![ctx.gpu.dispatch(
            &spec,
            &params,
            &[ctx.inputs[0].buffer, ctx.outputs[0].buffer],
            grid,
        )?])
    }

    fn backward(&self, _ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        Ok(Vec::new())
    }
}

/// Same values, another shape (a copy: graph tensors own their buffers).
#[derive(Clone, Debug)]
pub struct Reshape(pub Shape);

impl Op for Reshape {
    fn name(&self) -> &'static str {
        "reshape"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [s] if numel(s) == numel(&self.0) => Ok(vec![self.0.clone()]),
            _ => bail!(
                "reshape to {:?}: input {inputs:?} has another number of elements",
                self.0
            ),
        }
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        Ok(vec![elementwise::unary(
            ctx.gpu,
            Unary::Scale(1.0),
            numel(&self.0),
            ctx.inputs[0].buffer,
            ctx.outputs[0].buffer,
        )?])
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        match &ctx.grad_inputs[0] {
            Some(dx) => Ok(vec![elementwise::unary(
                ctx.gpu,
                Unary::Scale(1.0),
                numel(&self.0),
                ctx.grad_outputs[0].buffer,
                dx.buffer,
            )?]),
            None => Ok(Vec::new()),
        }
    }
}

/// `z = conv2d(x, w)` without bias (batch norm follows and would cancel
/// one); inputs x `[N, Ci, H, W]`, w `[Co, Ci, k, k]`.
#[derive(Clone, Copy, Debug)]
pub struct ConvNoBias {
    pub stride: usize,
    pub padding: usize,
}

impl ConvNoBias {
    fn shape(&self, inputs: &[&[usize]]) -> Result<Conv2dShape> {
        match inputs {
            [x, w] if x.len() == 4 && w.len() == 4 && x[1] == w[1] => {
                let s = Conv2dShape {
                    batch: x[0],
                    in_channels: x[1],
                    in_h: x[2],
                    in_w: x[3],
                    out_channels: w[0],
                    kernel_h: w[2],
                    kernel_w: w[3],
                    stride: self.stride,
                    padding: self.padding,
                };
                s.validate()?;
                Ok(s)
            }
            _ => bail!(
                "conv without bias: wants x [N, Ci, H, W], w [Co, Ci, kh, kw]; got {inputs:?}"
            ),
        }
    }
}

impl Op for ConvNoBias {
    fn name(&self) -> &'static str {
        "conv_no_bias"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let refs: Vec<&[usize]> = inputs.iter().map(|s| s.as_slice()).collect();
        let s = self.shape(&refs)?;
        Ok(vec![vec![s.batch, s.out_channels, s.out_h(), s.out_w()]])
    }

    /// A stand-in for dw (when unwanted).
    fn backward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        vec![inputs[1].clone()]
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = self.shape(&[ctx.inputs[0].shape, ctx.inputs[1].shape])?;
        // A constant zero bias, made once while recording.
        let zero = ctx
            .gpu
            .upload_f32("uvo.conv_no_bias.zero", &vec![0.0; s.out_channels]);
        let (d, packed_input) = conv2d::forward_keeping_input(
            ctx.gpu,
            &s,
            ctx.inputs[0].buffer,
            ctx.inputs[1].buffer,
            &zero,
            ctx.outputs[0].buffer,
            false,
            &conv2d::Launch::TUNED,
        )?;
        packed_input.keep(ctx.kept);
        Ok(d)
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let s = self.shape(&[ctx.inputs[0].shape, ctx.inputs[1].shape])?;
        let dz = ctx.grad_outputs[0].buffer;
        let dx = ctx.grad_inputs[0].as_ref().map(|t| t.buffer);
        if ctx.grad_inputs[1].is_none() {
            return match dx {
                Some(dx) => conv2d::backward_data(
                    ctx.gpu,
                    &s,
                    dz,
                    ctx.inputs[1].buffer,
                    dx,
                    &conv2d::Launch::TUNED,
                ),
                None => Ok(Vec::new()),
            };
        }
        let packed_input = conv2d::PackedActivation::kept(ctx.kept);
        let dw = ctx.grad_inputs[1]
            .as_ref()
            .map_or(ctx.scratch[0].buffer, |t| t.buffer);
        conv2d::backward(
            ctx.gpu,
            &s,
            ctx.inputs[0].buffer,
            packed_input.as_deref(),
            ctx.inputs[1].buffer,
            dz,
            dx,
            dw,
            None,
        )
    }
}

/// Training batch norm over NCHW, optionally with LeakyReLU(0.1) fused:
/// inputs x `[N, C, H, W]`, gamma `[C]`, beta `[C]`; outputs y (same shape
/// as x) and `stats [2, C]` (batch mean, biased batch variance) for the
/// running update. `stats` is not differentiated: its output gradient is
/// ignored (nothing differentiable reads it).
#[derive(Clone, Copy, Debug)]
pub struct BatchNorm {
    pub leaky: bool,
}

impl BatchNorm {
    pub fn shape(inputs: &[&[usize]]) -> Result<BatchNormShape> {
        match inputs {
            [x, g, b]
                if x.len() == 4 && g.len() == 1 && b.len() == 1 && g[0] == x[1] && b[0] == x[1] =>
            {
                let s = BatchNormShape {
                    batch: x[0],
                    channels: x[1],
                    plane: x[2] * x[3],
                };
                s.validate()?;
                Ok(s)
            }
            _ => bail!("batch norm: wants x [N, C, H, W], gamma [C], beta [C]; got {inputs:?}"),
        }
    }
}

impl Op for BatchNorm {
    fn name(&self) -> &'static str {
        "batch_norm"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let refs: Vec<&[usize]> = inputs.iter().map(|s| s.as_slice()).collect();
        let s = Self::shape(&refs)?;
        Ok(vec![inputs[0].clone(), vec![2, s.channels]])
    }

    /// gsum `[2, C]`, and stand-ins for dgamma / dbeta when unwanted.
    fn backward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        let c = inputs[0][1];
        vec![vec![2, c], vec![c], vec![c]]
    }

    fn backward_uses_input(&self, i: usize) -> bool {
        i < 2
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = Self::shape(&[
            ctx.inputs[0].shape,
            ctx.inputs[1].shape,
            ctx.inputs[2].shape,
        ])?;
        batch_norm::forward(
            ctx.gpu,
            &s,
            self.leaky,
            ctx.inputs[0].buffer,
            ctx.inputs[1].buffer,
            ctx.inputs[2].buffer,
            ctx.outputs[1].buffer,
            ctx.outputs[0].buffer,
        )
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let s = Self::shape(&[
            ctx.inputs[0].shape,
            ctx.inputs[1].shape,
            ctx.inputs[2].shape,
        ])?;
        if ctx.grad_inputs.iter().all(|g| g.is_none()) {
            return Ok(Vec::new());
        }
        let dgamma = ctx.grad_inputs[1]
            .as_ref()
            .map_or(ctx.scratch[1].buffer, |t| t.buffer);
        let dbeta = ctx.grad_inputs[2]
            .as_ref()
            .map_or(ctx.scratch[2].buffer, |t| t.buffer);
        batch_norm::backward(
            ctx.gpu,
            &s,
            self.leaky,
            ctx.inputs[0].buffer,
            ctx.outputs[0].buffer,
            ctx.grad_outputs[0].buffer,
            ctx.inputs[1].buffer,
            ctx.outputs[1].buffer,
            ctx.scratch[0].buffer,
            dgamma,
            dbeta,
            ctx.grad_inputs[0].as_ref().map(|t| t.buffer),
        )
    }
}

/// The output layer of standardised targets: raw `[R, 12]`, mean `[6]`,
/// std `[6]` -> `[R, 12]` with `xi = mean + std * z`, `s = s_z + 2 ln std`.
/// mean and std are fixed data (graph inputs): no gradient reaches them.
#[derive(Clone, Copy, Debug)]
pub struct Destandardise;

impl Op for Destandardise {
    fn name(&self) -> &'static str {
        "destandardise"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [r, m, s] if r.len() == 2 && r[1] == 12 && m == &[6] && s == &[6] => {
                Ok(vec![r.clone()])
            }
            _ => bail!("destandardise: wants raw [R, 12], mean [6], std [6]; got {inputs:?}"),
        }
    }

    fn differentiable_input(&self, i: usize) -> bool {
        i == 0
    }

    fn backward_uses_input(&self, i: usize) -> bool {
        i == 2
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, ctx: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let rows = ctx.inputs[0].shape[0];
        Ok(vec![batch_norm::destandardise(
            ctx.gpu,
            rows,
            ctx.inputs[0].buffer,
            ctx.inputs[1].buffer,
            ctx.inputs[2].buffer,
            ctx.outputs[0].buffer,
        )?])
    }

    fn backward(&self, ctx: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(draw) = &ctx.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        let rows = ctx.inputs[0].shape[0];
        Ok(vec![batch_norm::destandardise_backward(
            ctx.gpu,
            rows,
            ctx.grad_outputs[0].buffer,
            ctx.inputs[2].buffer,
            draw.buffer,
        )?])
    }
}
