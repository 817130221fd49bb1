//! conv2d (NCHW, weights `[Co, Ci, Kh, Kw]`, bias `[Co]`) with optional
//! fused LeakyReLU, on the kernels of `ops::conv2d`. The backward first
//! turns the output gradient into the pre-activation gradient `dz`; with
//! slope > 0 the sign of the output equals the sign of the pre-activation,
//! so the output alone decides the slope and no pre-activation is saved.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::conv2d::{self, Conv2dShape};
use crate::ops::elementwise::{binary, Binary, LEAKY_SLOPE};
use anyhow::{bail, Result};

#[derive(Clone, Copy, Debug)]
pub struct Conv2d {
    pub stride: usize,
    pub padding: usize,
    pub leaky: bool,
}

impl Conv2d {
    fn shape(&self, x: &[usize], w: &[usize], b: &[usize]) -> Result<Conv2dShape> {
        match (x, w, b) {
            ([n, ci, h, wd], [co, wci, kh, kw], [bco]) if ci == wci && co == bco => {
                let s = Conv2dShape {
                    batch: *n,
                    in_channels: *ci,
                    in_h: *h,
                    in_w: *wd,
                    out_channels: *co,
                    kernel_h: *kh,
                    kernel_w: *kw,
                    stride: self.stride,
                    padding: self.padding,
                };
                s.validate()?;
                Ok(s)
            }
            _ => bail!(
                "conv2d wants x [N, Ci, H, W], w [Co, Ci, Kh, Kw], b [Co]; got {x:?}, {w:?}, {b:?}"
            ),
        }
    }
}

impl Op for Conv2d {
    fn name(&self) -> &'static str {
        "conv2d"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let [x, w, b] = inputs else {
            bail!("conv2d takes x, w, b; got {} inputs", inputs.len())
        };
        let s = self.shape(x, w, b)?;
        Ok(vec![vec![s.batch, s.out_channels, s.out_h(), s.out_w()]])
    }

    fn backward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        // dz, and a stand-in for dw when only db is wanted.
        let y = self
            .output_shapes(inputs)
            .map(|o| o[0].clone())
            .unwrap_or_default();
        vec![y, inputs[1].clone()]
    }

    // x for dw, w for dx, the output's sign for the LeakyReLU slope.
    fn backward_uses_input(&self, i: usize) -> bool {
        i < 2
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        self.leaky
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = self.shape(c.inputs[0].shape, c.inputs[1].shape, c.inputs[2].shape)?;
        let (d, packed_input) = conv2d::forward_keeping_input(
            c.gpu,
            &s,
            c.inputs[0].buffer,
            c.inputs[1].buffer,
            c.inputs[2].buffer,
            c.outputs[0].buffer,
            self.leaky,
            &conv2d::Launch::TUNED,
        )?;
        packed_input.keep(c.kept);
        // The weights' packing reads w alone into the op's own buffer: with
        // fixed parameters, once.
        Ok(d.into_iter()
            .map(|d| match d.label {
                "pack_weight" => d.reading_only_inputs(&[1]),
                _ => d,
            })
            .collect())
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let s = self.shape(c.inputs[0].shape, c.inputs[1].shape, c.inputs[2].shape)?;
        let mut d = Vec::new();
        let dz = if self.leaky {
            let dz = c.scratch[0].buffer;
            d.push(binary(
                c.gpu,
                Binary::LeakyReluBwd(LEAKY_SLOPE),
                s.output_len(),
                c.outputs[0].buffer,
                c.grad_outputs[0].buffer,
                dz,
            )?);
            dz
        } else {
            c.grad_outputs[0].buffer
        };
        let packed_input = conv2d::PackedActivation::kept(c.kept);
        if c.grad_inputs[1].is_some() || c.grad_inputs[2].is_some() {
            let dw = c.grad_inputs[1].map_or(c.scratch[1].buffer, |g| g.buffer);
            d.extend(conv2d::backward(
                c.gpu,
                &s,
                c.inputs[0].buffer,
                packed_input.as_deref(),
                c.inputs[1].buffer,
                dz,
                c.grad_inputs[0].map(|g| g.buffer),
                dw,
                c.grad_inputs[2].map(|g| g.buffer),
            )?);
        } else if let Some(dx) = c.grad_inputs[0] {
            d.extend(conv2d::backward_data(
                c.gpu,
                &s,
                dz,
                c.inputs[1].buffer,
                dx.buffer,
                &conv2d::Launch::TUNED,
            )?);
        }
        Ok(d)
    }
}
