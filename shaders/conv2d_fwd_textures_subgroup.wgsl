// requires: parts/conv2d_fwd_body.wgsl parts/conv2d_weights_shared.wgsl parts/conv2d_texel.wgsl parts/conv2d_blocks.wgsl
// conv2d forward: packed operands in textures, weight quads shared across the subgroup.

@group(0) @binding(1) var xp: texture_2d<f32>;
fn load_xp(i: u32) -> vec4<f32> { return textureLoad(xp, texel(i), 0); }
@group(0) @binding(2) var wp: texture_2d<f32>;
fn load_wp(i: u32) -> vec4<f32> { return textureLoad(wp, texel(i), 0); }

@compute @workgroup_size(WG)
fn conv2d_fwd(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32, @builtin(subgroup_invocation_id) sl: u32) {
    conv2d_fwd_body(wid, lid, sl);
}
