// requires: parts/lstm_cell.wgsl
// One LSTM layer, batch-first [B, T, .]. Per time step ONE dispatch: the
// recurrent product W_hh h_{t-1} for the four gates of (b, j) fused with the
// gate activations and the cell update (the input projection of all steps
// comes before, in one GEMM). The backward (lstm_backward.wgsl) walks the
// steps in reverse with the saved gates and c_{t-1}. This variant reads
// W_hh and h_{t-1} from storage buffers (GPUs); lstm_forward_textures.wgsl
// reads them from textures (CPU adapters).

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
    let cell = cell_forward(pre, c_prev[hp + j]);
    let gb = row * 4u * h;
    gates[gb + j] = cell.gates.x;
    gates[gb + h + j] = cell.gates.y;
    gates[gb + 2u * h + j] = cell.gates.z;
    gates[gb + 3u * h + j] = cell.gates.w;
    y[hp + j] = cell.h;
    if (params.t + 1u < params.steps) {
        h_prev[hp + h + j] = cell.h;
        c_prev[hp + h + j] = cell.c;
    } else {
        h_last[b * h + j] = cell.h;
        c_last[b * h + j] = cell.c;
    }
}
