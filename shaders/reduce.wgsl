// Deterministic reductions: a fixed summation order, no float atomics.
// `reduce_pass` turns n values into ceil(n / CHUNK) partial sums (each
// invocation adds ITEMS strided values, then a binary tree in workgroup
// memory); the host repeats passes until one value is left. The same input
// always gives the same bits on the same adapter.

struct Params { n: u32, rows: u32, scale: f32, _pad: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

const WG: u32 = 256u;
const ITEMS: u32 = 4u;
// Square the values first (sum of squares); only for the first pass.
override SQUARE: u32 = 0u;

var<workgroup> partial: array<f32, WG>;

@compute @workgroup_size(WG)
fn reduce_pass(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let group = wid.x + wid.y * nwg.x;
    // Groups past the end exist only when the grid was split into rows;
    // `group` is uniform per workgroup, so this exit keeps barriers uniform.
    if (group * WG * ITEMS >= p.n) { return; }
    let base = group * WG * ITEMS + lid;
    var s = 0.0;
    for (var i = 0u; i < ITEMS; i++) {
        let idx = base + i * WG;
        if (idx < p.n) {
            let v = src[idx];
            if (SQUARE != 0u) { s = fma(v, v, s); } else { s += v; }
        }
    }
    partial[lid] = s;
    workgroupBarrier();
    for (var stride = WG / 2u; stride > 0u; stride = stride / 2u) {
        if (lid < stride) { partial[lid] += partial[lid + stride]; }
        workgroupBarrier();
    }
    if (lid == 0u) { dst[group] = partial[0] * p.scale; }
}

// dst[col] = scale * sum over rows of src[row, col] (src is [rows, n]),
// summed in row order: the bias gradient of a linear layer.
@compute @workgroup_size(64)
fn column_sum(@builtin(global_invocation_id) gid: vec3<u32>) {
    let col = gid.x;
    if (col >= p.n) { return; }
    var s = 0.0;
    for (var r = 0u; r < p.rows; r++) { s += src[r * p.n + col]; }
    dst[col] = s * p.scale;
}
