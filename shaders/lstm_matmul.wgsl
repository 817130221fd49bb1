// C[M, N] = op(A) op(B) (+ bias1[n] + bias2[n]) for the LSTM's batched
// projections and weight gradients. op(A) is A [M, K] or, with TRANS_A, the
// transpose of A stored [K, M]; op(B) is B [K, N] or, with TRANS_B, B stored
// [N, K]. 16x16 output tiles staged through workgroup memory; edges of any
// size are guarded. Overwrites C.

struct Params { m: u32, n: u32, k: u32, _pad: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> bias1: array<f32>;
@group(0) @binding(4) var<storage, read> bias2: array<f32>;
@group(0) @binding(5) var<storage, read_write> c: array<f32>;

override TRANS_A: bool = false;
override TRANS_B: bool = false;
override HAS_BIAS: bool = false;

const TILE: u32 = 16u;
var<workgroup> tile_a: array<array<f32, 16>, 16>;
var<workgroup> tile_b: array<array<f32, 16>, 16>;

fn load_a(row: u32, col: u32) -> f32 {
    if (row >= params.m || col >= params.k) { return 0.0; }
    if (TRANS_A) { return a[col * params.m + row]; }
    return a[row * params.k + col];
}

fn load_b(row: u32, col: u32) -> f32 {
    if (row >= params.k || col >= params.n) { return 0.0; }
    if (TRANS_B) { return b[col * params.k + row]; }
    return b[row * params.n + col];
}

@compute @workgroup_size(16, 16)
fn matmul(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row = wid.y * TILE + lid.y;
    let col = wid.x * TILE + lid.x;
    var acc = 0.0;
    let tiles = (params.k + TILE - 1u) / TILE;
    for (var t = 0u; t < tiles; t = t + 1u) {
        tile_a[lid.y][lid.x] = load_a(row, t * TILE + lid.x);
        tile_b[lid.y][lid.x] = load_b(t * TILE + lid.y, col);
        workgroupBarrier();
        for (var i = 0u; i < TILE; i = i + 1u) {
            acc = acc + tile_a[lid.y][i] * tile_b[i][lid.x];
        }
        workgroupBarrier();
    }
    if (row < params.m && col < params.n) {
        if (HAS_BIAS) { acc = acc + bias1[col] + bias2[col]; }
        c[row * params.n + col] = acc;
    }
}
