// requires: se3.wgsl se3_compound.wgsl
// The training losses mse / nll / mse-composed / uvo and their gradient with
// respect to the network outputs [B, L, 12] = [xi (6), s (6)] per step.
// Needs shaders/se3.wgsl and shaders/se3_compound.wgsl before it. Mirrors
// src/reference/losses.rs step for step (window order, non-PD policy).
//
// Three entry points, deterministic (no atomics, fixed summation order):
// - terms: one invocation per (batch element, term); a term is a single step
//   (index < L) or a composed window (by length 2..W, then by start). Writes
//   the term's value, its non-PD flag and its gradient slab [slab_w, 12].
// - reduce_grad: one invocation per output entry (b, i, c): sums the slabs of
//   every term that contains step i, in term order, times the mean's weight.
// - reduce_scalars: one workgroup; loss, l_inc, l_comp, non-PD counts.

const MAX_WINDOW: u32 = 8u;
// Mirrors src/reference/cholesky.rs.
const PD_REL_EPS: f32 = 1e-6;
const JITTER_START: f32 = 1e-6;
const JITTER_TRIES: u32 = 8u;
const F32_BIG: f32 = 3.0e38;

// 0 mse, 1 nll, 2 mse-composed, 3 uvo.
override KIND: u32 = 3u;
override WG: u32 = 64u;

struct Params {
    batch: u32,
    steps: u32,
    window: u32,
    n_terms: u32,
    slab_w: u32,
    row_threads: u32,
    _pad0: u32,
    _pad1: u32,
    // Per-axis weights of the squared losses (xyz used).
    weight_rho: vec4<f32>,
    weight_phi: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> outputs: array<f32>;
@group(0) @binding(2) var<storage, read> gt_rel: array<f32>;
@group(0) @binding(3) var<storage, read_write> values: array<f32>;
@group(0) @binding(4) var<storage, read_write> flags: array<u32>;
@group(0) @binding(5) var<storage, read_write> slab: array<f32>;

fn is_nll() -> bool { return KIND == 1u || KIND == 3u; }

fn load_xi(b: u32, i: u32) -> V6 {
    let o = (b * params.steps + i) * 12u;
    return V6(vec3<f32>(outputs[o], outputs[o + 1u], outputs[o + 2u]), vec3<f32>(outputs[o + 3u], outputs[o + 4u], outputs[o + 5u]));
}

fn load_s(b: u32, i: u32) -> V6 {
    let o = (b * params.steps + i) * 12u + 6u;
    return V6(vec3<f32>(outputs[o], outputs[o + 1u], outputs[o + 2u]), vec3<f32>(outputs[o + 3u], outputs[o + 4u], outputs[o + 5u]));
}

// A 4x4 row-major relative pose.
fn load_gt(b: u32, i: u32) -> Pose {
    let o = (b * params.steps + i) * 16u;
    let r = mat3x3<f32>(
        vec3<f32>(gt_rel[o], gt_rel[o + 4u], gt_rel[o + 8u]),
        vec3<f32>(gt_rel[o + 1u], gt_rel[o + 5u], gt_rel[o + 9u]),
        vec3<f32>(gt_rel[o + 2u], gt_rel[o + 6u], gt_rel[o + 10u]));
    return Pose(r, vec3<f32>(gt_rel[o + 3u], gt_rel[o + 7u], gt_rel[o + 11u]));
}

fn v6_exp(v: V6) -> V6 { return V6(exp(v.r), exp(v.p)); }
fn v6_mul(a: V6, b: V6) -> V6 { return V6(a.r * b.r, a.p * b.p); }

// Value and gradient of sum_i w_i e_i^2.
struct Square { value: f32, grad: V6 }
fn weighted_square(e: V6) -> Square {
    let wr = params.weight_rho.xyz;
    let wp = params.weight_phi.xyz;
    return Square(dot(wr * e.r, e.r) + dot(wp * e.p, e.p), V6(2.0 * wr * e.r, 2.0 * wp * e.p));
}

fn write_slab(base: u32, j: u32, g_xi: V6, g_s: V6) {
    let o = (base + j) * 12u;
    slab[o] = g_xi.r.x; slab[o + 1u] = g_xi.r.y; slab[o + 2u] = g_xi.r.z;
    slab[o + 3u] = g_xi.p.x; slab[o + 4u] = g_xi.p.y; slab[o + 5u] = g_xi.p.z;
    slab[o + 6u] = g_s.r.x; slab[o + 7u] = g_s.r.y; slab[o + 8u] = g_s.r.z;
    slab[o + 9u] = g_s.p.x; slab[o + 10u] = g_s.p.y; slab[o + 11u] = g_s.p.z;
}

fn m6_to_array(m: M6, a: ptr<function, array<f32, 36>>) {
    for (var i = 0u; i < 6u; i++) {
        for (var j = 0u; j < 6u; j++) { (*a)[i * 6u + j] = m6_get(m, i, j); }
    }
}

fn m6_from_array(a: ptr<function, array<f32, 36>>) -> M6 {
    var m = m6_zero();
    for (var r = 0u; r < 3u; r++) {
        for (var c = 0u; c < 3u; c++) {
            m.rr[c][r] = (*a)[r * 6u + c];
            m.rp[c][r] = (*a)[r * 6u + c + 3u];
            m.pr[c][r] = (*a)[(r + 3u) * 6u + c];
            m.pp[c][r] = (*a)[(r + 3u) * 6u + c + 3u];
        }
    }
    return m;
}

// Cholesky with the relative pivot test; false when it fails.
fn cholesky_strict(a: ptr<function, array<f32, 36>>, l: ptr<function, array<f32, 36>>) -> bool {
    for (var z = 0u; z < 36u; z++) { (*l)[z] = 0.0; }
    for (var j = 0u; j < 6u; j++) {
        var d = (*a)[j * 6u + j];
        for (var k = 0u; k < j; k++) { d -= (*l)[j * 6u + k] * (*l)[j * 6u + k]; }
        // Written so that NaN fails too.
        if (!(d > PD_REL_EPS * (*a)[j * 6u + j]) || !(d < F32_BIG)) { return false; }
        let ljj = sqrt(d);
        (*l)[j * 6u + j] = ljj;
        for (var i = j + 1u; i < 6u; i++) {
            var s = (*a)[i * 6u + j];
            for (var k = 0u; k < j; k++) { s -= (*l)[i * 6u + k] * (*l)[j * 6u + k]; }
            (*l)[i * 6u + j] = s / ljj;
        }
    }
    return true;
}

// L L^T x = b in place.
fn cholesky_solve(l: ptr<function, array<f32, 36>>, x: ptr<function, array<f32, 6>>) {
    for (var i = 0u; i < 6u; i++) {
        var s = (*x)[i];
        for (var k = 0u; k < i; k++) { s -= (*l)[i * 6u + k] * (*x)[k]; }
        (*x)[i] = s / (*l)[i * 6u + i];
    }
    for (var ii = 0u; ii < 6u; ii++) {
        let i = 5u - ii;
        var s = (*x)[i];
        for (var k = i + 1u; k < 6u; k++) { s -= (*l)[k * 6u + i] * (*x)[k]; }
        (*x)[i] = s / (*l)[i * 6u + i];
    }
}

struct Nll { value: f32, g_r: V6, g_sigma: M6, flag: u32 }

// r^T Sigma^-1 r + log|Sigma| by Cholesky, with the jitter policy; flag 0 PD,
// 1 jittered, 2 failed (value NaN, no gradient).
fn nll_full(sigma: M6, r: V6) -> Nll {
    var a: array<f32, 36>;
    var l: array<f32, 36>;
    m6_to_array(sigma, &a);
    var bad = false;
    for (var i = 0u; i < 6u; i++) {
        let d = a[i * 6u + i];
        if (!(d > 0.0) || !(d < F32_BIG)) { bad = true; }
    }
    var eps = 0.0;
    var ok = false;
    if (!bad) {
        ok = cholesky_strict(&a, &l);
        var jitter = JITTER_START;
        for (var t = 0u; t < JITTER_TRIES && !ok; t++) {
            var aj = a;
            for (var i = 0u; i < 6u; i++) { aj[i * 6u + i] *= 1.0 + jitter; }
            ok = cholesky_strict(&aj, &l);
            if (ok) { eps = jitter; }
            jitter *= 10.0;
        }
    }
    if (!ok) {
        return Nll(bitcast<f32>(0x7fc00000u), v6_zero(), m6_zero(), 2u);
    }
    var y: array<f32, 6>;
    for (var i = 0u; i < 6u; i++) { y[i] = v6_get(r, i); }
    cholesky_solve(&l, &y);
    var value = 0.0;
    for (var i = 0u; i < 6u; i++) { value += v6_get(r, i) * y[i] + 2.0 * log(l[i * 6u + i]); }
    // G = Sigma^-1 - y y^T, the inverse column by column through solves.
    var g: array<f32, 36>;
    for (var c = 0u; c < 6u; c++) {
        var e: array<f32, 6>;
        for (var i = 0u; i < 6u; i++) { e[i] = select(0.0, 1.0, i == c); }
        cholesky_solve(&l, &e);
        for (var i = 0u; i < 6u; i++) { g[i * 6u + c] = e[i] - y[i] * y[c]; }
    }
    for (var i = 0u; i < 6u; i++) { g[i * 6u + i] *= 1.0 + eps; }
    let yv = V6(vec3<f32>(y[0], y[1], y[2]), vec3<f32>(y[3], y[4], y[5]));
    return Nll(value, v6_scale(yv, 2.0), m6_from_array(&g), select(0u, 1u, eps > 0.0));
}

fn step_term(b: u32, i: u32, base: u32) -> f32 {
    let xi = load_xi(b, i);
    let gt = load_gt(b, i);
    if (is_nll()) {
        let s = load_s(b, i);
        let r = se3_log(pose_mul(se3_exp(xi), pose_inv(gt)));
        let inv_var = v6_exp(v6_scale(s, -1.0));
        let rr = v6_mul(r, r);
        let value = v6_dot(rr, inv_var) + v6_dot(s, V6(vec3<f32>(1.0), vec3<f32>(1.0)));
        let g_r = v6_scale(v6_mul(r, inv_var), 2.0);
        let g_s = v6_sub(V6(vec3<f32>(1.0), vec3<f32>(1.0)), v6_mul(rr, inv_var));
        let g_that = m6_tmulv(se3_left_jacobian_inv(r), g_r);
        write_slab(base, 0u, m6_tmulv(se3_left_jacobian(xi), g_that), g_s);
        return value;
    }
    let sq = weighted_square(v6_sub(xi, se3_log(gt)));
    write_slab(base, 0u, sq.grad, v6_zero());
    return sq.value;
}

struct TermOut { value: f32, flag: u32 }

fn window_term(b: u32, k: u32, w: u32, base: u32) -> TermOut {
    var t_before: array<Pose, MAX_WINDOW>;
    var s_before: array<M6, MAX_WINDOW>;
    var t = se3_exp(load_xi(b, k));
    var sigma = m6_diag(v6_exp(load_s(b, k)));
    var t_gt = load_gt(b, k);
    for (var j = 1u; j < w; j++) {
        t_before[j] = t;
        s_before[j] = sigma;
        if (is_nll()) { sigma = compound(sigma, m6_diag(v6_exp(load_s(b, k + j))), t); }
        t = pose_mul(t, se3_exp(load_xi(b, k + j)));
        t_gt = pose_mul(t_gt, load_gt(b, k + j));
    }
    var value: f32;
    var flag = 0u;
    var g_t: V6;
    var g_sigma = m6_zero();
    if (is_nll()) {
        let r = se3_log(pose_mul(t, pose_inv(t_gt)));
        let n = nll_full(sigma, r);
        if (n.flag == 2u) {
            for (var j = 0u; j < w; j++) { write_slab(base, j, v6_zero(), v6_zero()); }
            return TermOut(n.value, 2u);
        }
        value = n.value;
        flag = n.flag;
        g_sigma = n.g_sigma;
        g_t = m6_tmulv(se3_left_jacobian_inv(r), n.g_r);
    } else {
        let log_t = se3_log(t);
        let sq = weighted_square(v6_sub(log_t, se3_log(t_gt)));
        value = sq.value;
        g_t = m6_tmulv(se3_left_jacobian_inv(log_t), sq.grad);
    }
    // Reverse fold: T_new = T_b That_j, Sigma_new = compound(Sigma_b, Sigma_j, T_b).
    for (var jj = 1u; jj < w; jj++) {
        let j = w - jj;
        let tb = t_before[j];
        let xi_j = load_xi(b, k + j);
        let var_j = v6_exp(load_s(b, k + j));
        let g_that = m6_tmulv(adjoint(tb), g_t);
        var g_s = v6_zero();
        if (is_nll()) {
            let cg = compound_backward(s_before[j], m6_diag(var_j), tb, g_sigma);
            g_s = v6_mul(m6_diagonal(cg.g2), var_j);
            g_sigma = cg.g1;
            g_t = v6_add(g_t, cg.gt);
        }
        write_slab(base, j, m6_tmulv(se3_left_jacobian(xi_j), g_that), g_s);
    }
    let g_s0 = v6_mul(m6_diagonal(g_sigma), v6_exp(load_s(b, k)));
    write_slab(base, 0u, m6_tmulv(se3_left_jacobian(load_xi(b, k)), g_t), g_s0);
    return TermOut(value, flag);
}

@compute @workgroup_size(WG)
fn terms(@builtin(global_invocation_id) gid: vec3<u32>) {
    let idx = gid.x + gid.y * params.row_threads;
    if (idx >= params.batch * params.n_terms) { return; }
    let b = idx / params.n_terms;
    let term = idx % params.n_terms;
    let base = idx * params.slab_w;
    let steps = params.steps;
    if (term < steps) {
        values[idx] = step_term(b, term, base);
        flags[idx] = 0u;
        return;
    }
    var rest = term - steps;
    var w = 2u;
    loop {
        let n = steps - w + 1u;
        if (rest < n) { break; }
        rest -= n;
        w += 1u;
    }
    let out = window_term(b, rest, w, base);
    values[idx] = out.value;
    flags[idx] = out.flag;
}
