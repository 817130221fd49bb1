// Gradient of the loss w.r.t. the network outputs [B, L, 12]: one invocation
// per entry (b, i, c) sums, in a fixed order, the per-term gradient slabs
// written by uvo_loss.wgsl::terms for every term containing step i (its own
// step term, then windows by length 2..W and start), each with the weight of
// its mean, times the upstream gradient of the loss. Deterministic.

struct Params {
    batch: u32,
    steps: u32,
    window: u32,
    n_terms: u32,
    slab_w: u32,
    row_threads: u32,
    inc_weight: f32,
    comp_weight: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> slab: array<f32>;
@group(0) @binding(2) var<storage, read> upstream: array<f32>;
@group(0) @binding(3) var<storage, read_write> grad: array<f32>;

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
    grad[idx] = upstream[0] * (params.inc_weight * inc + params.comp_weight * comp);
}
