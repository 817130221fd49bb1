//! The one way work reaches the GPU: a [`KernelSpec`] names a WGSL entry
//! point, [`Gpu::dispatch`] binds buffers to it once and yields a recorded
//! [`Dispatch`]; lists of dispatches are encoded into one compute pass and
//! submitted at once ([`Gpu::submit`]). Compiled plans are such lists.
//!
//! Binding convention for every kernel in `shaders/`: `@group(0)
//! @binding(0)` is a uniform block of parameters, mirrored on the host by one
//! `#[repr(C)]` [`KernelParams`] struct per kernel (its size is checked
//! against the shader's declaration when a dispatch is recorded), and
//! `@binding(1..)` are the storage buffers (or, through
//! [`Gpu::dispatch_bindings`], textures) in the order passed. At most 8 of
//! them (the portable storage-buffer limit).

use super::Gpu;
use anyhow::{bail, Result};

/// A WGSL entry point with its `override` constants.
#[derive(Clone, Debug)]
pub struct KernelSpec {
    /// A name unique per WGSL source, e.g. `"conv2d"`.
    pub shader: &'static str,
    pub source: &'static str,
    pub entry: &'static str,
    pub constants: Vec<(&'static str, f64)>,
}

impl KernelSpec {
    pub fn new(shader: &'static str, source: &'static str, entry: &'static str) -> Self {
        Self {
            shader,
            source,
            entry,
            constants: Vec::new(),
        }
    }

    pub fn with(mut self, name: &'static str, value: f64) -> Self {
        self.constants.push((name, value));
        self
    }
}

/// One recorded dispatch: pipeline, bind group (created once) and grid.
#[derive(Clone)]
pub struct Dispatch {
    pub label: &'static str,
    pub pipeline: wgpu::ComputePipeline,
    pub bind_group: wgpu::BindGroup,
    pub workgroups: [u32; 3],
    /// Floating-point operations of the dispatch where its op counts them
    /// (convolutions, GEMMs; 0 elsewhere), for the profile's GFLOP/s.
    pub flops: f64,
    /// Set by an op on a forward dispatch that reads only these of the op's
    /// inputs (bit i: input i) and writes only buffers the op allocated
    /// itself (packed weights): where all of them are parameters of a plan
    /// without an optimizer, the plan runs it once after they are written
    /// instead of every step (see `Plan::write`).
    pub reads_only_inputs: Option<u32>,
}

impl Dispatch {
    pub fn with_flops(mut self, flops: f64) -> Self {
        self.flops = flops;
        self
    }

    /// Marks the dispatch as reading only the op's inputs in `inputs` and
    /// writing only the op's own buffers ([`Dispatch::reads_only_inputs`]).
    pub fn reading_only_inputs(mut self, inputs: &[usize]) -> Self {
        self.reads_only_inputs = Some(inputs.iter().fold(0, |m, &i| m | (1 << i)));
        self
    }
}

/// A kernel's uniform block: a `#[repr(C)]` plain-old-data struct that
/// mirrors, field for field, the WGSL struct its shader reads at
/// `@group(0) @binding(0)` (u32, i32 and f32 fields and arrays of them;
/// padding fields, named `_...`, where the shader's layout has gaps).
/// [`Gpu::dispatch`] refuses one whose size differs from the shader's, or
/// whose fields differ from the shader's in name, type or byte offset.
/// Declare one with [`crate::kernel_params!`].
pub trait KernelParams: bytemuck::Pod + super::ParamFields {}

/// Maximum number of storage buffers per kernel (WebGPU's default limit,
/// which every adapter meets).
pub const MAX_STORAGE_BINDINGS: usize = 8;
/// Maximum number of texture views per kernel: WebGPU's default limit of
/// storage textures (the smaller of the two kinds a view may be bound as).
pub const MAX_TEXTURE_BINDINGS: usize = 4;

/// A resource bound at `@binding(1..)`: a storage buffer, or a texture view
/// (sampled `texture_2d` or a write-only storage texture).
#[derive(Clone, Copy)]
pub enum Binding<'a> {
    Buffer(&'a wgpu::Buffer),
    Texture(&'a wgpu::TextureView),
}

impl Gpu {
    /// Records a dispatch of `spec` over `workgroups`, with `params` as the
    /// uniform block (binding 0) and `buffers` as storage bindings 1...
    pub fn dispatch(
        &self,
        spec: &KernelSpec,
        params: &impl KernelParams,
        buffers: &[&wgpu::Buffer],
        workgroups: [u32; 3],
    ) -> Result<Dispatch> {
        let bindings: Vec<Binding> = buffers.iter().map(|b| Binding::Buffer(b)).collect();
        self.dispatch_bindings(spec, params, &bindings, workgroups)
    }

    /// [`Gpu::dispatch`] with any mix of buffers and textures at bindings 1...
    pub fn dispatch_bindings(
        &self,
        spec: &KernelSpec,
        params: &impl KernelParams,
        bindings: &[Binding],
        workgroups: [u32; 3],
    ) -> Result<Dispatch> {
        let bytes = bytemuck::bytes_of(params);
        let block = self
            .pipelines
            .uniform_block(spec.shader, spec.source, spec.entry)
            .map_err(|e| anyhow::anyhow!("kernel {}::{}: {e}", spec.shader, spec.entry))?;
        if bytes.len() as u64 != block.bytes {
            bail!(
                "kernel {}::{}: the host's parameters are {} bytes, the shader's uniform block {}",
                spec.shader,
                spec.entry,
                bytes.len(),
                block.bytes
            );
        }
        let differ = mirror_mismatches(params, &block.words);
        if !differ.is_empty() {
            bail!(
                "kernel {}::{}: the host's parameters ({}) do not mirror the shader's uniform block: {}",
                spec.shader,
                spec.entry,
                std::any::type_name_of_val(params),
                differ.join("; ")
            );
        }
        let textures = bindings
            .iter()
            .filter(|b| matches!(b, Binding::Texture(_)))
            .count();
        let buffers = bindings.len() - textures;
        if buffers > MAX_STORAGE_BINDINGS || textures > MAX_TEXTURE_BINDINGS {
            bail!(
                "kernel {}::{} binds {buffers} storage buffers and {textures} textures (max {MAX_STORAGE_BINDINGS} and {MAX_TEXTURE_BINDINGS})",
                spec.shader,
                spec.entry,
            );
        }
        let max = self.limits.max_compute_workgroups_per_dimension;
        if workgroups.iter().any(|&w| w > max) {
            bail!(
                "kernel {}::{} grid {:?} exceeds the adapter's {max} workgroups per dimension",
                spec.shader,
                spec.entry,
                workgroups
            );
        }
        let pipeline = self.pipelines.get(
            &self.device,
            spec.shader,
            spec.source,
            spec.entry,
            &spec.constants,
        );
        // Uniform buffers are allocated in 16-byte blocks; pad.
        let mut block = bytes.to_vec();
        block.resize(bytes.len().max(1).next_multiple_of(16), 0);
        super::allocated::note(block.len() as u64);
        let uniform = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uvo.params"),
            size: block.len() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&uniform, 0, &block);
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        }];
        for (i, b) in bindings.iter().enumerate() {
            let resource = match b {
                Binding::Buffer(buffer) => buffer.as_entire_binding(),
                Binding::Texture(view) => wgpu::BindingResource::TextureView(view),
            };
            entries.push(wgpu::BindGroupEntry {
                binding: (i + 1) as u32,
                resource,
            });
        }
        let layout = pipeline.get_bind_group_layout(0);
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(spec.entry),
            layout: &layout,
            entries: &entries,
        });
        Ok(Dispatch {
            label: spec.entry,
            pipeline,
            bind_group,
            workgroups,
            flops: 0.0,
            reads_only_inputs: None,
        })
    }

    /// Encodes `dispatches` in order into one compute pass and submits once.
    /// Storage writes of one dispatch are visible to the next (WebGPU orders
    /// dispatches within a pass).
    pub fn submit(&self, dispatches: &[Dispatch]) -> wgpu::SubmissionIndex {
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("uvo.submit"),
            });
        encode(&mut enc, dispatches);
        self.queue.submit([enc.finish()])
    }

    /// Submits and waits.
    pub fn run(&self, dispatches: &[Dispatch]) -> Result<()> {
        self.submit(dispatches);
        self.wait()
    }
}

fn mirror_mismatches<P: KernelParams>(_params: &P, shader: &[super::ParamWord]) -> Vec<String> {
    super::param_layout::mismatches(&super::param_layout::host_words::<P>(), shader, 4)
}

/// Encodes dispatches into an existing encoder (one compute pass).
pub fn encode(enc: &mut wgpu::CommandEncoder, dispatches: &[Dispatch]) {
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some("uvo.pass"),
        timestamp_writes: None,
    });
    for d in dispatches {
        if d.workgroups.contains(&0) {
            continue;
        }
        pass.set_pipeline(&d.pipeline);
        pass.set_bind_group(0, &d.bind_group, &[]);
        pass.dispatch_workgroups(d.workgroups[0], d.workgroups[1], d.workgroups[2]);
    }
}

/// Splits a 1-D count of workgroups into a grid within the per-dimension
/// limit; kernels rebuild the linear index as `x + y * nx` (nx = grid x).
pub fn grid_1d(workgroups: u32, max_per_dim: u32) -> [u32; 3] {
    if workgroups <= max_per_dim {
        [workgroups, 1, 1]
    } else {
        let y = workgroups.div_ceil(max_per_dim);
        [workgroups.div_ceil(y), y, 1]
    }
}

/// Declares a kernel's parameter struct: `#[repr(C)]`, plain old data,
/// [`KernelParams`]. Fields with the names, in the order and with the
/// padding of the shader's WGSL struct; a field may be another struct
/// declared with this macro, whose fields the shader then declares inline.
#[macro_export]
macro_rules! kernel_params {
    ($(#[$m:meta])* $vis:vis struct $name:ident { $($(#[$fm:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
        $vis struct $name { $($(#[$fm])* pub $field: $ty),* }
        impl $crate::gpu::ParamFields for $name {
            fn words(_field: &'static str, offset: u32, out: &mut Vec<$crate::gpu::ParamWord>) {
                $(<$ty as $crate::gpu::ParamFields>::words(
                    stringify!($field),
                    offset + ::core::mem::offset_of!($name, $field) as u32,
                    out,
                );)*
            }
        }
        impl $crate::gpu::KernelParams for $name {}
    };
}
