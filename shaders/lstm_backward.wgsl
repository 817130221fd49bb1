// requires: parts/lstm_cell.wgsl
// LSTM backprop through time, one dispatch per step, t = T-1 down to 0.
// Writes the pre-activation gate gradients of step t; the gradient reaching
// h_t from step t+1 is W_hh^T dgates_{t+1}, computed here for (b, j) from
// the row just written. This variant reads W_hh and dgates_{t+1} from
// storage buffers (GPUs); lstm_backward_textures.wgsl from textures.

@group(0) @binding(1) var<storage, read> dy: array<f32>;              // [B, T, H]
@group(0) @binding(2) var<storage, read> w_hh: array<f32>;            // [4H, H]
@group(0) @binding(3) var<storage, read> gates: array<f32>;           // [B, T, 4H] saved, activated
@group(0) @binding(4) var<storage, read> c_prev: array<f32>;          // [B, T, H] saved
@group(0) @binding(5) var<storage, read_write> dgates: array<f32>;    // [B, T, 4H]
@group(0) @binding(6) var<storage, read_write> dh_carry: array<f32>;  // [B, H]: dL/dh_{T-1} seed
@group(0) @binding(7) var<storage, read_write> dc_carry: array<f32>;  // [B, H]: dL/dc_t, carried down

@compute @workgroup_size(WG)
fn lstm_step_backward(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    let h = params.hidden;
    if (idx >= params.batch * h) { return; }
    let b = idx / h;
    let j = idx % h;
    let row = b * params.steps + params.t;
    var dh = dy[row * h + j];
    if (params.t + 1u == params.steps) {
        dh = dh + dh_carry[idx];
    } else {
        let next = (row + 1u) * 4u * h;
        var acc = 0.0;
        for (var r = 0u; r < 4u * h; r = r + 1u) {
            acc = acc + w_hh[r * h + j] * dgates[next + r];
        }
        dh = dh + acc;
    }
    let gb = row * 4u * h;
    let saved = vec4<f32>(gates[gb + j], gates[gb + h + j], gates[gb + 2u * h + j], gates[gb + 3u * h + j]);
    let grad = cell_backward(dh, dc_carry[idx], saved, c_prev[row * h + j]);
    dgates[gb + j] = grad.dgates.x;
    dgates[gb + h + j] = grad.dgates.y;
    dgates[gb + 2u * h + j] = grad.dgates.z;
    dgates[gb + 3u * h + j] = grad.dgates.w;
    dc_carry[idx] = grad.dc_prev;
}
