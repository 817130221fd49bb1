//! Channel-block copies between NCHW tensors (`shaders/channel_block.wgsl`):
//! the kernel behind channel concatenation and the top-left crop, forward and
//! backward.

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::{ensure, Result};

const SHADER: &str = crate::shaders::CHANNEL_BLOCK.source;
const WG: u32 = 256;

crate::kernel_params! {
    /// `shaders/channel_block.wgsl`
    struct BlockParams {
        total: u32,
        row_threads: u32,
        channels: u32,
        _pad: u32,
        dst_c: u32,
        dst_c0: u32,
        dst_h: u32,
        dst_w: u32,
        src_c: u32,
        src_c0: u32,
        src_h: u32,
        src_w: u32,
    }
}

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
    let params = BlockParams {
        total: word(total, "channel block size")?,
        row_threads,
        channels: word(channels, "channels")?,
        _pad: 0,
        dst_c: word(d.channels, "channels")?,
        dst_c0: word(d.first_channel, "channel")?,
        dst_h: word(d.h, "height")?,
        dst_w: word(d.w, "width")?,
        src_c: word(s.channels, "channels")?,
        src_c0: word(s.first_channel, "channel")?,
        src_h: word(s.h, "height")?,
        src_w: word(s.w, "width")?,
    };
    let spec = KernelSpec::new("channel_block", SHADER, "place_block").with("WG", WG as f64);
    gpu.dispatch(&spec, &params, &[sb, db], grid)
}
