//! Batch normalisation over NCHW with optional fused LeakyReLU
//! (`shaders/batch_norm.wgsl`), its backward through the batch statistics,
//! PyTorch's running-statistics update, and the fixed output layer of
//! standardised targets (`shaders/target_scale.wgsl`).
//!
//! Buffers: `stats [2, C]` = (batch mean, biased batch variance), written by
//! the forward and read by the backward and the running update; `running
//! [2, C]` = (running mean, running variance); `gsum [2, C]` is backward
//! scratch.

use super::launch::{check_len, grid_for, tree_workgroup, word};
use crate::gpu::kernel::grid_1d;
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::{bail, Result};
use wgpu::Buffer;

const SHADER: &str = crate::shaders::BATCH_NORM.source;
const TARGET_SHADER: &str = crate::shaders::TARGET_SCALE.source;
const WG: u32 = 256;

/// PyTorch's defaults (`BatchNorm2d(eps=1e-5, momentum=0.1)`); the shader
/// holds the same eps.
pub const EPS: f32 = 1e-5;
pub const MOMENTUM: f32 = 0.1;

pub fn shader_sources() -> [(&'static str, &'static str); 2] {
    [("batch_norm", SHADER), ("target_scale", TARGET_SHADER)]
}

/// An NCHW tensor seen per channel: `plane` = H * W.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchNormShape {
    pub batch: usize,
    pub channels: usize,
    pub plane: usize,
}

impl BatchNormShape {
    pub fn len(&self) -> usize {
        self.batch * self.channels * self.plane
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values each channel's statistics are taken over (N * H * W).
    pub fn count(&self) -> usize {
        self.batch * self.plane
    }

    pub fn validate(&self) -> Result<()> {
        if self.channels == 0 || self.count() == 0 {
            bail!("batch norm over {self:?}: needs at least one channel and one value per channel");
        }
        word(self.len(), "batch norm elements")?;
        Ok(())
    }

    fn words(&self, row_threads: u32, unbias: f32) -> Result<BatchNormParams> {
        Ok(BatchNormParams {
            batch: word(self.batch, "batch")?,
            channels: word(self.channels, "channels")?,
            plane: word(self.plane, "plane")?,
            row_threads,
            unbias,
            momentum: MOMENTUM,
            _pad: [0; 2],
        })
    }
}

/// Every entry gets the slope (an override without a default must be set);
/// the entries that apply or undo the activation also say whether to.
fn spec(entry: &'static str, leaky: Option<bool>) -> KernelSpec {
    let s = KernelSpec::new("batch_norm", SHADER, entry)
        .with("SLOPE", super::elementwise::LEAKY_SLOPE as f64)
        .with("SKIPPED", super::optim::SCALAR_SKIPPED as f64);
    match leaky {
        Some(l) => s.with("LEAKY", l as u32 as f64),
        None => s,
    }
}

fn per_channel_grid(gpu: &Gpu, s: &BatchNormShape) -> Result<[u32; 3]> {
    Ok(grid_1d(
        word(s.channels, "channels")?,
        gpu.limits.max_compute_workgroups_per_dimension,
    ))
}

/// Values of one (n, c) plane per invocation of the element-wise kernels
/// (`PER` in the WGSL).
const PER_INVOCATION: usize = 8;

crate::kernel_params! {
    /// `shaders/batch_norm.wgsl` (every entry point)
    struct BatchNormParams {
        batch: u32,
        channels: u32,
        plane: u32,
        row_threads: u32,
        unbias: f32,
        momentum: f32,
        _pad: [u32; 2],
    }
}

crate::kernel_params! {
    /// `shaders/target_scale.wgsl`
    struct TargetParams { n: u32, row_threads: u32, _pad: [u32; 2] }
}

/// Invocations of `normalise` and `backward_data`: one per run of up to
/// [`PER_INVOCATION`] values of a plane.
fn elementwise_threads(s: &BatchNormShape) -> usize {
    s.batch * s.channels * s.plane.div_ceil(PER_INVOCATION)
}

/// Records the training forward: `stats` from `x`, then
/// `y = act(gamma * (x - mean) / sqrt(var + eps) + beta)`.
pub fn forward(
    gpu: &Gpu,
    s: &BatchNormShape,
    leaky: bool,
    x: &Buffer,
    gamma: &Buffer,
    beta: &Buffer,
    stats: &Buffer,
    y: &Buffer,
) -> Result<Vec<Dispatch>> {
    s.validate()?;
    check_len(x, s.len(), "batch norm x")?;
    check_len(y, s.len(), "batch norm y")?;
    check_len(gamma, s.channels, "batch norm gamma")?;
    check_len(beta, s.channels, "batch norm beta")?;
    check_len(stats, 2 * s.channels, "batch norm stats")?;
    let (grid, row_threads) = grid_for(gpu, elementwise_threads(s), WG)?;
    let words = s.words(row_threads, 1.0)?;
    Ok(vec![
        gpu.dispatch(
            &spec("stats", None).with("WG", tree_workgroup(gpu, WG) as f64),
            &words,
            &[x, stats],
            per_channel_grid(gpu, s)?,
        )?,
        gpu.dispatch(
            &spec("normalise", Some(leaky)),
            &words,
            &[x, gamma, beta, stats, y],
            grid,
        )?,
    ])
}

/// Records the backward from `dy`: `dgamma`, `dbeta` (always written; pass
/// scratch when unwanted) and, when given, `dx`. `gsum` is `[2, C]` scratch.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    gpu: &Gpu,
    s: &BatchNormShape,
    leaky: bool,
    x: &Buffer,
    y: &Buffer,
    dy: &Buffer,
    gamma: &Buffer,
    stats: &Buffer,
    gsum: &Buffer,
    dgamma: &Buffer,
    dbeta: &Buffer,
    dx: Option<&Buffer>,
) -> Result<Vec<Dispatch>> {
    s.validate()?;
    for (b, n, what) in [
        (x, s.len(), "x"),
        (y, s.len(), "y"),
        (dy, s.len(), "dy"),
        (gamma, s.channels, "gamma"),
        (stats, 2 * s.channels, "stats"),
        (gsum, 2 * s.channels, "gsum"),
        (dgamma, s.channels, "dgamma"),
        (dbeta, s.channels, "dbeta"),
    ] {
        check_len(b, n, &format!("batch norm backward {what}"))?;
    }
    let (grid, row_threads) = grid_for(gpu, elementwise_threads(s), WG)?;
    let words = s.words(row_threads, 1.0)?;
    let mut out = vec![gpu.dispatch(
        &spec("backward_reduce", Some(leaky)).with("WG", tree_workgroup(gpu, WG) as f64),
        &words,
        &[x, y, dy, stats, gsum, dgamma, dbeta],
        per_channel_grid(gpu, s)?,
    )?];
    if let Some(dx) = dx {
        check_len(dx, s.len(), "batch norm backward dx")?;
        out.push(gpu.dispatch(
            &spec("backward_data", Some(leaky)),
            &words,
            &[x, y, dy, gamma, stats, gsum, dx],
            grid,
        )?);
    }
    Ok(out)
}

/// Records PyTorch's running update of `running [2, C]` from the batch
/// `stats [2, C]`, after the optimizer's update: a step the optimizer
/// skipped (`ops::optim::SCALAR_SKIPPED` set in `optimizer_scalars`) leaves
/// the running statistics as they were. Needs more than one value per
/// channel (the unbiased variance divides by count - 1).
pub fn running_update(
    gpu: &Gpu,
    s: &BatchNormShape,
    stats: &Buffer,
    running: &Buffer,
    optimizer_scalars: &Buffer,
) -> Result<Dispatch> {
    s.validate()?;
    if s.count() < 2 {
        bail!("batch norm running statistics need at least 2 values per channel, the batch gives {} ({s:?})", s.count());
    }
    check_len(stats, 2 * s.channels, "running update stats")?;
    check_len(running, 2 * s.channels, "running update running")?;
    let unbias = (s.count() as f64 / (s.count() as f64 - 1.0)) as f32;
    let (grid, _) = grid_for(gpu, s.channels, 64)?;
    gpu.dispatch(
        &spec("running_update", None),
        &s.words(0, unbias)?,
        &[stats, running, optimizer_scalars],
        grid,
    )
}

/// Records `out = destandardise(raw)` on `rows` rows of 12 (`mean`, `std` `[6]`).
pub fn destandardise(
    gpu: &Gpu,
    rows: usize,
    raw: &Buffer,
    mean: &Buffer,
    std: &Buffer,
    out: &Buffer,
) -> Result<Dispatch> {
    let n = rows * 12;
    check_len(raw, n, "destandardise raw")?;
    check_len(out, n, "destandardise out")?;
    check_len(mean, 6, "destandardise mean")?;
    check_len(std, 6, "destandardise std")?;
    let (grid, row_threads) = grid_for(gpu, n, WG)?;
    gpu.dispatch(
        &KernelSpec::new("target_scale", TARGET_SHADER, "destandardise"),
        &TargetParams {
            n: word(n, "destandardise n")?,
            row_threads,
            _pad: [0; 2],
        },
        &[raw, mean, std, out],
        grid,
    )
}

/// Records the backward of [`destandardise`] to the raw outputs.
pub fn destandardise_backward(
    gpu: &Gpu,
    rows: usize,
    grad: &Buffer,
    std: &Buffer,
    draw: &Buffer,
) -> Result<Dispatch> {
    let n = rows * 12;
    check_len(grad, n, "destandardise grad")?;
    check_len(draw, n, "destandardise draw")?;
    check_len(std, 6, "destandardise std")?;
    let (grid, row_threads) = grid_for(gpu, n, WG)?;
    gpu.dispatch(
        &KernelSpec::new("target_scale", TARGET_SHADER, "destandardise_backward"),
        &TargetParams {
            n: word(n, "destandardise n")?,
            row_threads,
            _pad: [0; 2],
        },
        &[grad, std, draw],
        grid,
    )
}

/// Folds inference batch norm into the conv before it (weights `[Co, ...]`,
/// no bias): `w' = w g / sqrt(v + eps)`, `b' = beta - mean g / sqrt(v + eps)`.
pub fn fold_into_conv(
    weight: &[f64],
    gamma: &[f64],
    beta: &[f64],
    running_mean: &[f64],
    running_var: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let co = gamma.len();
    let per = weight.len() / co;
    let scale: Vec<f64> = (0..co)
        .map(|c| gamma[c] / (running_var[c] + EPS as f64).sqrt())
        .collect();
    let w = weight
        .iter()
        .enumerate()
        .map(|(i, &v)| v * scale[i / per])
        .collect();
    let b = (0..co)
        .map(|c| beta[c] - running_mean[c] * scale[c])
        .collect();
    (w, b)
}
