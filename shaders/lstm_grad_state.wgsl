// requires: lstm_cell.wgsl
// dL/dh0 = W_hh^T dgates_0 for every (b, j) (helpers in lstm_cell.wgsl).

@group(0) @binding(1) var<storage, read> w_hh: array<f32>;        // [4H, H]
@group(0) @binding(2) var<storage, read> dgates: array<f32>;      // [B, T, 4H]
@group(0) @binding(3) var<storage, read_write> dh0: array<f32>;   // [B, H]

@compute @workgroup_size(WG)
fn lstm_grad_h0(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    let h = params.hidden;
    if (idx >= params.batch * h) { return; }
    let b = idx / h;
    let j = idx % h;
    let first = b * params.steps * 4u * h;
    var acc = 0.0;
    for (var r = 0u; r < 4u * h; r = r + 1u) {
        acc = acc + w_hh[r * h + j] * dgates[first + r];
    }
    dh0[idx] = acc;
}
