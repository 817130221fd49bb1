//! Global average pooling of NCHW tensors (`shaders/pool.wgsl`):
//! `[N, C, H, W] -> [N, C]`.

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::Result;

const SHADER: &str = crate::shaders::POOL.source;
const WG: u32 = 64;

crate::kernel_params! {
    /// `shaders/pool.wgsl`
    struct PoolParams { planes: u32, plane_size: u32, row_threads: u32, _pad: u32 }
}

/// Records `y[p] = mean(x[p, ..plane_size])` for `planes` = N * C planes.
pub fn forward(
    gpu: &Gpu,
    planes: usize,
    plane_size: usize,
    x: &wgpu::Buffer,
    y: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(x, planes * plane_size, "global_avg_pool input")?;
    check_len(y, planes, "global_avg_pool output")?;
    let (grid, row_threads) = grid_for(gpu, planes, WG)?;
    let spec = KernelSpec::new("pool", SHADER, "global_avg_pool").with("WG", WG as f64);
    gpu.dispatch(
        &spec,
        &PoolParams {
            planes: word(planes, "planes")?,
            plane_size: word(plane_size, "plane size")?,
            row_threads,
            _pad: 0,
        },
        &[x, y],
        grid,
    )
}

/// Records `dx[p, i] = dy[p] / plane_size` (dx overwritten).
pub fn backward(
    gpu: &Gpu,
    planes: usize,
    plane_size: usize,
    dy: &wgpu::Buffer,
    dx: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(dy, planes, "global_avg_pool grad output")?;
    check_len(dx, planes * plane_size, "global_avg_pool grad input")?;
    let (grid, row_threads) = grid_for(gpu, planes * plane_size, WG)?;
    let spec = KernelSpec::new("pool", SHADER, "global_avg_pool_bwd").with("WG", WG as f64);
    gpu.dispatch(
        &spec,
        &PoolParams {
            planes: word(planes, "planes")?,
            plane_size: word(plane_size, "plane size")?,
            row_threads,
            _pad: 0,
        },
        &[dy, dx],
        grid,
    )
}
