//! Channel-block copies between NCHW tensors (`shaders/channel_block.wgsl`):
//! the kernel behind channel concatenation and the top-left crop, forward and
//! backward.

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::{ensure, Result};

const SHADER: &str = include_str!("../../shaders/channel_block.wgsl");
const WG: u32 = 256;

/// One side of a block copy: a tensor `[batch, channels, h, w]` and the
/// first channel of the block in it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockSide {
    pub channels: usize,
    pub first_channel: usize,
    pub h: usize,
    pub w: usize,
}

/// Records `dst[n, dst.first + c, h, w] = src[n, src.first + c, h, w]` for
/// `c < channels` and every (h, w) of dst, zero where (h, w) is outside src.
pub fn place_block(
    gpu: &Gpu,
    batch: usize,
    channels: usize,
    src: (&wgpu::Buffer, BlockSide),
    dst: (&wgpu::Buffer, BlockSide),
) -> Result<Dispatch> {
    let (sb, s) = src;
    let (db, d) = dst;
    ensure!(
        s.first_channel + channels <= s.channels,
        "channel block: source channels {}..{} beyond its {}",
        s.first_channel,
        s.first_channel + channels,
        s.channels
    );
    ensure!(
        d.first_channel + channels <= d.channels,
        "channel block: destination channels {}..{} beyond its {}",
        d.first_channel,
        d.first_channel + channels,
        d.channels
    );
    check_len(sb, batch * s.channels * s.h * s.w, "channel block source")?;
    check_len(
        db,
        batch * d.channels * d.h * d.w,
        "channel block destination",
    )?;
    let total = batch * channels * d.h * d.w;
    let (grid, row_threads) = grid_for(gpu, total, WG)?;
    let words = [
        word(total, "channel block size")?,
        row_threads,
        word(channels, "channels")?,
        0,
        word(d.channels, "channels")?,
        word(d.first_channel, "channel")?,
        word(d.h, "height")?,
        word(d.w, "width")?,
        word(s.channels, "channels")?,
        word(s.first_channel, "channel")?,
        word(s.h, "height")?,
        word(s.w, "width")?,
    ];
    let spec = KernelSpec::new("channel_block", SHADER, "place_block").with("WG", WG as f64);
    gpu.dispatch(&spec, &words, &[sb, db], grid)
}
