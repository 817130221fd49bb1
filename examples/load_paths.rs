//! What one load costs on this adapter by the path it takes: storage buffer
//! (f32, vec4, one address per workgroup), workgroup memory, uniform block,
//! texture, and a convolution's inner step with its operands in a storage
//! buffer or a texture (the kernels are `shaders/load_paths.wgsl`).
//!
//!     cargo run --release --example load_paths
//!
//! Prints the median wall time of 7 dispatches (after a warm-up) of 16384
//! invocations x 512 loads each, the time per load and, for the loads, the
//! ratio to a per-lane vec4 storage load. On lavapipe this is the measurement
//! behind `ops::conv2d_operands` (textures for the conv2d operands there).

use anyhow::Result;
use std::time::Instant;
use uvo::gpu::Gpu;

const SOURCE: &str = uvo::shaders::LOAD_PATHS.source;
const QUADS: usize = 65536;
const WORKGROUPS: u32 = 256;
const LOADS_PER_INVOCATION: u32 = 512;

fn main() -> Result<()> {
    let gpu = Gpu::new()?;
    let device = &gpu.device;
    println!("adapter: {} ({:?})", gpu.info.name, gpu.info.device_type);
    let data: Vec<f32> = (0..QUADS * 4).map(|i| (i % 17) as f32 * 1e-3).collect();
    let vec4s = gpu.upload_f32("vec4s", &data);
    let floats = gpu.upload_f32("floats", &data[..QUADS]);
    let constants = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("constants"),
        size: 4096 * 16,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    gpu.queue
        .write_buffer(&constants, 0, bytemuck::cast_slice(&data[..4096 * 4]));
    let extent = wgpu::Extent3d {
        width: 256,
        height: 256,
        depth_or_array_layers: 1,
    };
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("texels"),
        size: extent,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    gpu.queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: &texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        bytemuck::cast_slice(&data),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(256 * 16),
            rows_per_image: Some(256),
        },
        extent,
    );
    let texels = texture.create_view(&Default::default());
    let invocations = (64 * WORKGROUPS) as usize;
    let out = gpu.storage_buffer("out", (invocations * 16) as u64);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("load_paths"),
        source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
    });

    // (entry point, the bindings it reads besides `out` at 5)
    let cases: [(&str, &[u32]); 9] = [
        ("no_load", &[]),
        ("storage_vec4", &[1]),
        ("storage_f32", &[2]),
        ("storage_vec4_shared_address", &[1]),
        ("workgroup_vec4", &[1]),
        ("uniform_vec4", &[4]),
        ("texture_vec4", &[3]),
        ("conv_storage", &[1]),
        ("conv_texture", &[3]),
    ];
    let mut storage_vec4_ns = f64::NAN;
    let mut conv_storage_ms = f64::NAN;
    for (entry, reads) in cases.iter() {
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &[("K", LOADS_PER_INVOCATION as f64)],
                zero_initialize_workgroup_memory: false,
            },
            cache: None,
        });
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 5,
            resource: out.as_entire_binding(),
        }];
        for &b in reads.iter() {
            let resource = match b {
                1 => vec4s.as_entire_binding(),
                2 => floats.as_entire_binding(),
                3 => wgpu::BindingResource::TextureView(&texels),
                _ => constants.as_entire_binding(),
            };
            entries.push(wgpu::BindGroupEntry {
                binding: b,
                resource,
            });
        }
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut times = Vec::new();
        for _ in 0..8 {
            let mut encoder = device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.dispatch_workgroups(WORKGROUPS, 1, 1);
            }
            let t = Instant::now();
            gpu.queue.submit([encoder.finish()]);
            gpu.wait()?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let mut timed = times[1..].to_vec();
        timed.sort_by(|a, b| a.total_cmp(b));
        let ms = timed[timed.len() / 2];
        if entry.starts_with("conv_") {
            let flops = invocations as f64 * (LOADS_PER_INVOCATION / 8) as f64 * 128.0 * 2.0;
            if *entry == "conv_storage" {
                conv_storage_ms = ms;
            }
            println!(
                "{entry:30} {ms:9.2} ms  {:6.2} GFLOP/s  {:5.2}x conv_storage's speed",
                flops / ms / 1e6,
                conv_storage_ms / ms
            );
        } else {
            let ns = ms * 1e6 / (invocations as f64 * LOADS_PER_INVOCATION as f64);
            if *entry == "storage_vec4" {
                storage_vec4_ns = ns;
            }
            let ratio = if *entry == "no_load" {
                String::new()
            } else {
                format!("{:5.2}x storage_vec4's speed", storage_vec4_ns / ns)
            };
            println!("{entry:30} {ms:9.2} ms  {ns:6.2} ns a load  {ratio}");
        }
    }
    Ok(())
}
