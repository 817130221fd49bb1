// Parameter updates, PER consecutive elements per invocation, reading the
// per-step scalars written by `begin_step` (optim_step.wgsl): [1] lr, [2]
// clip scale, [4]/[5] Adam bias corrections, [6] skip (a non-finite
// gradient: nothing changes). The scalars are loaded once per PER elements:
// on lavapipe a storage load costs the same whether or not every lane reads
// the same address, and one per element made them over half the loads.
// The gradient is scaled by the clip scale first; weight decay is L2 (added to the gradient, as torch.optim.Adam/SGD)
// or, with DECOUPLED, AdamW's `p -= lr * wd * p`.

struct Params {
    n: u32,
    row_threads: u32,
    weight_decay: f32,
    beta1: f32,       // Adam; SGD: momentum
    beta2: f32,
    eps: f32,
    _p0: u32, _p1: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> param: array<f32>;
@group(0) @binding(2) var<storage, read> grad: array<f32>;
@group(0) @binding(3) var<storage, read> scalars: array<f32>;
@group(0) @binding(4) var<storage, read_write> slot0: array<f32>;  // Adam m; SGD momentum buffer
@group(0) @binding(5) var<storage, read_write> slot1: array<f32>;  // Adam v (SGD binds only 1..4)

override WG: u32 = 256u;
override DECOUPLED: bool = false;
// Elements per invocation (ops::optim::PER_INVOCATION).
const PER: u32 = 8u;

// The parameter and its clipped gradient after weight decay: decoupled
// (AdamW-style, applied to the parameter) or L2 (added to the gradient).
fn decayed(i: u32, lr: f32, clip: f32) -> vec2<f32> {
    var p = param[i];
    var g = grad[i] * clip;
    if (DECOUPLED) {
        p = p - lr * params.weight_decay * p;
    } else {
        g = g + params.weight_decay * p;
    }
    return vec2<f32>(p, g);
}

@compute @workgroup_size(WG)
fn adam(@builtin(global_invocation_id) gid: vec3<u32>) {
    let first = (gid.x + gid.y * params.row_threads) * PER;
    if (first >= params.n || scalars[6] != 0.0) { return; }
    let lr = scalars[1];
    let clip = scalars[2];
    let c1 = scalars[4];
    let c2 = scalars[5];
    for (var i = first; i < min(first + PER, params.n); i++) {
        let pg = decayed(i, lr, clip);
        let p = pg.x;
        let g = pg.y;
        let m = params.beta1 * slot0[i] + (1.0 - params.beta1) * g;
        let v = params.beta2 * slot1[i] + (1.0 - params.beta2) * g * g;
        slot0[i] = m;
        slot1[i] = v;
        let m_hat = m / c1;
        let v_hat = v / c2;
        param[i] = p - lr * m_hat / (sqrt(v_hat) + params.eps);
    }
}

@compute @workgroup_size(WG)
fn sgd_momentum(@builtin(global_invocation_id) gid: vec3<u32>) {
    let first = (gid.x + gid.y * params.row_threads) * PER;
    if (first >= params.n || scalars[6] != 0.0) { return; }
    let lr = scalars[1];
    let clip = scalars[2];
    for (var i = first; i < min(first + PER, params.n); i++) {
        let pg = decayed(i, lr, clip);
        let p = pg.x;
        let g = pg.y;
        // torch.optim.SGD without dampening: the buffer starts at zero, so its first value is g.
        let b = params.beta1 * slot0[i] + g;
        slot0[i] = b;
        param[i] = p - lr * b;
    }
}
