// requires: parts/conv2d_bwd_weight_body.wgsl parts/conv2d_texel.wgsl
// conv2d backward to the weights: packed operands in textures.

@group(0) @binding(1) var xp: texture_2d<f32>;
fn load_xp(i: u32) -> vec4<f32> { return textureLoad(xp, texel(i), 0); }
@group(0) @binding(2) var dzp: texture_2d<f32>;
fn load_dzp(i: u32) -> vec4<f32> { return textureLoad(dzp, texel(i), 0); }
