//! Transposed convolution (PyTorch `ConvTranspose2d`, weights
//! `[in, out, k, k]`) with an optional bias and LeakyReLU(0.1), on the
//! kernels of `ops::conv_transpose2d`. Inputs `x, w` or `x, w, b`. As in
//! `conv2d`, the sign of the output equals that of the pre-activation, so the
//! backward takes the slope from the output and saves nothing.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::conv_transpose2d::{self, ConvTranspose2dShape};
use crate::ops::elementwise::{binary, Binary, LEAKY_SLOPE};
use anyhow::{bail, Result};

#[derive(Clone, Copy, Debug)]
pub struct ConvTranspose2d {
    pub stride: usize,
    pub padding: usize,
    pub leaky: bool,
}

impl ConvTranspose2d {
    fn shape(&self, inputs: &[&[usize]]) -> Result<ConvTranspose2dShape> {
        let (x, w, b) = match inputs {
            [x, w] => (*x, *w, None),
            [x, w, b] => (*x, *w, Some(*b)),
            _ => bail!(
                "conv_transpose2d takes x, w and optionally b; got {} inputs",
                inputs.len()
            ),
        };
        match (x, w) {
            ([n, ci, h, wd], [wci, co, kh, kw]) if ci == wci && kh == kw && b.is_none_or(|b| b == [*co]) => {
                let s = ConvTranspose2dShape { batch: *n, in_channels: *ci, in_h: *h, in_w: *wd, out_channels: *co, kernel: *kh, stride: self.stride, padding: self.padding };
                s.validate()?;
                Ok(s)
            }
            _ => bail!("conv_transpose2d wants x [N, Ci, H, W], w [Ci, Co, k, k] and b [Co]; got {inputs:?}"),
        }
    }

    fn shape_of(&self, inputs: &[crate::tensor::TensorRef]) -> Result<ConvTranspose2dShape> {
        let shapes: Vec<&[usize]> = inputs.iter().map(|t| t.shape).collect();
        self.shape(&shapes)
    }
}

impl Op for ConvTranspose2d {
    fn name(&self) -> &'static str {
        "conv_transpose2d"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let refs: Vec<&[usize]> = inputs.iter().map(|s| s.as_slice()).collect();
        let s = self.shape(&refs)?;
        Ok(vec![vec![s.batch, s.out_channels, s.out_h(), s.out_w()]])
    }

    /// dz, and stand-ins for dw / db when only one of them is wanted.
    fn backward_scratch_shapes(&self, inputs: &[Shape]) -> Vec<Shape> {
        let y = self
            .output_shapes(inputs)
            .map(|o| o[0].clone())
            .unwrap_or_default();
        let mut v = vec![y, inputs[1].clone()];
        if let Some(b) = inputs.get(2) {
            v.push(b.clone());
        }
        v
    }

    // x for dw, w for dx; the bias is not read.
    fn backward_uses_input(&self, i: usize) -> bool {
        i < 2
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        self.leaky
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = self.shape_of(c.inputs)?;
        let b = c.inputs.get(2).map(|t| t.buffer);
        conv_transpose2d::forward(
            c.gpu,
            &s,
            c.inputs[0].buffer,
            c.inputs[1].buffer,
            b,
            c.outputs[0].buffer,
            self.leaky,
            LEAKY_SLOPE,
        )
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let s = self.shape_of(c.inputs)?;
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
        if let Some(dx) = c.grad_inputs[0] {
            d.extend(conv_transpose2d::backward_input(
                c.gpu,
                &s,
                dz,
                c.inputs[1].buffer,
                dx.buffer,
            )?);
        }
        let want_b = c.grad_inputs.get(2).copied().flatten();
        if c.grad_inputs[1].is_some() || want_b.is_some() {
            let dw = c.grad_inputs[1].map_or(c.scratch[1].buffer, |g| g.buffer);
            let db = if c.inputs.len() == 3 {
                Some(want_b.map_or(c.scratch[2].buffer, |g| g.buffer))
            } else {
                None
            };
            d.extend(conv_transpose2d::backward_weight(
                c.gpu,
                &s,
                c.inputs[0].buffer,
                dz,
                dw,
                db,
            )?);
        }
        Ok(d)
    }
}
