// Global-norm gradient clipping, deterministic (fixed summation order, no
// float atomics). `sum_squares_slot`: ONE workgroup sums the squares of one
// gradient tensor (strided per invocation, then a tree) into partials[slot].
// Then `begin_step` (one invocation) adds the partials in order, derives
// the clip scale, advances the step counter and the learning-rate schedule,
// and writes the per-step scalars every update kernel reads.

struct Params { n: u32, slot: u32, _p0: u32, _p1: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> grad: array<f32>;
@group(0) @binding(2) var<storage, read_write> partials: array<f32>;

// A power of two <= MAX_WG (ops::optim chooses it per adapter).
override WG: u32 = 256u;
const MAX_WG: u32 = 256u;
var<workgroup> acc: array<f32, MAX_WG>;

@compute @workgroup_size(WG)
fn sum_squares_slot(@builtin(local_invocation_index) lid: u32) {
    var s = 0.0;
    for (var i = lid; i < params.n; i = i + WG) {
        let g = grad[i];
        s = fma(g, g, s);
    }
    acc[lid] = s;
    workgroupBarrier();
    for (var half = WG / 2u; half > 0u; half = half / 2u) {
        if (lid < half) { acc[lid] = acc[lid] + acc[lid + half]; }
        workgroupBarrier();
    }
    if (lid == 0u) { partials[params.slot] = acc[0]; }
}
