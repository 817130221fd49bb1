// requires: parts/lstm_cell.wgsl parts/conv2d_texel.wgsl
// The forward step of lstm_forward.wgsl with W_hh and h_{t-1} in textures
// (CPU adapters): per k one texel of the four gates' weights and one of
// h_{t-1}, where the buffer variant makes five per-lane storage loads (on
// lavapipe each a loop over the SIMD lanes). The same products in the same
// order, so the same sums. h_t goes to the other texture of a pair for the
// next step (ops::lstm alternates them), and to h_prev for the weight
// gradient.

@group(0) @binding(1) var<storage, read> xproj: array<f32>;        // [B, T, 4H] = W_ih x + b_ih + b_hh
@group(0) @binding(2) var w_in: texture_2d<f32>;                   // texel k H + j: W_hh[(i, f, g, o) H + j][k]
@group(0) @binding(3) var h_in: texture_2d<f32>;                   // texel b H + k: (h_{t-1}[b, k], 0, 0, 0)
@group(0) @binding(4) var h_out: texture_storage_2d<rgba32float, write>; // texel b H + j: h_t
@group(0) @binding(5) var<storage, read_write> h_prev: array<f32>; // [B, T, H], saved
@group(0) @binding(6) var<storage, read_write> c_prev: array<f32>; // [B, T, H], saved
@group(0) @binding(7) var<storage, read_write> gates: array<f32>;  // [B, T, 4H] activated, saved
@group(0) @binding(8) var<storage, read_write> y: array<f32>;      // [B, T, H]
@group(0) @binding(9) var<storage, read_write> h_last: array<f32>; // [B, H]
@group(0) @binding(10) var<storage, read_write> c_last: array<f32>; // [B, H]

@compute @workgroup_size(WG)
fn lstm_step(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    let h = params.hidden;
    if (idx >= params.batch * h) { return; }
    let b = idx / h;
    let j = idx % h;
    let row = b * params.steps + params.t;
    let hp = row * h;
    var pre = vec4<f32>(xproj[row * 4u * h + j], xproj[row * 4u * h + h + j], xproj[row * 4u * h + 2u * h + j], xproj[row * 4u * h + 3u * h + j]);
    for (var k = 0u; k < h; k = k + 1u) {
        let hk = textureLoad(h_in, texel(b * h + k), 0).x;
        pre = pre + hk * textureLoad(w_in, texel(k * h + j), 0);
    }
    let cell = cell_forward(pre, c_prev[hp + j]);
    let gb = row * 4u * h;
    gates[gb + j] = cell.gates.x;
    gates[gb + h + j] = cell.gates.y;
    gates[gb + 2u * h + j] = cell.gates.z;
    gates[gb + 3u * h + j] = cell.gates.w;
    y[hp + j] = cell.h;
    textureStore(h_out, texel(idx), vec4<f32>(cell.h, 0.0, 0.0, 0.0));
    if (params.t + 1u < params.steps) {
        h_prev[hp + h + j] = cell.h;
        c_prev[hp + h + j] = cell.c;
    } else {
        h_last[b * h + j] = cell.h;
        c_last[b * h + j] = cell.c;
    }
}
