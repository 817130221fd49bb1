// requires: parts/conv2d_pack_body.wgsl parts/conv2d_texel.wgsl
// The conv2d packing kernels, writing into textures.

@group(0) @binding(2) var dst: texture_storage_2d<rgba32float, write>;
fn store_dst(i: u32, v: vec4<f32>) { textureStore(dst, texel(i), v); }
