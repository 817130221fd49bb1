// Inverted dropout: y = x * mask, mask = 0 with probability p, else
// 1/(1-p). The mask comes from a counter-based hash of (seed, index), so
// it needs no RNG state: the seed is read from a buffer (a step or an MC
// sample counter the caller advances) and the same seed gives the same mask.
// The mask is saved for the backward, dx = dy * mask.

struct Params { n: u32, row_threads: u32, p: f32, _pad: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> seed: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<storage, read_write> mask: array<f32>;

override WG: u32 = 256u;

// The "lowbias32" integer hash (well mixed in every bit).
fn hash(v: u32) -> u32 {
    var h = v;
    h = h ^ (h >> 16u);
    h = h * 0x7feb352du;
    h = h ^ (h >> 15u);
    h = h * 0x846ca68bu;
    h = h ^ (h >> 16u);
    return h;
}

@compute @workgroup_size(WG)
fn dropout_forward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row_threads;
    if (i >= params.n) { return; }
    let s = u32(seed[0]);
    let u = f32(hash(i ^ hash(s + 0x9e3779b9u)) >> 8u) * (1.0 / 16777216.0);
    var m = 0.0;
    if (u >= params.p) { m = 1.0 / (1.0 - params.p); }
    mask[i] = m;
    y[i] = x[i] * m;
}
