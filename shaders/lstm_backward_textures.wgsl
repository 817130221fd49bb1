// requires: parts/lstm_cell.wgsl parts/lstm_backward_body.wgsl parts/conv2d_texel.wgsl
// The backward step (parts/lstm_backward_body.wgsl) with W_hh and
// dgates_{t+1} in textures (CPU adapters): per hidden unit m one texel of
// W_hh's four gate rows at column j and one of the four gate gradients of
// step t+1, where the buffer variant makes eight per-lane storage loads.
// The four gates' products are summed per gate and the four sums added last
// (the buffer variant runs one sum over all 4H rows: the same terms, another
// order). dgates_t also goes, as one texel per (b, j), to the other texture
// of a pair for step t-1 (ops::lstm alternates them).

@group(0) @binding(1) var<storage, read> dy: array<f32>;              // [B, T, H]
@group(0) @binding(2) var w_in: texture_2d<f32>;                      // texel m H + j: W_hh[(i, f, g, o) H + m][j]
@group(0) @binding(3) var<storage, read> gates: array<f32>;           // [B, T, 4H] saved, activated
@group(0) @binding(4) var<storage, read> c_prev: array<f32>;          // [B, T, H] saved
@group(0) @binding(5) var<storage, read_write> dgates: array<f32>;    // [B, T, 4H]
@group(0) @binding(6) var<storage, read_write> dh_carry: array<f32>;  // [B, H]: dL/dh_{T-1} seed
@group(0) @binding(7) var<storage, read_write> dc_carry: array<f32>;  // [B, H]: dL/dc_t, carried down
@group(0) @binding(8) var dg_in: texture_2d<f32>;                     // texel b H + m: dgates_{t+1}[b, (i, f, g, o) H + m]
@group(0) @binding(9) var dg_out: texture_storage_2d<rgba32float, write>; // texel b H + j: dgates_t

fn recurrent_gradient(b: u32, j: u32, row: u32) -> f32 {
    let h = params.hidden;
    var acc = vec4<f32>(0.0);
    for (var m = 0u; m < h; m = m + 1u) {
        acc = fma(textureLoad(w_in, texel(m * h + j), 0), textureLoad(dg_in, texel(b * h + m), 0), acc);
    }
    return (acc.x + acc.y) + (acc.z + acc.w);
}

fn pass_dgates(idx: u32, d: vec4<f32>) {
    textureStore(dg_out, texel(idx), d);
}

@compute @workgroup_size(WG)
fn lstm_step_backward(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    lstm_step_backward_body(linear_id(wid, nwg, lid));
}
