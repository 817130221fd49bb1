// requires: parts/conv2d_bwd_weight_body.wgsl
// conv2d backward to the weights: packed operands in storage buffers.

@group(0) @binding(1) var<storage, read> xp: array<vec4<f32>>;
fn load_xp(i: u32) -> vec4<f32> { return xp[i]; }
@group(0) @binding(2) var<storage, read> dzp: array<vec4<f32>>;
fn load_dzp(i: u32) -> vec4<f32> { return dzp[i]; }
