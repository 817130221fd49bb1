// requires: se3.wgsl
// exp of tangent vectors (as 4x4 row-major poses) and log of those poses, one
// invocation per vector, on top of shaders/se3.wgsl: checks the f32 exp/log
// helpers of the loss kernels against src/lie, near 0 and pi included.

struct Params { n: u32, row_threads: u32, _p0: u32, _p1: u32 }

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> tangents: array<f32>;
@group(0) @binding(2) var<storage, read_write> poses: array<f32>;
@group(0) @binding(3) var<storage, read_write> logs: array<f32>;

override WG: u32 = 64u;

@compute @workgroup_size(WG)
fn exp_log(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row_threads;
    if (i >= params.n) { return; }
    let o = i * 6u;
    let xi = V6(vec3<f32>(tangents[o], tangents[o + 1u], tangents[o + 2u]), vec3<f32>(tangents[o + 3u], tangents[o + 4u], tangents[o + 5u]));
    let t = se3_exp(xi);
    for (var r = 0u; r < 3u; r++) {
        for (var c = 0u; c < 3u; c++) { poses[i * 16u + r * 4u + c] = t.r[c][r]; }
        poses[i * 16u + r * 4u + 3u] = t.t[r];
        poses[i * 16u + 12u + r] = 0.0;
    }
    poses[i * 16u + 15u] = 1.0;
    let back = se3_log(t);
    for (var k = 0u; k < 6u; k++) { logs[o + k] = v6_get(back, k); }
}
