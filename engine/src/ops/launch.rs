//! Small helpers shared by the op launchers: grids for 1-D kernels, the
//! workgroup of tree reductions, and buffer size checks (a clear error at
//! record time instead of a GPU fault).

use crate::gpu::{kernel::grid_1d, Gpu};
use anyhow::{bail, Result};

/// A grid of `wg`-wide workgroups covering `threads` invocations, and the
/// number of invocations per grid row (kernels rebuild the linear index as
/// `gid.x + gid.y * row_threads`).
pub fn grid_for(gpu: &Gpu, threads: usize, wg: u32) -> Result<([u32; 3], u32)> {
    let groups = threads.div_ceil(wg as usize);
    if groups > u32::MAX as usize {
        bail!("{threads} invocations do not fit a dispatch grid");
    }
    let grid = grid_1d(
        groups as u32,
        gpu.limits.max_compute_workgroups_per_dimension,
    );
    Ok((grid, grid[0] * wg))
}

/// Invocations per workgroup of a kernel that reduces in a workgroup-memory
/// tree with a barrier per level (batch-norm statistics, gradient norms,
/// bias gradients): `wide` on GPUs, one SIMD row (8 lanes on lavapipe) on CPU
/// adapters, where a wider workgroup runs as coroutines that switch at every
/// barrier. Measured on lavapipe with `uvo bench --profile --presets small`:
/// the nine batch-norm layers' reductions took 196 ms a step at 256 lanes,
/// 110 at 64, 96 at 32 and 88 at 8.
pub fn tree_workgroup(gpu: &Gpu, wide: u32) -> u32 {
    if gpu.info.device_type == wgpu::DeviceType::Cpu {
        8
    } else {
        wide
    }
}

/// Fails unless `buffer` holds at least `elems` f32 values.
pub fn check_len(buffer: &wgpu::Buffer, elems: usize, what: &str) -> Result<()> {
    let need = (elems * 4) as u64;
    if buffer.size() < need {
        bail!("{what}: buffer of {} bytes is smaller than the {elems} f32 values ({need} bytes) it must hold", buffer.size());
    }
    Ok(())
}

/// u32 parameter word from a size, with an error instead of truncation.
pub fn word(v: usize, what: &str) -> Result<u32> {
    u32::try_from(v)
        .map_err(|_| anyhow::anyhow!("{what} = {v} exceeds the 32-bit range of kernel parameters"))
}
