// requires: se3.wgsl se3_compound.wgsl
// The streaming pose + covariance update of inference, one invocation per
// problem, on top of shaders/se3.wgsl and se3_compound.wgsl:
// P_i = P_{i-1} exp(xi_i^), Sigma_i = compound(Sigma_{i-1}, diag(exp s_i), P_{i-1}).
// Poses are 4x4 row-major, covariances 6x6 row-major, outputs [xi (6), s (6)].

struct Params { n: u32, row_threads: u32, _p0: u32, _p1: u32 }

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> in_a: array<f32>;
@group(0) @binding(2) var<storage, read> in_b: array<f32>;
@group(0) @binding(3) var<storage, read> in_c: array<f32>;
@group(0) @binding(4) var<storage, read_write> out_a: array<f32>;
@group(0) @binding(5) var<storage, read_write> out_b: array<f32>;

override WG: u32 = 64u;

fn read_pose(o: u32) -> Pose {
    let r = mat3x3<f32>(
        vec3<f32>(in_a[o], in_a[o + 4u], in_a[o + 8u]),
        vec3<f32>(in_a[o + 1u], in_a[o + 5u], in_a[o + 9u]),
        vec3<f32>(in_a[o + 2u], in_a[o + 6u], in_a[o + 10u]));
    return Pose(r, vec3<f32>(in_a[o + 3u], in_a[o + 7u], in_a[o + 11u]));
}

fn write_pose(o: u32, p: Pose) {
    for (var r = 0u; r < 3u; r++) {
        for (var c = 0u; c < 3u; c++) { out_a[o + r * 4u + c] = p.r[c][r]; }
        out_a[o + r * 4u + 3u] = p.t[r];
        out_a[o + 12u + r] = 0.0;
    }
    out_a[o + 15u] = 1.0;
}

fn read_v6(o: u32) -> V6 {
    return V6(vec3<f32>(in_c[o], in_c[o + 1u], in_c[o + 2u]), vec3<f32>(in_c[o + 3u], in_c[o + 4u], in_c[o + 5u]));
}

// in_a: poses [N, 4, 4]; in_b: covariances [N, 6, 6]; in_c: outputs [N, 12];
// out_a: poses [N, 4, 4]; out_b: covariances [N, 6, 6].
@compute @workgroup_size(WG)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row_threads;
    if (i >= params.n) { return; }
    let p = read_pose(i * 16u);
    var s = m6_zero();
    for (var r = 0u; r < 3u; r++) {
        for (var c = 0u; c < 3u; c++) {
            let o = i * 36u;
            s.rr[c][r] = in_b[o + r * 6u + c];
            s.rp[c][r] = in_b[o + r * 6u + c + 3u];
            s.pr[c][r] = in_b[o + (r + 3u) * 6u + c];
            s.pp[c][r] = in_b[o + (r + 3u) * 6u + c + 3u];
        }
    }
    let xi = read_v6(i * 12u);
    let sv = read_v6(i * 12u + 6u);
    let sigma = compound(s, m6_diag(V6(exp(sv.r), exp(sv.p))), p);
    write_pose(i * 16u, pose_mul(p, se3_exp(xi)));
    for (var r = 0u; r < 6u; r++) {
        for (var c = 0u; c < 6u; c++) { out_b[i * 36u + r * 6u + c] = m6_get(sigma, r, c); }
    }
}
