// Batch normalisation over NCHW (PyTorch BatchNorm2d), optionally followed
// by LeakyReLU. Statistics per channel over all N*H*W values: one
// workgroup per channel sums in a fixed order (strided per invocation, then
// a tree in workgroup memory), so the same input gives the same bits. The
// variance is a second pass over (x - mean)^2, not E[x^2] - mean^2, whose
// cancellation loses the small variances of deep layers in f32.
//
// stats: [2, C] = (mean, biased variance); gsum: [2, C] = (sum dz, sum dz xhat).

struct Params { batch: u32, channels: u32, plane: u32, row_threads: u32, unbias: f32, momentum: f32, _p0: u32, _p1: u32 }

@group(0) @binding(0) var<uniform> p: Params;

// Invocations per workgroup: of the element-wise passes, and of the
// per-channel reductions (a power of two <= MAX_WG, chosen per shape by
// ops::batch_norm).
override WG: u32 = 256u;
const MAX_WG: u32 = 256u;
const EPS: f32 = 1e-5;
// 1: the output is LeakyReLU(z) and the backward recovers the slope from
// the output's sign (LeakyReLU with a positive slope keeps it).
override LEAKY: u32 = 0u;
override SLOPE: f32;

var<workgroup> part_a: array<f32, MAX_WG>;
var<workgroup> part_b: array<f32, MAX_WG>;

// The per-channel reductions visit k = lid, lid + WG, ... of a channel's
// batch * plane values; Walk follows k as (n, q) = (k / plane, k % plane)
// without dividing per step (an integer division is scalar on a CPU
// adapter's SIMD lanes), in the same order as k.
struct Walk { n: u32, q: u32, dn: u32, dq: u32 }

fn walk_from(k: u32) -> Walk {
    return Walk(k / p.plane, k % p.plane, WG / p.plane, WG % p.plane);
}

fn walk_next(w: Walk) -> Walk {
    var n = w.n + w.dn;
    var q = w.q + w.dq;
    if (q >= p.plane) {
        q -= p.plane;
        n += 1u;
    }
    return Walk(n, q, w.dn, w.dq);
}

fn walk_index(c: u32, w: Walk) -> u32 {
    return (w.n * p.channels + c) * p.plane + w.q;
}

fn tree(lid: u32) {
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if (lid < s) {
            part_a[lid] += part_a[lid + s];
            part_b[lid] += part_b[lid + s];
        }
        workgroupBarrier();
    }
}

fn inv_std(var_: f32) -> f32 {
    return 1.0 / sqrt(var_ + EPS);
}

@group(0) @binding(1) var<storage, read> st_x: array<f32>;
@group(0) @binding(2) var<storage, read_write> st_stats: array<f32>;

@compute @workgroup_size(WG)
fn stats(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let c = wid.x + wid.y * nwg.x;
    // Uniform per workgroup: the barriers below stay in uniform control flow.
    if (c >= p.channels) { return; }
    let count = p.batch * p.plane;
    var s = 0.0;
    var w = walk_from(lid);
    for (var k = lid; k < count; k += WG) {
        s += st_x[walk_index(c, w)];
        w = walk_next(w);
    }
    part_a[lid] = s;
    part_b[lid] = 0.0;
    tree(lid);
    let mean = part_a[0] / f32(count);
    workgroupBarrier();
    var q = 0.0;
    w = walk_from(lid);
    for (var k = lid; k < count; k += WG) {
        let d = st_x[walk_index(c, w)] - mean;
        q = fma(d, d, q);
        w = walk_next(w);
    }
    part_a[lid] = q;
    tree(lid);
    if (lid == 0u) {
        st_stats[c] = mean;
        st_stats[p.channels + c] = part_a[0] / f32(count);
    }
}

// The element-wise passes give each invocation PER consecutive values of one
// (n, c) plane, so that the per-channel values are loaded once per PER
// elements, not once per element: on lavapipe every storage load whose
// address differs per lane costs a loop over the lanes, and the per-channel
// loads were most of these kernels' loads.
const PER: u32 = 8u;

struct Run { base: u32, c: u32, first: u32, last: u32, live: bool }

fn run_of(t: u32) -> Run {
    let chunks = (p.plane + PER - 1u) / PER;
    let nc = t / chunks;
    let first = (t % chunks) * PER;
    return Run(nc * p.plane, nc % p.channels, first, min(first + PER, p.plane), t < p.batch * p.channels * chunks);
}

// z = gamma (x - mean) / sqrt(var + eps) + beta, then the activation.
@group(0) @binding(1) var<storage, read> nf_x: array<f32>;
@group(0) @binding(2) var<storage, read> nf_gamma: array<f32>;
@group(0) @binding(3) var<storage, read> nf_beta: array<f32>;
@group(0) @binding(4) var<storage, read> nf_stats: array<f32>;
@group(0) @binding(5) var<storage, read_write> nf_y: array<f32>;

@compute @workgroup_size(WG)
fn normalise(@builtin(global_invocation_id) gid: vec3<u32>) {
    let r = run_of(gid.x + gid.y * p.row_threads);
    if (!r.live) { return; }
    let gamma = nf_gamma[r.c];
    let mean = nf_stats[r.c];
    let inv = inv_std(nf_stats[p.channels + r.c]);
    let beta = nf_beta[r.c];
    for (var q = r.first; q < r.last; q++) {
        let i = r.base + q;
        var z = gamma * (nf_x[i] - mean) * inv + beta;
        if (LEAKY != 0u && z < 0.0) { z = SLOPE * z; }
        nf_y[i] = z;
    }
}

fn dz_of(y: f32, dy: f32) -> f32 {
    if (LEAKY != 0u && y < 0.0) { return SLOPE * dy; }
    return dy;
}

// Per channel: sum dz and sum dz * xhat (= dbeta and dgamma).
@group(0) @binding(1) var<storage, read> br_x: array<f32>;
@group(0) @binding(2) var<storage, read> br_y: array<f32>;
@group(0) @binding(3) var<storage, read> br_dy: array<f32>;
@group(0) @binding(4) var<storage, read> br_stats: array<f32>;
@group(0) @binding(5) var<storage, read_write> br_gsum: array<f32>;
@group(0) @binding(6) var<storage, read_write> br_dgamma: array<f32>;
@group(0) @binding(7) var<storage, read_write> br_dbeta: array<f32>;

@compute @workgroup_size(WG)
fn backward_reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let c = wid.x + wid.y * nwg.x;
    if (c >= p.channels) { return; }
    let count = p.batch * p.plane;
    let mean = br_stats[c];
    let inv = inv_std(br_stats[p.channels + c]);
    var sd = 0.0;
    var sdx = 0.0;
    var w = walk_from(lid);
    for (var k = lid; k < count; k += WG) {
        let i = walk_index(c, w);
        let dz = dz_of(br_y[i], br_dy[i]);
        sd += dz;
        sdx = fma(dz, (br_x[i] - mean) * inv, sdx);
        w = walk_next(w);
    }
    part_a[lid] = sd;
    part_b[lid] = sdx;
    tree(lid);
    if (lid == 0u) {
        br_gsum[c] = part_a[0];
        br_gsum[p.channels + c] = part_b[0];
        br_dbeta[c] = part_a[0];
        br_dgamma[c] = part_b[0];
    }
}

// dx = gamma / sqrt(var + eps) * (dz - mean(dz) - xhat * mean(dz xhat)):
// the gradient through the batch mean and variance as well as x itself.
@group(0) @binding(1) var<storage, read> bd_x: array<f32>;
@group(0) @binding(2) var<storage, read> bd_y: array<f32>;
@group(0) @binding(3) var<storage, read> bd_dy: array<f32>;
@group(0) @binding(4) var<storage, read> bd_gamma: array<f32>;
@group(0) @binding(5) var<storage, read> bd_stats: array<f32>;
@group(0) @binding(6) var<storage, read> bd_gsum: array<f32>;
@group(0) @binding(7) var<storage, read_write> bd_dx: array<f32>;

@compute @workgroup_size(WG)
fn backward_data(@builtin(global_invocation_id) gid: vec3<u32>) {
    let r = run_of(gid.x + gid.y * p.row_threads);
    if (!r.live) { return; }
    let inv = inv_std(bd_stats[p.channels + r.c]);
    let m = f32(p.batch * p.plane);
    let mean = bd_stats[r.c];
    let gamma = bd_gamma[r.c];
    let mean_dz = bd_gsum[r.c] / m;
    let mean_dz_xhat = bd_gsum[p.channels + r.c] / m;
    for (var q = r.first; q < r.last; q++) {
        let i = r.base + q;
        let xhat = (bd_x[i] - mean) * inv;
        let dz = dz_of(bd_y[i], bd_dy[i]);
        bd_dx[i] = gamma * inv * (dz - mean_dz - xhat * mean_dz_xhat);
    }
}

// PyTorch's running update: r = (1 - momentum) r + momentum * batch, the
// variance unbiased (times count / (count - 1)). running: [2, C] like stats.
// It follows the optimizer's update and, like it, changes nothing on a step
// the optimizer skipped (its scalar SKIPPED set: a non-finite gradient).
@group(0) @binding(1) var<storage, read> ru_stats: array<f32>;
@group(0) @binding(2) var<storage, read_write> ru_running: array<f32>;
@group(0) @binding(3) var<storage, read> ru_optimizer: array<f32>;
override SKIPPED: u32;

@compute @workgroup_size(64)
fn running_update(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    if (c >= p.channels || ru_optimizer[SKIPPED] != 0.0) { return; }
    let m = p.momentum;
    ru_running[c] = (1.0 - m) * ru_running[c] + m * ru_stats[c];
    let v = p.channels + c;
    ru_running[v] = (1.0 - m) * ru_running[v] + m * (ru_stats[v] * p.unbias);
}
