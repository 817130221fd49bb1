// requires: parts/lstm_cell.wgsl parts/lstm_forward_body.wgsl
// One LSTM layer, batch-first [B, T, .]. Per time step ONE dispatch: the
// recurrent product fused with the gate activations and the cell update
// (parts/lstm_forward_body.wgsl; the input projection of all steps comes
// before, in one GEMM). The backward (lstm_backward.wgsl) walks the steps in
// reverse with the saved gates and c_{t-1}. This variant reads W_hh and
// h_{t-1} from storage buffers (GPUs); lstm_forward_textures.wgsl from
// textures (CPU adapters).

@group(0) @binding(1) var<storage, read> xproj: array<f32>;        // [B, T, 4H] = W_ih x + b_ih + b_hh
@group(0) @binding(2) var<storage, read> w_hh: array<f32>;         // [4H, H]
@group(0) @binding(3) var<storage, read_write> h_prev: array<f32>; // [B, T, H], saved
@group(0) @binding(4) var<storage, read_write> c_prev: array<f32>; // [B, T, H], saved
@group(0) @binding(5) var<storage, read_write> gates: array<f32>;  // [B, T, 4H] activated, saved
@group(0) @binding(6) var<storage, read_write> y: array<f32>;      // [B, T, H]
@group(0) @binding(7) var<storage, read_write> h_last: array<f32>; // [B, H]
@group(0) @binding(8) var<storage, read_write> c_last: array<f32>; // [B, H]

fn recurrent_product(b: u32, j: u32, hp: u32, start: vec4<f32>) -> vec4<f32> {
    let h = params.hidden;
    var acc = start;
    for (var k = 0u; k < h; k = k + 1u) {
        let hk = h_prev[hp + k];
        acc = acc + hk * vec4<f32>(w_hh[j * h + k], w_hh[(h + j) * h + k], w_hh[(2u * h + j) * h + k], w_hh[(3u * h + j) * h + k]);
    }
    return acc;
}

// h_t reaches the next step through h_prev.
fn pass_h(idx: u32, h: f32) {}

@compute @workgroup_size(WG)
fn lstm_step(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    lstm_step_body(linear_id(wid, nwg, lid));
}
