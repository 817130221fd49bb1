// One LSTM layer, batch-first [B, T, .], PyTorch gate order i, f, g, o.
// Per time step ONE dispatch: the recurrent product W_hh h_{t-1} for the
// four gates of (b, j) fused with the gate activations and the cell update
// (the input projection of all steps comes before, in one GEMM). The
// backward (lstm_backward.wgsl) walks the steps in reverse with the saved
// gates and c_{t-1}.

struct Params { batch: u32, steps: u32, hidden: u32, t: u32 }
@group(0) @binding(0) var<uniform> params: Params;

override WG: u32 = 64u;

fn sigmoid(v: f32) -> f32 { return 1.0 / (1.0 + exp(-v)); }

// tanh without exp overflow for large |v| (e^{2v} / e^{2v} would be inf/inf).
fn tanh_stable(v: f32) -> f32 {
    let e = exp(-2.0 * abs(v));
    return sign(v) * (1.0 - e) / (1.0 + e);
}

// The linear invocation index over a grid split into rows (kernel::grid_1d).
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: vec3<u32>) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid.x;
}

@group(0) @binding(1) var<storage, read> xproj: array<f32>;        // [B, T, 4H] = W_ih x + b_ih + b_hh
@group(0) @binding(2) var<storage, read> w_hh: array<f32>;         // [4H, H]
@group(0) @binding(3) var<storage, read_write> h_prev: array<f32>; // [B, T, H], saved
@group(0) @binding(4) var<storage, read_write> c_prev: array<f32>; // [B, T, H], saved
@group(0) @binding(5) var<storage, read_write> gates: array<f32>;  // [B, T, 4H] activated, saved
@group(0) @binding(6) var<storage, read_write> y: array<f32>;      // [B, T, H]
@group(0) @binding(7) var<storage, read_write> h_last: array<f32>; // [B, H]
@group(0) @binding(8) var<storage, read_write> c_last: array<f32>; // [B, H]

// Step t reads its h_{t-1} and c_{t-1} from row t of h_prev/c_prev; row 0
// comes from the initial state.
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
        let hk = h_prev[hp + k];
        pre = pre + hk * vec4<f32>(w_hh[j * h + k], w_hh[(h + j) * h + k], w_hh[(2u * h + j) * h + k], w_hh[(3u * h + j) * h + k]);
    }
    let i = sigmoid(pre.x);
    let f = sigmoid(pre.y);
    let g = tanh_stable(pre.z);
    let o = sigmoid(pre.w);
    let c = f * c_prev[hp + j] + i * g;
    let hn = o * tanh_stable(c);
    let gb = row * 4u * h;
    gates[gb + j] = i;
    gates[gb + h + j] = f;
    gates[gb + 2u * h + j] = g;
    gates[gb + 3u * h + j] = o;
    y[hp + j] = hn;
    if (params.t + 1u < params.steps) {
        h_prev[hp + h + j] = hn;
        c_prev[hp + h + j] = c;
    } else {
        h_last[b * h + j] = hn;
        c_last[b * h + j] = c;
    }
}
