// Plain SGD step: param -= lr * grad. The learning rate lives in a
// one-element buffer so that a schedule can change it without re-recording.

struct Params { n: u32, row_threads: u32, _p0: u32, _p1: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read_write> param: array<f32>;
@group(0) @binding(2) var<storage, read> grad: array<f32>;
@group(0) @binding(3) var<storage, read> lr: array<f32>;

override WG: u32 = 256u;

@compute @workgroup_size(WG)
fn sgd(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i < p.n) { param[i] = param[i] - lr[0] * grad[i]; }
}
