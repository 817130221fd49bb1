//! The top-left `h x w` window of an NCHW tensor (FlowNetS's `crop_like`:
//! a stride-2 upsampling of an odd size is one larger than the skip it
//! joins). The backward pads the window's gradient with zeros.

use crate::gpu::Dispatch;
use crate::op::{BackwardCtx, ForwardCtx, Op, Shape};
use crate::ops::channel_block::{place_block, BlockSide};
use anyhow::{bail, Result};

#[derive(Clone, Copy, Debug)]
pub struct Crop {
    pub h: usize,
    pub w: usize,
}

impl Op for Crop {
    fn name(&self) -> &'static str {
        "crop"
    }

    fn output_shapes(&self, inputs: &[Shape]) -> Result<Vec<Shape>> {
        match inputs {
            [s] if s.len() == 4
                && self.h >= 1
                && self.w >= 1
                && self.h <= s[2]
                && self.w <= s[3] =>
            {
                Ok(vec![vec![s[0], s[1], self.h, self.w]])
            }
            _ => bail!(
                "crop to {}x{} wants one NCHW input at least that large, got {inputs:?}",
                self.h,
                self.w
            ),
        }
    }

    fn backward_uses_input(&self, _i: usize) -> bool {
        false
    }

    fn backward_uses_output(&self, _i: usize) -> bool {
        false
    }

    fn forward(&self, c: &ForwardCtx) -> Result<Vec<Dispatch>> {
        let s = c.inputs[0].shape;
        let src = BlockSide {
            channels: s[1],
            first_channel: 0,
            h: s[2],
            w: s[3],
        };
        let dst = BlockSide {
            channels: s[1],
            first_channel: 0,
            h: self.h,
            w: self.w,
        };
        Ok(vec![place_block(
            c.gpu,
            s[0],
            s[1],
            (c.inputs[0].buffer, src),
            (c.outputs[0].buffer, dst),
        )?])
    }

    fn backward(&self, c: &BackwardCtx) -> Result<Vec<Dispatch>> {
        let Some(dx) = c.grad_inputs[0] else {
            return Ok(Vec::new());
        };
        let s = c.inputs[0].shape;
        let src = BlockSide {
            channels: s[1],
            first_channel: 0,
            h: self.h,
            w: self.w,
        };
        let dst = BlockSide {
            channels: s[1],
            first_channel: 0,
            h: s[2],
            w: s[3],
        };
        Ok(vec![place_block(
            c.gpu,
            s[0],
            s[1],
            (c.grad_outputs[0].buffer, src),
            (dx.buffer, dst),
        )?])
    }
}
