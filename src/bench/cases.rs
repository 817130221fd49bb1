//! The kernel shapes benchmarked: the FlowNetS encoder layers (spec
//! "Network": kernel, stride, padding = kernel / 2) at the `tiny` preset's
//! widths and 64x208 input, and paper-size layers as in issue 9's table.

use crate::gpu::{Dispatch, Gpu};
use crate::ops::conv2d::{self, Conv2dShape, Kernel};
use anyhow::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// (name, kernel, stride) of the nine encoder layers.
pub const FLOWNETS_LAYERS: [(&str, usize, usize); 9] = [
    ("conv1", 7, 2),
    ("conv2", 5, 2),
    ("conv3", 5, 2),
    ("conv3_1", 3, 1),
    ("conv4", 3, 2),
    ("conv4_1", 3, 1),
    ("conv5", 3, 2),
    ("conv5_1", 3, 1),
    ("conv6", 3, 2),
];

/// Output widths of the `tiny` preset (configs/tiny.toml).
pub const TINY_WIDTHS: [usize; 9] = [16, 32, 64, 64, 128, 128, 128, 128, 256];

/// One conv layer to benchmark, with a label naming where it comes from.
#[derive(Clone, Debug)]
pub struct ConvCase {
    pub label: String,
    pub shape: Conv2dShape,
}

/// The encoder of `tiny` at 64x208, two stacked RGB frames in (6 channels).
pub fn tiny_encoder(batch: usize) -> Vec<ConvCase> {
    let (mut c, mut h, mut w) = (6, 64, 208);
    let mut out = Vec::new();
    for (&(name, k, stride), &co) in FLOWNETS_LAYERS.iter().zip(&TINY_WIDTHS) {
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
        out.push(ConvCase { label: format!("tiny {name}"), shape });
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
        vec![tiny[0].clone(), tiny[3].clone(), tiny[5].clone(), paper_conv4_1(1)]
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
            Kernel::Forward => conv2d::forward(gpu, s, &self.x, &self.w, &self.b, &self.y, true),
            Kernel::BackwardData => conv2d::backward_data(gpu, s, &self.dz, &self.w, &self.dx),
            Kernel::BackwardWeight => conv2d::backward_weight(gpu, s, &self.x, &self.dz, &self.dw, &self.db),
        }
    }
}

pub fn kernel_name(k: Kernel) -> &'static str {
    match k {
        Kernel::Forward => "conv2d_fwd",
        Kernel::BackwardData => "conv2d_bwd_data",
        Kernel::BackwardWeight => "conv2d_bwd_weight",
    }
}
