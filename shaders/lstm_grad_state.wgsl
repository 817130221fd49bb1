// dL/dh0 = W_hh^T dgates_0 for every (b, j).

struct Params { batch: u32, steps: u32, hidden: u32, t: u32 }
@group(0) @binding(0) var<uniform> params: Params;

override WG: u32 = 64u;

// The linear invocation index over a grid split into rows (kernel::grid_1d).
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid.x;
}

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
