// Column sums of dgates [rows, cols]: the gradient of both LSTM biases.
// One invocation per column sums its rows in order (deterministic).

struct Params { rows: u32, cols: u32, _p0: u32, _p1: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> dgates: array<f32>;
@group(0) @binding(2) var<storage, read_write> db: array<f32>;

override WG: u32 = 64u;

@compute @workgroup_size(WG)
fn lstm_bias_grad(@builtin(global_invocation_id) gid: vec3<u32>) {
    let col = gid.x;
    if (col >= params.cols) { return; }
    var acc = 0.0;
    for (var r = 0u; r < params.rows; r = r + 1u) {
        acc = acc + dgates[r * params.cols + col];
    }
    db[col] = acc;
}
