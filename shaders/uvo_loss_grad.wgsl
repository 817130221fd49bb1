// Gradient of the loss w.r.t. the network outputs [B, L, 12]: one invocation
// per entry (b, i, c) sums, in a fixed order, the per-term gradient slabs
// written by uvo_loss.wgsl::terms for every term containing step i (its own
// step term, then windows by length 2..W and start), each with the weight of
// its mean. The loss is `l_inc + lambda l_comp` and the stats output carries
// `l_inc`, `l_comp` too, so with upstream gradients `u` (loss) and `v`
// (stats) the result is `(u + v0) dl_inc + (lambda u + v1) dl_comp` (the
// counts in v2, v3 have no gradient). Deterministic.

struct Params {
    batch: u32,
    steps: u32,
    window: u32,
    n_terms: u32,
    slab_w: u32,
    row_threads: u32,
    inc_weight: f32,
    comp_weight: f32,
    composed_weight: f32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> slab: array<f32>;
@group(0) @binding(2) var<storage, read> up_loss: array<f32>;
@group(0) @binding(3) var<storage, read> up_stats: array<f32>;
@group(0) @binding(4) var<storage, read_write> grad: array<f32>;

override WG: u32 = 64u;

@compute @workgroup_size(WG)
fn reduce_grad(@builtin(global_invocation_id) gid: vec3<u32>) {
    let idx = gid.x + gid.y * params.row_threads;
    let steps = params.steps;
    if (idx >= params.batch * steps * 12u) { return; }
    let c = idx % 12u;
    let i = (idx / 12u) % steps;
    let b = idx / (12u * steps);
    let row = b * params.n_terms;
    var inc = slab[((row + i) * params.slab_w) * 12u + c];
    var comp = 0.0;
    var offset = steps;
    for (var w = 2u; w <= params.window; w++) {
        let first = select(0u, i + 1u - w, i + 1u >= w);
        let last = min(i, steps - w);
        for (var k = first; k <= last; k++) {
            comp += slab[((row + offset + k) * params.slab_w + (i - k)) * 12u + c];
        }
        offset += steps - w + 1u;
    }
    let u = up_loss[0];
    grad[idx] = (u + up_stats[0]) * params.inc_weight * inc + (params.composed_weight * u + up_stats[1]) * params.comp_weight * comp;
}
