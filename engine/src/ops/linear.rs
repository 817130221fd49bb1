//! Linear layer `Y = X W^T + b` (PyTorch layout: W is `[out, in]`).
//! Inputs: X `[batch, in]`, W `[out, in]`, b `[out]`.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::gemm::{gemm, GemmShape};
use crate::ops::reduce::column_sum;
use anyhow::{bail, Result};

pub struct Linear;

fn dims(inputs: &[&[usize]]) -> Result<(usize, usize, usize)> {
    match inputs {
        [x, w, b]
            if x.len() == 2 && w.len() == 2 && b.len() == 1 && x[1] == w[1] && b[0] == w[0] =>
        {
            Ok((x[0], x[1], w[0]))
        }
        _ => bail!("linear wants X [batch, in], W [out, in], b [out]; got {inputs:?}"),
    }
}

impl Op for Linear {
    fn name(&self) -> &'static str {
        "linear"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let refs: Vec<&[usize]> = inputs.iter().map(|s| s.as_slice()).collect();
        let (batch, _, out) = dims(&refs)?;
        Ok(vec![vec![batch, out]])
    }

    // X for dW, W for dX; the output is not needed.
    fn backward_uses_input(&self, i: usize) -> bool {
        i < 2
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let (batch, inp, out) = dims(&[c.inputs[0].shape, c.inputs[1].shape, c.inputs[2].shape])?;
        let s = GemmShape::new(batch, out, inp).trans_b();
        Ok(vec![gemm(
            c.gpu,
            &s,
            c.inputs[0].buffer,
            c.inputs[1].buffer,
            Some(c.inputs[2].buffer),
            c.outputs[0].buffer,
        )?])
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let (batch, inp, out) = dims(&[c.inputs[0].shape, c.inputs[1].shape, c.inputs[2].shape])?;
        let dy = c.grad_outputs[0].buffer;
        let mut d = Vec::new();
        if let Some(dx) = c.grad_inputs[0] {
            d.push(gemm(
                c.gpu,
                &GemmShape::new(batch, inp, out),
                dy,
                c.inputs[1].buffer,
                None,
                dx.buffer,
            )?);
        }
        if let Some(dw) = c.grad_inputs[1] {
            d.push(gemm(
                c.gpu,
                &GemmShape::new(out, inp, batch).trans_a(),
                dy,
                c.inputs[0].buffer,
                None,
                dw.buffer,
            )?);
        }
        if let Some(db) = c.grad_inputs[2] {
            d.push(column_sum(c.gpu, batch, out, 1.0, dy, db.buffer)?);
        }
        Ok(d)
    }
}
