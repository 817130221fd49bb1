// requires: parts/lstm_cell.wgsl parts/conv2d_texel.wgsl
// Copies for the texture step kernels (lstm_*_textures.wgsl): W_hh [4H, H]
// as one texel of the four gates' weights per (k, j), laid out for the
// forward (texel k H + j: W_hh[q H + j][k]) or the backward (texel m H + j:
// W_hh[q H + m][j]), and the initial state h0 [B, H] as texels (h, 0, 0, 0).

@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var dst: texture_storage_2d<rgba32float, write>;

@compute @workgroup_size(WG)
fn pack_forward_weights(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    let h = params.hidden;
    if (idx >= h * h) { return; }
    let k = idx / h;
    let j = idx % h;
    textureStore(dst, texel(idx), vec4<f32>(src[j * h + k], src[(h + j) * h + k], src[(2u * h + j) * h + k], src[(3u * h + j) * h + k]));
}

@compute @workgroup_size(WG)
fn pack_backward_weights(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    let h = params.hidden;
    if (idx >= h * h) { return; }
    let m = idx / h;
    let j = idx % h;
    textureStore(dst, texel(idx), vec4<f32>(src[m * h + j], src[(h + m) * h + j], src[(2u * h + m) * h + j], src[(3u * h + m) * h + j]));
}

@compute @workgroup_size(WG)
fn pack_state(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    if (idx >= params.batch * params.hidden) { return; }
    textureStore(dst, texel(idx), vec4<f32>(src[idx], 0.0, 0.0, 0.0));
}
