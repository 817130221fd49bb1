//! Channel concatenation of NCHW tensors of one batch and spatial size
//! (`torch.cat(dim=1)`): each input is copied into its channel range; the
//! backward copies each range of the output gradient back out.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::channel_block::{place_block, BlockSide};
use anyhow::{bail, Result};

#[derive(Clone, Copy, Debug)]
pub struct Concat;

impl Op for Concat {
    fn name(&self) -> &'static str {
        "concat"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        let Some(first) = inputs.first() else {
            bail!("concat needs at least one input")
        };
        if inputs
            .iter()
            .any(|s| s.len() != 4 || s[0] != first[0] || s[2..] != first[2..])
        {
            bail!("concat wants NCHW inputs of one batch and spatial size, got {inputs:?}");
        }
        Ok(vec![vec![
            first[0],
            inputs.iter().map(|s| s[1]).sum(),
            first[2],
            first[3],
        ]])
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        false
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let o = c.outputs[0].shape;
        let (n, total, h, w) = (o[0], o[1], o[2], o[3]);
        let mut first = 0;
        let mut d = Vec::new();
        for x in c.inputs {
            let ch = x.shape[1];
            let src = BlockSide {
                channels: ch,
                first_channel: 0,
                h,
                w,
            };
            let dst = BlockSide {
                channels: total,
                first_channel: first,
                h,
                w,
            };
            d.push(place_block(
                c.gpu,
                n,
                ch,
                (x.buffer, src),
                (c.outputs[0].buffer, dst),
            )?);
            first += ch;
        }
        Ok(d)
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let o = c.outputs[0].shape;
        let (n, total, h, w) = (o[0], o[1], o[2], o[3]);
        let mut first = 0;
        let mut d = Vec::new();
        for (x, dx) in c.inputs.iter().zip(c.grad_inputs) {
            let ch = x.shape[1];
            if let Some(dx) = dx {
                let src = BlockSide {
                    channels: total,
                    first_channel: first,
                    h,
                    w,
                };
                let dst = BlockSide {
                    channels: ch,
                    first_channel: 0,
                    h,
                    w,
                };
                d.push(place_block(
                    c.gpu,
                    n,
                    ch,
                    (c.grad_outputs[0].buffer, src),
                    (dx.buffer, dst),
                )?);
            }
            first += ch;
        }
        Ok(d)
    }
}
