//! Batched SE(3) kernels (`shaders/se3_kernels.wgsl`) built on the same
//! helpers as the loss: the streaming pose + covariance update that
//! inference needs (`P_i = P_{i-1} exp(xi_i)`, `Sigma_i` by 4th-order
//! compounding with `diag(exp s_i)`), and exp/log (for checking the f32
//! helpers against `src/lie`). One invocation per problem.

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::Result;

/// `shaders/se3_kernels.wgsl` after the SE(3) and compounding helpers it requires.
pub const ACCUMULATE_SHADER: &str = crate::shaders::SE3_KERNELS.source;
/// `shaders/se3_exp_log.wgsl` after the SE(3) helpers.
pub const EXP_LOG_SHADER: &str = crate::shaders::SE3_EXP_LOG.source;
const WG: u32 = 64;

crate::kernel_params! {
    /// `shaders/se3_kernels.wgsl` and `shaders/se3_exp_log.wgsl`
    struct Se3Params { n: u32, row_threads: u32, _pad: [u32; 2] }
}

/// `poses_out[i] = poses[i] exp(xi_i)`, `covs_out[i] = compound(covs[i],
/// diag(exp s_i), poses[i])` for `n` problems: poses `[n, 4, 4]`, covs
/// `[n, 6, 6]` (row-major), outputs `[n, 12]` (`[xi, s]`).
pub fn accumulate(
    gpu: &Gpu,
    n: usize,
    poses: &wgpu::Buffer,
    covs: &wgpu::Buffer,
    outputs: &wgpu::Buffer,
    poses_out: &wgpu::Buffer,
    covs_out: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(poses, n * 16, "accumulate poses")?;
    check_len(covs, n * 36, "accumulate covariances")?;
    check_len(outputs, n * 12, "accumulate outputs")?;
    check_len(poses_out, n * 16, "accumulate poses out")?;
    check_len(covs_out, n * 36, "accumulate covariances out")?;
    let (grid, row) = grid_for(gpu, n, WG)?;
    let spec =
        KernelSpec::new("se3_accumulate", ACCUMULATE_SHADER, "accumulate").with("WG", WG as f64);
    gpu.dispatch(
        &spec,
        &Se3Params {
            n: word(n, "n")?,
            row_threads: row,
            _pad: [0; 2],
        },
        &[poses, covs, outputs, poses_out, covs_out],
        grid,
    )
}

/// `poses_out[i] = exp(xi_i)` (`[n, 4, 4]`) and `logs[i] = log(exp(xi_i))`
/// (`[n, 6]`) for tangents `[n, 6]`.
pub fn exp_log(
    gpu: &Gpu,
    n: usize,
    tangents: &wgpu::Buffer,
    poses_out: &wgpu::Buffer,
    logs: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(tangents, n * 6, "exp_log tangents")?;
    check_len(poses_out, n * 16, "exp_log poses")?;
    check_len(logs, n * 6, "exp_log logs")?;
    let (grid, row) = grid_for(gpu, n, WG)?;
    let spec = KernelSpec::new("se3_exp_log", EXP_LOG_SHADER, "exp_log").with("WG", WG as f64);
    gpu.dispatch(
        &spec,
        &Se3Params {
            n: word(n, "n")?,
            row_threads: row,
            _pad: [0; 2],
        },
        &[tangents, poses_out, logs],
        grid,
    )
}
