//! Transposed convolution (PyTorch `ConvTranspose2d`: NCHW, weights
//! `[in, out, k, k]`, optional bias `[out]`, square kernel) with an optional
//! LeakyReLU, on the conv2d kernels: a transposed convolution is the input
//! gradient of the convolution that maps its output back to its input, so
//! - its forward is conv2d's backward-data of that convolution,
//! - its input gradient is that convolution's forward,
//! - its weight gradient is that convolution's weight gradient with the
//!   roles of input and output gradient swapped,
//!
//! and PyTorch's `[in, out, k, k]` is exactly that convolution's
//! `[Co, Ci, k, k]`. Only the bias + LeakyReLU epilogue is a kernel of its
//! own (`shaders/conv_transpose_epilogue.wgsl`).

use super::conv2d::{self, Conv2dShape};
use super::launch::{check_len, grid_for, word};
use crate::gpu::{Dispatch, Gpu, KernelSpec};
use anyhow::{ensure, Result};
use wgpu::Buffer;

const EPILOGUE: &str = crate::shaders::CONV_TRANSPOSE_EPILOGUE.source;
const WG: u32 = 256;

crate::kernel_params! {
    /// `shaders/conv_transpose_epilogue.wgsl`
    struct EpilogueParams {
        n: u32,
        row_threads: u32,
        plane: u32,
        channels: u32,
        has_bias: u32,
        leaky: u32,
        slope: f32,
        _pad: u32,
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConvTranspose2dShape {
    pub batch: usize,
    pub in_channels: usize,
    pub in_h: usize,
    pub in_w: usize,
    pub out_channels: usize,
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

impl ConvTranspose2dShape {
    /// PyTorch's `(in - 1) * stride - 2 * padding + kernel` (no output padding);
    /// 0 when that is not positive.
    pub fn out_h(&self) -> usize {
        out_extent(self.in_h, self.kernel, self.stride, self.padding)
    }

    pub fn out_w(&self) -> usize {
        out_extent(self.in_w, self.kernel, self.stride, self.padding)
    }

    pub fn input_len(&self) -> usize {
        self.batch * self.in_channels * self.in_h * self.in_w
    }

    pub fn output_len(&self) -> usize {
        self.batch * self.out_channels * self.out_h() * self.out_w()
    }

    pub fn weight_len(&self) -> usize {
        self.in_channels * self.out_channels * self.kernel * self.kernel
    }

    /// The convolution whose input gradient this is: it reads this op's
    /// output and writes a tensor of this op's input shape.
    pub fn as_conv(&self) -> Conv2dShape {
        Conv2dShape {
            batch: self.batch,
            in_channels: self.out_channels,
            in_h: self.out_h(),
            in_w: self.out_w(),
            out_channels: self.in_channels,
            kernel_h: self.kernel,
            kernel_w: self.kernel,
            stride: self.stride,
            padding: self.padding,
        }
    }

    pub fn validate(&self) -> Result<()> {
        ensure!(
            self.stride >= 1 && self.kernel >= 1,
            "conv_transpose2d {self:?}: kernel and stride must be at least 1"
        );
        ensure!(self.out_h() >= 1 && self.out_w() >= 1, "conv_transpose2d {self:?}: the output would be empty (padding too large for the kernel)");
        let c = self.as_conv();
        c.validate()?;
        // Holds for every positive output size; checked because the reuse depends on it.
        ensure!(
            c.out_h() == self.in_h && c.out_w() == self.in_w,
            "conv_transpose2d {self:?}: no convolution maps the output back to the input size"
        );
        Ok(())
    }
}

fn out_extent(input: usize, kernel: usize, stride: usize, padding: usize) -> usize {
    if input == 0 {
        return 0;
    }
    ((input - 1) * stride + kernel).saturating_sub(2 * padding)
}

/// `y = act(conv_transpose(x, w) + b)`; act = LeakyReLU(`slope`) when `leaky`.
#[allow(clippy::too_many_arguments)]
pub fn forward(
    gpu: &Gpu,
    s: &ConvTranspose2dShape,
    x: &Buffer,
    w: &Buffer,
    b: Option<&Buffer>,
    y: &Buffer,
    leaky: bool,
    slope: f32,
) -> Result<Vec<Dispatch>> {
    s.validate()?;
    let mut out = conv2d::backward_data(gpu, &s.as_conv(), x, w, y, &conv2d::Launch::TUNED)?;
    if b.is_some() || leaky {
        let n = s.output_len();
        check_len(y, n, "conv_transpose2d output")?;
        let stand_in;
        let bias = match b {
            Some(b) => {
                check_len(b, s.out_channels, "conv_transpose2d bias")?;
                b
            }
            None => {
                stand_in = gpu.storage_buffer("uvo.conv_transpose.no_bias", 4);
                &stand_in
            }
        };
        let (grid, row_threads) = grid_for(gpu, n, WG)?;
        let params = EpilogueParams {
            n: word(n, "conv_transpose2d output size")?,
            row_threads,
            plane: word(s.out_h() * s.out_w(), "plane")?,
            channels: s.out_channels as u32,
            has_bias: b.is_some() as u32,
            leaky: leaky as u32,
            slope,
            _pad: 0,
        };
        let spec = KernelSpec::new("conv_transpose_epilogue", EPILOGUE, "bias_leaky")
            .with("WG", WG as f64);
        out.push(gpu.dispatch(&spec, &params, &[y, bias], grid)?);
    }
    Ok(out)
}

/// dx from dz (the gradient of the output before the activation). Overwrites dx.
pub fn backward_input(
    gpu: &Gpu,
    s: &ConvTranspose2dShape,
    dz: &Buffer,
    w: &Buffer,
    dx: &Buffer,
) -> Result<Vec<Dispatch>> {
    s.validate()?;
    // conv2d's forward always adds a bias: a constant zero one, made once here.
    let zero_bias = gpu.storage_buffer("uvo.conv_transpose.zero_bias", (s.in_channels * 4) as u64);
    conv2d::forward(
        gpu,
        &s.as_conv(),
        dz,
        w,
        &zero_bias,
        dx,
        false,
        &conv2d::Launch::TUNED,
    )
}

/// dw (and db when given) from x and dz. Overwrites both.
pub fn backward_weight(
    gpu: &Gpu,
    s: &ConvTranspose2dShape,
    x: &Buffer,
    dz: &Buffer,
    dw: &Buffer,
    db: Option<&Buffer>,
) -> Result<Vec<Dispatch>> {
    s.validate()?;
    // The swapped convolution's own bias gradient (a sum of x) is not wanted.
    let unused = gpu.storage_buffer("uvo.conv_transpose.unused_db", (s.in_channels * 4) as u64);
    let mut out = conv2d::backward_weight(
        gpu,
        &s.as_conv(),
        dz,
        x,
        dw,
        &unused,
        &conv2d::Launch::TUNED,
    )?;
    if let Some(db) = db {
        out.push(conv2d::bias_gradient(
            gpu,
            s.batch,
            s.out_channels,
            s.out_h() * s.out_w(),
            dz,
            db,
        )?);
    }
    Ok(out)
}
