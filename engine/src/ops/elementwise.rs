//! Elementwise ops and their backwards (`shaders/elementwise.wgsl`).

use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::Result;

const SHADER: &str = crate::shaders::ELEMENTWISE.source;
const WG: u32 = 256;

crate::kernel_params! {
    /// `shaders/elementwise.wgsl`
    struct ElementwiseParams { n: u32, row_threads: u32, alpha: f32, _pad: u32 }
}

impl ElementwiseParams {
    fn new(n: usize, row_threads: u32, alpha: f32) -> Result<Self> {
        Ok(Self {
            n: word(n, "elementwise n")?,
            row_threads,
            alpha,
            _pad: 0,
        })
    }
}

/// The slope of LeakyReLU on negative inputs used throughout UVO.
pub const LEAKY_SLOPE: f32 = 0.1;

/// `out = f(x)`.
#[derive(Clone, Copy, Debug)]
pub enum Unary {
    /// `out = alpha * x`
    Scale(f32),
    /// `out += alpha * x`
    Accumulate(f32),
    /// `out = x > 0 ? x : slope * x`
    LeakyRelu(f32),
    /// `out = alpha * x[0]` (x holds one value)
    BroadcastScalar(f32),
    Tanh,
    Sigmoid,
}

/// `out = f(x, y)`; the backwards take the forward input or output as `x`
/// and the output gradient as `y`.
#[derive(Clone, Copy, Debug)]
pub enum Binary {
    /// `out = x + alpha * y`
    Add(f32),
    /// x = forward input or output (same sign): `out = y * (x < 0 ? slope : 1)`
    LeakyReluBwd(f32),
    /// x = forward output t: `out = y * (1 - t^2)`
    TanhBwd,
    /// x = forward output s: `out = y * s * (1 - s)`
    SigmoidBwd,
    /// `out = alpha * y[0] * x` (y holds one value)
    ScaleByScalar(f32),
}

fn launch(
    gpu: &Gpu,
    entry: &'static str,
    alpha: f32,
    n: usize,
    buffers: &[&wgpu::Buffer],
) -> Result<Dispatch> {
    for (i, b) in buffers.iter().enumerate() {
        check_len(b, n, &format!("elementwise {entry} operand {i}"))?;
    }
    let (grid, row_threads) = grid_for(gpu, n, WG)?;
    let spec = KernelSpec::new("elementwise", SHADER, entry).with("WG", WG as f64);
    gpu.dispatch(
        &spec,
        &ElementwiseParams::new(n, row_threads, alpha)?,
        buffers,
        grid,
    )
}

/// Records `out = op(x)` over `n` elements (`x` and `out` distinct).
pub fn unary(
    gpu: &Gpu,
    op: Unary,
    n: usize,
    x: &wgpu::Buffer,
    out: &wgpu::Buffer,
) -> Result<Dispatch> {
    let (entry, alpha) = match op {
        Unary::Scale(a) => ("scale", a),
        Unary::Accumulate(a) => ("accumulate", a),
        Unary::LeakyRelu(s) => ("leaky_relu", s),
        Unary::BroadcastScalar(a) => ("broadcast_scalar", a),
        Unary::Tanh => ("tanh_fwd", 0.0),
        Unary::Sigmoid => ("sigmoid_fwd", 0.0),
    };
    if let Unary::BroadcastScalar(_) = op {
        check_len(x, 1, "broadcast_scalar input")?;
        check_len(out, n, "broadcast_scalar output")?;
        let (grid, row_threads) = grid_for(gpu, n, WG)?;
        let spec = KernelSpec::new("elementwise", SHADER, entry).with("WG", WG as f64);
        return gpu.dispatch(
            &spec,
            &ElementwiseParams::new(n, row_threads, alpha)?,
            &[x, out],
            grid,
        );
    }
    launch(gpu, entry, alpha, n, &[x, out])
}

/// Records `out = op(x, y)` over `n` elements (all three distinct).
pub fn binary(
    gpu: &Gpu,
    op: Binary,
    n: usize,
    x: &wgpu::Buffer,
    y: &wgpu::Buffer,
    out: &wgpu::Buffer,
) -> Result<Dispatch> {
    let (entry, alpha) = match op {
        Binary::Add(a) => ("add", a),
        Binary::LeakyReluBwd(s) => ("leaky_relu_bwd", s),
        Binary::TanhBwd => ("tanh_bwd", 0.0),
        Binary::SigmoidBwd => ("sigmoid_bwd", 0.0),
        Binary::ScaleByScalar(a) => {
            check_len(y, 1, "scale_by_scalar scalar")?;
            check_len(x, n, "scale_by_scalar x")?;
            check_len(out, n, "scale_by_scalar out")?;
            let (grid, row_threads) = grid_for(gpu, n, WG)?;
            let spec =
                KernelSpec::new("elementwise", SHADER, "scale_by_scalar").with("WG", WG as f64);
            return gpu.dispatch(
                &spec,
                &ElementwiseParams::new(n, row_threads, a)?,
                &[x, y, out],
                grid,
            );
        }
    };
    launch(gpu, entry, alpha, n, &[x, y, out])
}

/// Records `out[..n] = value`.
pub fn fill(gpu: &Gpu, n: usize, value: f32, out: &wgpu::Buffer) -> Result<Dispatch> {
    launch(gpu, "fill", value, n, &[out])
}
