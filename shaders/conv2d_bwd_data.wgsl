// requires: parts/conv2d_bwd_data_body.wgsl parts/conv2d_weights_lane.wgsl parts/conv2d_blocks.wgsl
// conv2d backward to the input: packed operands in storage buffers, weight quads loaded by every lane.

@group(0) @binding(1) var<storage, read> dzp: array<vec4<f32>>;
fn load_dzp(i: u32) -> vec4<f32> { return dzp[i]; }
@group(0) @binding(2) var<storage, read> wp: array<vec4<f32>>;
fn load_wp(i: u32) -> vec4<f32> { return wp[i]; }

@compute @workgroup_size(WG)
fn conv2d_bwd_data(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    conv2d_bwd_data_body(wid, lid, 0u);
}
