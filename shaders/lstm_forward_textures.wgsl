// requires: parts/lstm_cell.wgsl parts/lstm_forward_body.wgsl parts/conv2d_texel.wgsl
// The forward step (parts/lstm_forward_body.wgsl) with W_hh and h_{t-1} in
// textures (CPU adapters): per k one texel of the four gates' weights and
// one of h_{t-1}, where the buffer variant makes five per-lane storage
// loads (on lavapipe each a loop over the SIMD lanes). The same products in
// the same order, so the same sums. h_t goes to the other texture of a pair
// for the next step (ops::lstm alternates them) and to h_prev for the
// weight gradient.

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

fn recurrent_product(b: u32, j: u32, hp: u32, start: vec4<f32>) -> vec4<f32> {
    let h = params.hidden;
    var acc = start;
    for (var k = 0u; k < h; k = k + 1u) {
        let hk = textureLoad(h_in, texel(b * h + k), 0).x;
        acc = acc + hk * textureLoad(w_in, texel(k * h + j), 0);
    }
    return acc;
}

fn pass_h(idx: u32, h: f32) {
    textureStore(h_out, texel(idx), vec4<f32>(h, 0.0, 0.0, 0.0));
}

@compute @workgroup_size(WG)
fn lstm_step(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    lstm_step_body(linear_id(wid, nwg, lid));
}
