// requires: parts/conv2d_pack_body.wgsl
// The conv2d packing kernels, writing into storage buffers.

@group(0) @binding(2) var<storage, read_write> dst: array<vec4<f32>>;
fn store_dst(i: u32, v: vec4<f32>) { dst[i] = v; }
