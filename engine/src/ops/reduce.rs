//! Deterministic tree reductions (`shaders/reduce.wgsl`): sum, mean, sum of
//! squares of any length, in a fixed order, without float atomics; and the
//! column sum used for bias gradients.

use super::elementwise;
use super::launch::{check_len, grid_for, word};
use crate::gpu::{kernel::grid_1d, Dispatch, Gpu, KernelSpec};
use anyhow::Result;

const SHADER: &str = crate::shaders::REDUCE.source;

crate::kernel_params! {
    /// `shaders/reduce.wgsl`
    struct ReduceParams { n: u32, rows: u32, scale: f32, _pad: u32 }
}
/// Values one workgroup reduces per pass (WG * ITEMS in the shader).
pub const CHUNK: usize = 256 * 4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reduction {
    Sum,
    Mean,
    SumSquares,
}

/// Lengths of the intermediate buffers (one per pass but the last) that
/// [`reduce`] needs for `n` values.
pub fn scratch_lens(n: usize) -> Vec<usize> {
    let mut lens = Vec::new();
    let mut len = n.div_ceil(CHUNK);
    while len > 1 {
        lens.push(len);
        len = len.div_ceil(CHUNK);
    }
    lens
}

/// Records the passes that reduce `x[..n]` into `out[0]`. `scratch` holds
/// buffers of at least [`scratch_lens`]`(n)` values. An empty input gives 0.
pub fn reduce(
    gpu: &Gpu,
    kind: Reduction,
    n: usize,
    x: &wgpu::Buffer,
    scratch: &[&wgpu::Buffer],
    out: &wgpu::Buffer,
) -> Result<Vec<Dispatch>> {
    check_len(x, n, "reduce input")?;
    check_len(out, 1, "reduce output")?;
    if n == 0 {
        return Ok(vec![elementwise::fill(gpu, 1, 0.0, out)?]);
    }
    let lens = scratch_lens(n);
    if scratch.len() < lens.len() {
        anyhow::bail!(
            "reduce of {n} values needs {} scratch buffers, got {}",
            lens.len(),
            scratch.len()
        );
    }
    let mut dispatches = Vec::new();
    let mut src = x;
    let mut len = n;
    for pass in 0..=lens.len() {
        let last = pass == lens.len();
        let dst = if last { out } else { scratch[pass] };
        let groups = len.div_ceil(CHUNK);
        if !last {
            check_len(dst, groups, "reduce scratch")?;
        }
        let scale = if last && kind == Reduction::Mean {
            1.0 / n as f32
        } else {
            1.0
        };
        let square = pass == 0 && kind == Reduction::SumSquares;
        let spec =
            KernelSpec::new("reduce", SHADER, "reduce_pass").with("SQUARE", square as u32 as f64);
        let grid = grid_1d(
            word(groups, "reduce workgroups")?,
            gpu.limits.max_compute_workgroups_per_dimension,
        );
        dispatches.push(gpu.dispatch(
            &spec,
            &ReduceParams {
                n: word(len, "reduce n")?,
                rows: 0,
                scale,
                _pad: 0,
            },
            &[src, dst],
            grid,
        )?);
        src = dst;
        len = groups;
    }
    Ok(dispatches)
}

/// Records `out[c] = scale * sum_r x[r, c]` for `x` of shape `[rows, cols]`.
pub fn column_sum(
    gpu: &Gpu,
    rows: usize,
    cols: usize,
    scale: f32,
    x: &wgpu::Buffer,
    out: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(x, rows * cols, "column_sum input")?;
    check_len(out, cols, "column_sum output")?;
    let (grid, _) = grid_for(gpu, cols, 64)?;
    if grid[1] > 1 {
        anyhow::bail!("column_sum over {cols} columns exceeds one grid row");
    }
    let spec = KernelSpec::new("reduce", SHADER, "column_sum");
    gpu.dispatch(
        &spec,
        &ReduceParams {
            n: word(cols, "columns")?,
            rows: word(rows, "rows")?,
            scale,
            _pad: 0,
        },
        &[x, out],
        grid,
    )
}
