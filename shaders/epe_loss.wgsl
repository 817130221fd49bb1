// Weighted endpoint error of a two-channel flow, pred and target
// [N, 2, plane], weight [N, plane] (the host writes valid / count, so the
// sum of the terms is the mean over valid pixels):
//   term = weight * sqrt((u - u_gt)^2 + (v - v_gt)^2 + eps).
// eps keeps the gradient finite where the error is zero. Pixels of weight
// zero give exactly zero (and a zero gradient), whatever their target holds.

struct Params { pixels: u32, row_threads: u32, plane: u32, eps: f32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> pred: array<f32>;
@group(0) @binding(2) var<storage, read> truth: array<f32>;
@group(0) @binding(3) var<storage, read> weight: array<f32>;
// epe_terms: the per-pixel terms [N * plane].
@group(0) @binding(4) var<storage, read_write> terms: array<f32>;
// epe_grad: the loss gradient (one value) and d loss / d pred [N, 2, plane].
@group(0) @binding(4) var<storage, read> dloss: array<f32>;
@group(0) @binding(5) var<storage, read_write> dpred: array<f32>;

override WG: u32 = 256u;

fn u_index(i: u32) -> u32 {
    let n = i / p.plane;
    return (2u * n) * p.plane + (i - n * p.plane);
}

@compute @workgroup_size(WG)
fn epe_terms(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.pixels) { return; }
    let iu = u_index(i);
    let iv = iu + p.plane;
    let du = pred[iu] - truth[iu];
    let dv = pred[iv] - truth[iv];
    let w = weight[i];
    terms[i] = select(0.0, w * sqrt(du * du + dv * dv + p.eps), w != 0.0);
}

@compute @workgroup_size(WG)
fn epe_grad(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.pixels) { return; }
    let iu = u_index(i);
    let iv = iu + p.plane;
    let du = pred[iu] - truth[iu];
    let dv = pred[iv] - truth[iv];
    let w = weight[i];
    let s = dloss[0] * w / sqrt(du * du + dv * dv + p.eps);
    // Selected after the products: an invalid pixel's target may be NaN.
    dpred[iu] = select(0.0, s * du, w != 0.0);
    dpred[iv] = select(0.0, s * dv, w != 0.0);
}
