// requires: parts/conv2d_bwd_weight_body.wgsl parts/conv2d_gradients_lane.wgsl parts/conv2d_texel.wgsl parts/conv2d_blocks.wgsl
// conv2d backward to the weights: packed operands in textures, gradient quads loaded by every lane.

@group(0) @binding(1) var xp: texture_2d<f32>;
fn load_xp(i: u32) -> vec4<f32> { return textureLoad(xp, texel(i), 0); }
@group(0) @binding(2) var dzp: texture_2d<f32>;
fn load_dzp(i: u32) -> vec4<f32> { return textureLoad(dzp, texel(i), 0); }

@compute @workgroup_size(WG)
fn conv2d_bwd_weight(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    conv2d_bwd_weight_body(wid, lid, 0u);
}
