// C[m,n] = sum_k opA(A)[m,k] * opB(B)[k,n] (+ bias[n]) (+ C if ACCUMULATE).
// Row-major. opA(A) = A ([M,K]) or A^T (A stored [K,M]); opB(B) = B ([K,N])
// or B^T (B stored [N,K]). Each invocation computes a TM x TN block in
// registers. No workgroup memory: on CPU adapters (lavapipe) barriers cost
// more than the reuse saves. Edge blocks clamp their load indices to the
// last row/column, so the inner loop has no branches; the clamped rows and
// columns are computed but never stored.

struct Params { m: u32, n: u32, k: u32, _pad: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> c: array<f32>;

override TRANS_A: u32 = 0u;
override TRANS_B: u32 = 0u;
override ACCUMULATE: u32 = 0u;
override HAS_BIAS: u32 = 0u;
override WG_X: u32 = 8u;
override WG_Y: u32 = 8u;

const TM: u32 = 4u;
const TN: u32 = 4u;

fn load_a(row: u32, kk: u32) -> f32 {
    if (TRANS_A != 0u) { return a[kk * p.m + row]; }
    return a[row * p.k + kk];
}

fn load_b(kk: u32, col: u32) -> f32 {
    if (TRANS_B != 0u) { return b[col * p.k + kk]; }
    return b[kk * p.n + col];
}

@compute @workgroup_size(WG_X, WG_Y, 1)
fn gemm(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row0 = gid.y * TM;
    let col0 = gid.x * TN;
    if (row0 >= p.m || col0 >= p.n) { return; }
    var rows: array<u32, TM>;
    var cols: array<u32, TN>;
    for (var i = 0u; i < TM; i++) { rows[i] = min(row0 + i, p.m - 1u); }
    for (var j = 0u; j < TN; j++) { cols[j] = min(col0 + j, p.n - 1u); }
    var acc: array<array<f32, TN>, TM>;
    for (var kk = 0u; kk < p.k; kk++) {
        var av: array<f32, TM>;
        var bv: array<f32, TN>;
        for (var i = 0u; i < TM; i++) { av[i] = load_a(rows[i], kk); }
        for (var j = 0u; j < TN; j++) { bv[j] = load_b(kk, cols[j]); }
        for (var i = 0u; i < TM; i++) {
            for (var j = 0u; j < TN; j++) {
                acc[i][j] = fma(av[i], bv[j], acc[i][j]);
            }
        }
    }
    for (var i = 0u; i < TM; i++) {
        let row = row0 + i;
        if (row >= p.m) { break; }
        for (var j = 0u; j < TN; j++) {
            let col = col0 + j;
            if (col >= p.n) { break; }
            var v = acc[i][j];
            if (HAS_BIAS != 0u) { v += bias[col]; }
            let idx = row * p.n + col;
            if (ACCUMULATE != 0u) { v += c[idx]; }
            c[idx] = v;
        }
    }
}
