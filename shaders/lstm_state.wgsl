// Copies a [B, H] state pair into place: the initial state into row 0 of
// the saved h_prev/c_prev sequences (IN_SEQUENCE, row stride T*H), or
// carried gradients between [B, H] buffers (row stride H).

struct Params { batch: u32, steps: u32, hidden: u32, t: u32 }
@group(0) @binding(0) var<uniform> params: Params;

override WG: u32 = 64u;

// The linear invocation index over a grid split into rows (kernel::grid_1d).
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid.x;
}

@group(0) @binding(1) var<storage, read> src_h: array<f32>;
@group(0) @binding(2) var<storage, read> src_c: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst_h: array<f32>;
@group(0) @binding(4) var<storage, read_write> dst_c: array<f32>;

override IN_SEQUENCE: bool = true;

@compute @workgroup_size(WG)
fn lstm_copy_state(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let idx = linear_id(wid, nwg, lid);
    let h = params.hidden;
    if (idx >= params.batch * h) { return; }
    let b = idx / h;
    let j = idx % h;
    var stride = h;
    if (IN_SEQUENCE) { stride = params.steps * h; }
    dst_h[b * stride + j] = src_h[idx];
    dst_c[b * stride + j] = src_c[idx];
}
