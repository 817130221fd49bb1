//! A shaped f32 view of a GPU storage buffer. Row-major, contiguous: every
//! kernel in `shaders/` takes its sizes from its uniform block, so a buffer
//! may be larger than the tensor it holds (planned buffers are shared).

use crate::gpu::Gpu;
use anyhow::{bail, Result};

/// Number of elements of a shape (1 for the empty shape, a scalar).
pub fn numel(shape: &[usize]) -> usize {
    shape.iter().product()
}

/// An owned tensor: a buffer and its shape.
#[derive(Clone)]
pub struct Tensor {
    pub buffer: wgpu::Buffer,
    pub shape: Vec<usize>,
}

/// A borrowed tensor: what kernels and ops receive.
#[derive(Clone, Copy)]
pub struct TensorRef<'a> {
    pub buffer: &'a wgpu::Buffer,
    pub shape: &'a [usize],
}

impl TensorRef<'_> {
    pub fn numel(&self) -> usize {
        numel(self.shape)
    }
}

impl Tensor {
    /// A tensor of zeros (wgpu zero-initialises new buffers).
    pub fn zeros(gpu: &Gpu, label: &str, shape: &[usize]) -> Tensor {
        let buffer = gpu.storage_buffer(label, (numel(shape) * 4) as u64);
        Tensor {
            buffer,
            shape: shape.to_vec(),
        }
    }

    /// Uploads `data`, which must hold exactly `numel(shape)` values.
    pub fn upload(gpu: &Gpu, label: &str, shape: &[usize], data: &[f32]) -> Result<Tensor> {
        if data.len() != numel(shape) {
            bail!(
                "tensor {label}: shape {shape:?} needs {} values, got {}",
                numel(shape),
                data.len()
            );
        }
        Ok(Tensor {
            buffer: gpu.upload_f32(label, data),
            shape: shape.to_vec(),
        })
    }

    /// Overwrites the contents (no allocation).
    pub fn write(&self, gpu: &Gpu, data: &[f32]) -> Result<()> {
        if data.len() != self.numel() {
            bail!(
                "tensor of shape {:?} needs {} values, got {}",
                self.shape,
                self.numel(),
                data.len()
            );
        }
        gpu.queue
            .write_buffer(&self.buffer, 0, bytemuck::cast_slice(data));
        Ok(())
    }

    pub fn download(&self, gpu: &Gpu) -> Result<Vec<f32>> {
        gpu.read_f32(&self.buffer, self.numel())
    }

    pub fn numel(&self) -> usize {
        numel(&self.shape)
    }

    pub fn view(&self) -> TensorRef<'_> {
        TensorRef {
            buffer: &self.buffer,
            shape: &self.shape,
        }
    }
}
