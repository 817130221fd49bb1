// Loss value, its parts and the non-PD counts from the per-term values and
// flags written by uvo_loss.wgsl::terms. One workgroup: each invocation sums
// a fixed stride of terms, then a tree reduction in workgroup memory, so the
// result is the same on every run. Counts are exact as f32 below 2^24.

struct Params {
    batch: u32,
    steps: u32,
    n_terms: u32,
    n_windows: u32,
    inc_weight: f32,
    comp_weight: f32,
    composed_weight: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read> flags: array<u32>;
@group(0) @binding(3) var<storage, read_write> loss: array<f32>;
// [l_inc, l_comp, non-PD windows (jittered or failed), failed windows]
@group(0) @binding(4) var<storage, read_write> stats: array<f32>;

const RWG: u32 = 256u;
var<workgroup> red_inc: array<f32, RWG>;
var<workgroup> red_comp: array<f32, RWG>;
var<workgroup> red_nonpd: array<u32, RWG>;
var<workgroup> red_failed: array<u32, RWG>;

@compute @workgroup_size(RWG)
fn reduce_scalars(@builtin(local_invocation_index) tid: u32) {
    let steps = params.steps;
    var inc = 0.0;
    for (var j = tid; j < params.batch * steps; j += RWG) {
        inc += values[(j / steps) * params.n_terms + j % steps];
    }
    var comp = 0.0;
    var nonpd = 0u;
    var failed = 0u;
    let nw = params.n_windows;
    if (nw > 0u) {
        for (var j = tid; j < params.batch * nw; j += RWG) {
            let t = (j / nw) * params.n_terms + steps + j % nw;
            comp += values[t];
            nonpd += select(0u, 1u, flags[t] >= 1u);
            failed += select(0u, 1u, flags[t] == 2u);
        }
    }
    red_inc[tid] = inc;
    red_comp[tid] = comp;
    red_nonpd[tid] = nonpd;
    red_failed[tid] = failed;
    workgroupBarrier();
    for (var half = RWG / 2u; half > 0u; half /= 2u) {
        if (tid < half) {
            red_inc[tid] += red_inc[tid + half];
            red_comp[tid] += red_comp[tid + half];
            red_nonpd[tid] += red_nonpd[tid + half];
            red_failed[tid] += red_failed[tid + half];
        }
        workgroupBarrier();
    }
    if (tid == 0u) {
        let l_inc = red_inc[0] * params.inc_weight;
        let l_comp = red_comp[0] * params.comp_weight;
        loss[0] = l_inc + params.composed_weight * l_comp;
        stats[0] = l_inc;
        stats[1] = l_comp;
        stats[2] = f32(red_nonpd[0]);
        stats[3] = f32(red_failed[0]);
    }
}
