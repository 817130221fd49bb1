// The fixed output layer of standardised targets, on rows of 12 outputs
// [z (6), s_z (6)]: xi = mean + std * z, s = s_z + 2 ln(std), so that the
// losses see the spec's pose and log-variances. mean and std are data, not
// trained: the backward reaches only the raw outputs.

struct Params { n: u32, row_threads: u32, _p0: u32, _p1: u32 }

@group(0) @binding(0) var<uniform> p: Params;

@group(0) @binding(1) var<storage, read> f_raw: array<f32>;
@group(0) @binding(2) var<storage, read> f_mean: array<f32>;
@group(0) @binding(3) var<storage, read> f_std: array<f32>;
@group(0) @binding(4) var<storage, read_write> f_out: array<f32>;

@compute @workgroup_size(256)
fn destandardise(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.n) { return; }
    let j = i % 12u;
    if (j < 6u) {
        f_out[i] = f_mean[j] + f_std[j] * f_raw[i];
    } else {
        f_out[i] = f_raw[i] + 2.0 * log(f_std[j - 6u]);
    }
}

@group(0) @binding(1) var<storage, read> b_grad: array<f32>;
@group(0) @binding(2) var<storage, read> b_std: array<f32>;
@group(0) @binding(3) var<storage, read_write> b_raw: array<f32>;

@compute @workgroup_size(256)
fn destandardise_backward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * p.row_threads;
    if (i >= p.n) { return; }
    let j = i % 12u;
    if (j < 6u) { b_raw[i] = b_std[j] * b_grad[i]; } else { b_raw[i] = b_grad[i]; }
}
