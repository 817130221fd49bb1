// requires: parts/lstm_cell.wgsl parts/lstm_backward_body.wgsl
// LSTM backprop through time, one dispatch per step, t = T-1 down to 0
// (parts/lstm_backward_body.wgsl); the gradient reaching h_t from step t+1
// is W_hh^T dgates_{t+1}, computed for (b, j) from the row the previous
// dispatch wrote. This variant reads W_hh and dgates_{t+1} from storage
// buffers (GPUs); lstm_backward_textures.wgsl from textures.

@group(0) @binding(1) var<storage, read> dy: array<f32>;              // [B, T, H]
@group(0) @binding(2) var<storage, read> w_hh: array<f32>;            // [4H, H]
@group(0) @binding(3) var<storage, read> gates: array<f32>;           // [B, T, 4H] saved, activated
@group(0) @binding(4) var<storage, read> c_prev: array<f32>;          // [B, T, H] saved
@group(0) @binding(5) var<storage, read_write> dgates: array<f32>;    // [B, T, 4H]
@group(0) @binding(6) var<storage, read_write> dh_carry: array<f32>;  // [B, H]: dL/dh_{T-1} seed
@group(0) @binding(7) var<storage, read_write> dc_carry: array<f32>;  // [B, H]: dL/dc_t, carried down

fn recurrent_gradient(b: u32, j: u32, row: u32) -> f32 {
    let h = params.hidden;
    let next = (row + 1u) * 4u * h;
    var acc = 0.0;
    for (var r = 0u; r < 4u * h; r = r + 1u) {
        acc = acc + w_hh[r * h + j] * dgates[next + r];
    }
    return acc;
}

// The gate gradients reach step t-1 through dgates.
fn pass_dgates(idx: u32, d: vec4<f32>) {}

@compute @workgroup_size(WG)
fn lstm_step_backward(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    lstm_step_backward_body(linear_id(wid, nwg, lid));
}
