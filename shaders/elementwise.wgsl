// Elementwise ops, forward and backward, one invocation per element over a
// 1-D index split into a 2-D grid (index = x + y * row_threads).
// Three binding layouts: unary (x -> out), binary (x, y -> out), fill (out).

struct Params { n: u32, row_threads: u32, alpha: f32, _pad: u32 }

@group(0) @binding(0) var<uniform> p: Params;

@group(0) @binding(1) var<storage, read> ux: array<f32>;
@group(0) @binding(2) var<storage, read_write> uout: array<f32>;

@group(0) @binding(1) var<storage, read> bx: array<f32>;
@group(0) @binding(2) var<storage, read> by: array<f32>;
@group(0) @binding(3) var<storage, read_write> bout: array<f32>;

@group(0) @binding(1) var<storage, read_write> fout: array<f32>;

override WG: u32 = 256u;

fn index(gid: vec3<u32>) -> u32 {
    return gid.x + gid.y * p.row_threads;
}

// Written with exp of a non-positive argument so that large |v| gives +-1,
// never inf/inf.
fn stable_tanh(v: f32) -> f32 {
    let e = exp(-2.0 * abs(v));
    return sign(v) * (1.0 - e) / (1.0 + e);
}

fn stable_sigmoid(v: f32) -> f32 {
    let e = exp(-abs(v));
    if (v >= 0.0) { return 1.0 / (1.0 + e); }
    return e / (1.0 + e);
}

// out = alpha * x
@compute @workgroup_size(WG)
fn scale(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { uout[i] = p.alpha * ux[i]; }
}

// out += alpha * x (gradient accumulation)
@compute @workgroup_size(WG)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { uout[i] = fma(p.alpha, ux[i], uout[i]); }
}

// out = x > 0 ? x : alpha * x
@compute @workgroup_size(WG)
fn leaky_relu(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) {
        let v = ux[i];
        uout[i] = select(p.alpha * v, v, v > 0.0);
    }
}

@compute @workgroup_size(WG)
fn tanh_fwd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { uout[i] = stable_tanh(ux[i]); }
}

@compute @workgroup_size(WG)
fn sigmoid_fwd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { uout[i] = stable_sigmoid(ux[i]); }
}

// out = x + alpha * y
@compute @workgroup_size(WG)
fn add(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { bout[i] = fma(p.alpha, by[i], bx[i]); }
}

// x = forward input or output (same sign), y = grad of output:
// out = y * (x < 0 ? alpha : 1); at 0 the slope is 1, as in conv2d.
@compute @workgroup_size(WG)
fn leaky_relu_bwd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { bout[i] = select(by[i], p.alpha * by[i], bx[i] < 0.0); }
}

// x = forward output t, y = grad of output: out = y * (1 - t^2)
@compute @workgroup_size(WG)
fn tanh_bwd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) {
        let t = bx[i];
        bout[i] = by[i] * (1.0 - t * t);
    }
}

// x = forward output s, y = grad of output: out = y * s * (1 - s)
@compute @workgroup_size(WG)
fn sigmoid_bwd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) {
        let s = bx[i];
        bout[i] = by[i] * s * (1.0 - s);
    }
}

// out = alpha
@compute @workgroup_size(WG)
fn fill(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { fout[i] = p.alpha; }
}

// out = alpha * x[0]: the backward of sum and mean (x = the scalar gradient).
@compute @workgroup_size(WG)
fn broadcast_scalar(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { uout[i] = p.alpha * ux[0]; }
}

// out = alpha * y[0] * x: the backward of the sum of squares (alpha = 2).
@compute @workgroup_size(WG)
fn scale_by_scalar(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = index(gid);
    if (i < p.n) { bout[i] = p.alpha * by[0] * bx[i]; }
}
