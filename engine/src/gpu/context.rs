//! The GPU context: one device and queue, the shader/pipeline cache, the
//! uploads and staging readback.

use super::adapter;
use super::pipeline_cache::PipelineCache;
use anyhow::{Context as _, Result};
use std::sync::{Arc, OnceLock};

pub struct Gpu {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub features: wgpu::Features,
    pub pipelines: PipelineCache,
}

impl Gpu {
    /// Opens the adapter chosen by [`adapter::choose`] with its own limits.
    pub fn new() -> Result<Arc<Gpu>> {
        Self::with_adapter(std::env::var("UVO_ADAPTER").ok().as_deref())
    }

    /// Opens the adapter whose name contains `wanted` (any case), or the
    /// default choice when `None`: what `UVO_ADAPTER` does, for callers
    /// that name the adapter themselves (the Python package's `adapter=`).
    pub fn with_adapter(wanted: Option<&str>) -> Result<Arc<Gpu>> {
        super::runtime_dir::ensure_runtime_dir();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        let adapter = adapter::choose(adapters, wanted)?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        // Only features that compute code can use; everything else stays off.
        let features = adapter.features()
            & (wgpu::Features::TIMESTAMP_QUERY
                | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS
                | wgpu::Features::SUBGROUP
                | wgpu::Features::SHADER_F16);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("uvo"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .with_context(|| {
            // Under `ulimit -v` the driver runs out of address space, not the
            // machine of memory: say which limit to raise.
            let limit = crate::host_memory::address_space_limit()
                .map(|l| {
                    format!(
                        " under the address-space limit (ulimit -v) of {}; raise it (ulimit -v unlimited) and run again",
                        crate::host_memory::format_bytes(l as f64)
                    )
                })
                .unwrap_or_default();
            format!("cannot open device on adapter {:?}{limit}", info.name)
        })?;
        Ok(Arc::new(Gpu {
            adapter,
            device,
            queue,
            info,
            limits,
            features,
            pipelines: PipelineCache::default(),
        }))
    }

    /// One device per process, shared (tests share one device per binary).
    pub fn shared() -> Result<Arc<Gpu>> {
        static SHARED: OnceLock<std::result::Result<Arc<Gpu>, String>> = OnceLock::new();
        SHARED
            .get_or_init(|| Gpu::new().map_err(|e| format!("{e:#}")))
            .clone()
            .map_err(|e| anyhow::anyhow!(e))
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .context("device poll failed")?;
        Ok(())
    }

    /// The most bytes one storage buffer may hold here (the buffer and the
    /// storage-binding limits): every buffer is bound whole.
    pub fn max_buffer_bytes(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Refuses a buffer of `bytes` over [`Self::max_buffer_bytes`], naming
    /// `what`, before it is made (wgpu would stop the process instead).
    pub fn check_buffer_bytes(&self, bytes: u64, what: &str) -> anyhow::Result<()> {
        let limit = self.max_buffer_bytes();
        if bytes > limit {
            anyhow::bail!("{what} needs {bytes} bytes in one buffer, over this adapter's limit of {limit} bytes");
        }
        Ok(())
    }

    pub fn storage_buffer(&self, label: &str, size_bytes: u64) -> wgpu::Buffer {
        super::allocated::note(size_bytes.max(4));
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size_bytes.max(4),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// A `width` x `height` rgba32float texture that kernels write as a
    /// storage texture and read with `textureLoad` (counted as a buffer is).
    pub fn texture_rgba32f(&self, label: &str, width: u32, height: u32) -> wgpu::Texture {
        super::allocated::note(width as u64 * height as u64 * 16);
        self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::STORAGE_BINDING,
            view_formats: &[],
        })
    }

    pub fn upload_f32(&self, label: &str, data: &[f32]) -> wgpu::Buffer {
        let buf = self.storage_buffer(label, (data.len() * 4) as u64);
        if !data.is_empty() {
            self.queue.write_buffer(&buf, 0, bytemuck::cast_slice(data));
        }
        buf
    }

    /// Reads `len` f32 values from the start of `buffer` through a staging buffer.
    pub fn read_f32(&self, buffer: &wgpu::Buffer, len: usize) -> Result<Vec<f32>> {
        let bytes = self.read_bytes(buffer, 0, (len * 4) as u64)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }

    pub fn read_u32(&self, buffer: &wgpu::Buffer, len: usize) -> Result<Vec<u32>> {
        let bytes = self.read_bytes(buffer, 0, (len * 4) as u64)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }

    pub fn read_bytes(&self, buffer: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>> {
        if size == 0 {
            return Ok(Vec::new());
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uvo.staging"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("uvo.readback"),
            });
        enc.copy_buffer_to_buffer(buffer, offset, &staging, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .context("readback callback dropped")?
            .context("buffer mapping failed")?;
        let out = slice
            .get_mapped_range()
            .context("mapped range unavailable")?
            .to_vec();
        staging.unmap();
        Ok(out)
    }
}
