// LSTM backprop through time, one dispatch per step, t = T-1 down to 0
//. Writes the pre-activation gate
// gradients of step t; the gradient reaching h_t from step t+1 is
// W_hh^T dgates_{t+1}, computed here for (b, j) from the row just written.

struct Params { batch: u32, steps: u32, hidden: u32, t: u32 }
@group(0) @binding(0) var<uniform> params: Params;

override WG: u32 = 64u;

// tanh without exp overflow for large |v| (e^{2v} / e^{2v} would be inf/inf).
fn tanh_stable(v: f32) -> f32 {
    let e = exp(-2.0 * abs(v));
    return sign(v) * (1.0 - e) / (1.0 + e);
}

// The linear invocation index over a grid split into rows (kernel::grid_1d).
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid.x;
}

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
    let i = gates[gb + j];
    let f = gates[gb + h + j];
    let g = gates[gb + 2u * h + j];
    let o = gates[gb + 3u * h + j];
    let cp = c_prev[row * h + j];
    let tc = tanh_stable(f * cp + i * g);
    let dc = dc_carry[idx] + dh * o * (1.0 - tc * tc);
    dgates[gb + j] = dc * g * i * (1.0 - i);
    dgates[gb + h + j] = dc * cp * f * (1.0 - f);
    dgates[gb + 2u * h + j] = dc * i * (1.0 - g * g);
    dgates[gb + 3u * h + j] = dh * tc * o * (1.0 - o);
    dc_carry[idx] = dc * f;
}
