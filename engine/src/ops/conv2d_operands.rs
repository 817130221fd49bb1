//! Where the conv2d kernels keep their packed operands: storage buffers, or
//! 2-D `rgba32float` textures read with `textureLoad` (and written by the
//! packing kernels with `textureStore`).
//!
//! Why two: on lavapipe (Mesa 22.3, LLVM 15) a storage-buffer load whose
//! address differs from lane to lane is compiled as a loop over the SIMD
//! lanes (per lane a mask test, a bounds test and a round trip through the
//! stack), while a texel fetch is an unrolled gather. In one run on the
//! 2-core test machine a conv-like inner loop (8 per-lane vec4 loads and 4
//! shared ones per 128 multiply-adds) ran 5.7x faster with its operands in
//! textures. GPUs have no such gap, so buffers stay their path.
//!
//! The kernels read every packed operand through a one-line accessor
//! (`load_xp`) and the packing kernels write through `store_dst`, declared
//! by each kernel variant's own file over buffers or textures
//! (`ops::conv2d_kernels`), so that both stay one kernel body.

use crate::gpu::kernel::Binding;
use crate::gpu::{Gpu, KernelSpec};
use crate::shaders::Source;
use anyhow::{ensure, Result};

/// Texels per texture row: a power of two, so that the kernels split a
/// linear quad index with a mask and a shift.
pub const ROW_TEXELS: usize = 1 << ROW_SHIFT;
pub const ROW_SHIFT: u32 = 12;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Store {
    Buffers,
    Textures,
}

impl Store {
    /// A spec of `entry` of a kernel whose packed operands are in this
    /// store, with the texel layout constant where they are textures.
    pub fn kernel(self, source: &Source, entry: &'static str) -> KernelSpec {
        let spec = source.kernel(entry);
        match self {
            Store::Textures => spec.with("ROW_SHIFT", ROW_SHIFT as f64),
            Store::Buffers => spec,
        }
    }

    /// `UVO_CONV_OPERANDS=buffers|textures` where set, else textures on CPU
    /// adapters (where they are faster, see the module doc) and buffers on
    /// GPUs.
    pub fn default_for(gpu: &Gpu) -> Store {
        match std::env::var("UVO_CONV_OPERANDS").as_deref() {
            Ok("buffers") => Store::Buffers,
            Ok("textures") => Store::Textures,
            _ if gpu.info.device_type == wgpu::DeviceType::Cpu => Store::Textures,
            _ => Store::Buffers,
        }
    }

    /// This store if every operand (in vec4 quads) fits a texture of the
    /// adapter, else buffers.
    pub fn fitting(self, gpu: &Gpu, quads: &[usize]) -> Store {
        let max = gpu.limits.max_texture_dimension_2d as usize;
        let fits = |q: usize| max >= ROW_TEXELS && q.div_ceil(ROW_TEXELS) <= max;
        match self {
            Store::Textures if quads.iter().all(|&q| fits(q)) => Store::Textures,
            _ => Store::Buffers,
        }
    }
}

/// One packed operand, `quads` vec4s long (a clone is another handle to
/// the same memory).
#[derive(Clone)]
pub enum Packed {
    Buffer(wgpu::Buffer),
    Texture(wgpu::TextureView),
}

impl Packed {
    pub fn allocate(gpu: &Gpu, store: Store, label: &str, quads: usize) -> Result<Packed> {
        let bytes = (quads.max(1) * 16) as u64;
        match store {
            Store::Buffers => {
                gpu.check_buffer_bytes(bytes, label)?;
                Ok(Packed::Buffer(gpu.storage_buffer(label, bytes)))
            }
            Store::Textures => {
                let rows = quads.max(1).div_ceil(ROW_TEXELS);
                ensure!(
                    rows <= gpu.limits.max_texture_dimension_2d as usize,
                    "{label}: {quads} quads need {rows} texture rows, more than the adapter's {}",
                    gpu.limits.max_texture_dimension_2d
                );
                Ok(Packed::Texture(
                    gpu.texture_rgba32f(label, ROW_TEXELS as u32, rows as u32)
                        .create_view(&Default::default()),
                ))
            }
        }
    }

    pub fn binding(&self) -> Binding<'_> {
        match self {
            Packed::Buffer(b) => Binding::Buffer(b),
            Packed::Texture(v) => Binding::Texture(v),
        }
    }
}
