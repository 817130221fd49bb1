//! The SGD optimizer step, `param -= lr * grad` (`shaders/sgd.wgsl`). The
//! learning rate is read from a one-element buffer.

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::Result;

const SHADER: &str = include_str!("../../shaders/sgd.wgsl");
const WG: u32 = 256;

pub fn sgd(
    gpu: &Gpu,
    n: usize,
    param: &wgpu::Buffer,
    grad: &wgpu::Buffer,
    lr: &wgpu::Buffer,
) -> Result<Dispatch> {
    check_len(param, n, "sgd param")?;
    check_len(grad, n, "sgd grad")?;
    check_len(lr, 1, "sgd learning rate")?;
    let (grid, row_threads) = grid_for(gpu, n, WG)?;
    let spec = KernelSpec::new("sgd", SHADER, "sgd").with("WG", WG as f64);
    gpu.dispatch(
        &spec,
        &[word(n, "sgd n")?, row_threads, 0, 0],
        &[param, grad, lr],
        grid,
    )
}
