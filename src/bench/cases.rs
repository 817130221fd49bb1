//! The kernel shapes benchmarked: the FlowNetS encoder layers (spec
//! "Network": kernel, stride, padding = kernel / 2) at the `tiny` preset's
//! widths and 64x208 input, and paper-size layers as in issue 9's table.

use crate::gpu::{Dispatch, Gpu};
use crate::model::config::{NetworkConfig, CONV_LAYERS, INPUT_CHANNELS};
use crate::ops::conv2d::{self, Conv2dShape, Kernel, Launch};
use crate::ops::gemm::{gemm, GemmShape};
use anyhow::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One conv layer to benchmark, with a label naming where it comes from.
#[derive(Clone, Debug)]
pub struct ConvCase {
    pub label: String,
    pub shape: Conv2dShape,
}

/// The encoder of `tiny` at 64x208, two stacked RGB frames in (6 channels).
pub fn tiny_encoder(batch: usize) -> Vec<ConvCase> {
    encoder(&NetworkConfig::tiny(), "tiny", batch)
}

/// The encoder layers of a network, labelled `"{preset} {layer}"`; `batch`
/// counts frame pairs (a training step's batch x pairs per sequence).
pub fn encoder(config: &NetworkConfig, preset: &str, batch: usize) -> Vec<ConvCase> {
    let (mut c, mut h, mut w) = (INPUT_CHANNELS, config.image_height, config.image_width);
    let mut out = Vec::new();
    for (&(name, k, stride), &co) in CONV_LAYERS.iter().zip(&config.conv_widths) {
        let shape = Conv2dShape {
            batch,
            in_channels: c,
            in_h: h,
            in_w: w,
            out_channels: co,
            kernel_h: k,
            kernel_w: k,
            stride,
            padding: k / 2,
        };
        out.push(ConvCase {
            label: format!("{preset} {name}"),
            shape,
        });
        (c, h, w) = (co, shape.out_h(), shape.out_w());
    }
    out
}

/// Paper-size conv4_1: 512 -> 512, 3x3, stride 1, at 8x26, batch 8.
pub fn paper_conv4_1(batch: usize) -> ConvCase {
    ConvCase {
        label: "paper conv4_1".into(),
        shape: Conv2dShape {
            batch,
            in_channels: 512,
            in_h: 8,
            in_w: 26,
            out_channels: 512,
            kernel_h: 3,
            kernel_w: 3,
            stride: 1,
            padding: 1,
        },
    }
}

/// The shapes of one benchmark run.
pub fn conv_cases(quick: bool) -> Vec<ConvCase> {
    if quick {
        let tiny = tiny_encoder(2);
        vec![
            tiny[0].clone(),
            tiny[3].clone(),
            tiny[5].clone(),
            paper_conv4_1(1),
        ]
    } else {
        let mut v = tiny_encoder(8);
        v.push(paper_conv4_1(8));
        v
    }
}

pub fn describe(s: &Conv2dShape) -> String {
    format!(
        "N={} Ci={} {}x{} -> Co={} {}x{}, k={}x{} s={} p={}",
        s.batch,
        s.in_channels,
        s.in_h,
        s.in_w,
        s.out_channels,
        s.out_h(),
        s.out_w(),
        s.kernel_h,
        s.kernel_w,
        s.stride,
        s.padding
    )
}

fn random_buffer(gpu: &Gpu, rng: &mut ChaCha8Rng, label: &str, n: usize) -> wgpu::Buffer {
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    gpu.upload_f32(label, &v)
}

/// GPU buffers of one conv layer, filled with random values.
pub struct ConvBuffers {
    pub x: wgpu::Buffer,
    pub w: wgpu::Buffer,
    pub b: wgpu::Buffer,
    pub y: wgpu::Buffer,
    pub dz: wgpu::Buffer,
    pub dx: wgpu::Buffer,
    pub dw: wgpu::Buffer,
    pub db: wgpu::Buffer,
}

impl ConvBuffers {
    pub fn new(gpu: &Gpu, s: &Conv2dShape, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        ConvBuffers {
            x: random_buffer(gpu, &mut rng, "bench.x", s.input_len()),
            w: random_buffer(gpu, &mut rng, "bench.w", s.weight_len()),
            b: random_buffer(gpu, &mut rng, "bench.b", s.out_channels),
            y: gpu.storage_buffer("bench.y", (s.output_len() * 4) as u64),
            dz: random_buffer(gpu, &mut rng, "bench.dz", s.output_len()),
            dx: gpu.storage_buffer("bench.dx", (s.input_len() * 4) as u64),
            dw: gpu.storage_buffer("bench.dw", (s.weight_len() * 4) as u64),
            db: gpu.storage_buffer("bench.db", (s.out_channels * 4) as u64),
        }
    }

    /// The recorded dispatches of `kernel` with the default tiles.
    pub fn record(&self, gpu: &Gpu, s: &Conv2dShape, kernel: Kernel) -> Result<Vec<Dispatch>> {
        match kernel {
            Kernel::Forward => conv2d::forward(
                gpu,
                s,
                &self.x,
                &self.w,
                &self.b,
                &self.y,
                true,
                &Launch::TUNED,
            ),
            Kernel::BackwardData => {
                conv2d::backward_data(gpu, s, &self.dz, &self.w, &self.dx, &Launch::TUNED)
            }
            Kernel::BackwardWeight => conv2d::backward_weight(
                gpu,
                s,
                &self.x,
                &self.dz,
                &self.dw,
                &self.db,
                &Launch::TUNED,
            ),
        }
    }
}

/// A square GEMM `C = A B` of side `n` (row-major), with random operands:
/// the linear-layer / LSTM kernel of `ops::gemm`.
pub struct GemmCase {
    pub shape: GemmShape,
    pub a: wgpu::Buffer,
    pub b: wgpu::Buffer,
    pub c: wgpu::Buffer,
}

impl GemmCase {
    pub fn square(gpu: &Gpu, n: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        GemmCase {
            shape: GemmShape::new(n, n, n),
            a: random_buffer(gpu, &mut rng, "bench.gemm.a", n * n),
            b: random_buffer(gpu, &mut rng, "bench.gemm.b", n * n),
            c: gpu.storage_buffer("bench.gemm.c", (n * n * 4) as u64),
        }
    }

    pub fn record(&self, gpu: &Gpu) -> Result<Vec<Dispatch>> {
        Ok(vec![gemm(
            gpu,
            &self.shape,
            &self.a,
            &self.b,
            None,
            &self.c,
        )?])
    }

    pub fn describe(&self) -> String {
        format!("M=N=K={} (C = A B, row-major)", self.shape.m)
    }
}

/// Side of the benchmarked square GEMM (issue 9: 1024^3).
pub fn gemm_side(quick: bool) -> usize {
    if quick {
        256
    } else {
        1024
    }
}

pub fn kernel_name(k: Kernel) -> &'static str {
    match k {
        Kernel::Forward => "conv2d_fwd",
        Kernel::BackwardData => "conv2d_bwd_data",
        Kernel::BackwardWeight => "conv2d_bwd_weight",
    }
}
