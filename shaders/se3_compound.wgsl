// requires: se3.wgsl
// 4th-order SE(3) covariance compounding and its reverse mode, in f32.
// Mirrors src/lie/compound.rs (forward) and src/reference/compound_backward.rs
// (backward) function for function. Needs shaders/se3.wgsl before it.

// <<A>> = -tr(A) I + A.
fn dbl(a: mat3x3<f32>) -> mat3x3<f32> { return a - eye3() * trace3(a); }

// <<A, B>> = <<A>> <<B>> + <<B A>>.
fn dbl2(a: mat3x3<f32>, b: mat3x3<f32>) -> mat3x3<f32> { return dbl(a) * dbl(b) + dbl(b * a); }

fn a_matrix(s: M6) -> M6 {
    let pp = dbl(s.pp);
    return M6(pp, dbl(s.rp + transpose(s.rp)), zero3(), pp);
}

fn b_matrix(s1: M6, s2: M6) -> M6 {
    let brr = dbl2(s1.pp, s2.rr) + dbl2(transpose(s1.rp), s2.rp) + dbl2(s1.rp, transpose(s2.rp)) + dbl2(s1.rr, s2.pp);
    let brp = dbl2(s1.pp, transpose(s2.rp)) + dbl2(transpose(s1.rp), s2.pp);
    let bpp = dbl2(s1.pp, s2.pp);
    return M6(brr, brp, transpose(brp), bpp);
}

// Covariance of T1 T2 given Sigma1 and S2 = Ad(T1bar) Sigma2 Ad(T1bar)^T.
fn compound_moved(s1: M6, s2: M6) -> M6 {
    let a1 = a_matrix(s1);
    let a2 = a_matrix(s2);
    let lin = m6_add(s1, s2);
    let quad = m6_add(m6_add(m6_mul(a1, s2), m6_mul(s2, m6_t(a1))), m6_add(m6_mul(a2, s1), m6_mul(s1, m6_t(a2))));
    return m6_add(m6_add(lin, m6_scale(quad, 1.0 / 12.0)), m6_scale(b_matrix(s1, s2), 0.25));
}

fn move_covariance(sigma2: M6, t1bar: Pose) -> M6 {
    let ad = adjoint(t1bar);
    return m6_mul(m6_mul(ad, sigma2), m6_t(ad));
}

fn compound(sigma1: M6, sigma2: M6, t1bar: Pose) -> M6 {
    return compound_moved(sigma1, move_covariance(sigma2, t1bar));
}

// g with <M, a^> = g . a.
fn hat_adjoint(m: mat3x3<f32>) -> vec3<f32> { return 2.0 * vee(m); }

// g with <M, d^curly> = g . d.
fn curly_wedge_adjoint(m: M6) -> V6 { return V6(hat_adjoint(m.rp), hat_adjoint(m.rr) + hat_adjoint(m.pp)); }

struct Grad2 { x: mat3x3<f32>, y: mat3x3<f32> }

// Gradients of <G, <<X, Y>>> w.r.t. X and Y.
fn dbl2_backward(x: mat3x3<f32>, y: mat3x3<f32>, g: mat3x3<f32>) -> Grad2 {
    let dg = dbl(g);
    return Grad2(dbl(g * transpose(dbl(y))) + transpose(y) * dg, dbl(transpose(dbl(x)) * g) + dg * transpose(x));
}

// Gradient of <gA, A(S)> w.r.t. S.
fn a_matrix_backward(ga: M6) -> M6 {
    let x = dbl(ga.rp);
    return M6(zero3(), x + transpose(x), zero3(), dbl(ga.rr) + dbl(ga.pp));
}

struct GradPair { g1: M6, g2: M6 }

fn b_matrix_backward(s1: M6, s2: M6, gb: M6) -> GradPair {
    let g_rr = gb.rr;
    let g_rp = gb.rp + transpose(gb.pr);
    let g_pp = gb.pp;
    var g1rr = zero3(); var g1rp = zero3(); var g1pp = zero3();
    var g2rr = zero3(); var g2rp = zero3(); var g2pp = zero3();
    var d = dbl2_backward(s1.pp, s2.rr, g_rr);
    g1pp += d.x; g2rr += d.y;
    d = dbl2_backward(transpose(s1.rp), s2.rp, g_rr);
    g1rp += transpose(d.x); g2rp += d.y;
    d = dbl2_backward(s1.rp, transpose(s2.rp), g_rr);
    g1rp += d.x; g2rp += transpose(d.y);
    d = dbl2_backward(s1.rr, s2.pp, g_rr);
    g1rr += d.x; g2pp += d.y;
    d = dbl2_backward(s1.pp, transpose(s2.rp), g_rp);
    g1pp += d.x; g2rp += transpose(d.y);
    d = dbl2_backward(transpose(s1.rp), s2.pp, g_rp);
    g1rp += transpose(d.x); g2pp += d.y;
    d = dbl2_backward(s1.pp, s2.pp, g_pp);
    g1pp += d.x; g2pp += d.y;
    return GradPair(M6(g1rr, g1rp, zero3(), g1pp), M6(g2rr, g2rp, zero3(), g2pp));
}

fn compound_moved_backward(s1: M6, s2: M6, g: M6) -> GradPair {
    let h = m6_scale(g, 1.0 / 12.0);
    let ht = m6_t(h);
    let a1 = a_matrix(s1);
    let a2 = a_matrix(s2);
    let ga1 = m6_add(m6_mul(h, m6_t(s2)), m6_mul(ht, s2));
    let ga2 = m6_add(m6_mul(h, m6_t(s1)), m6_mul(ht, s1));
    var g1 = m6_add(g, m6_add(m6_mul(m6_t(a2), h), m6_mul(h, a2)));
    var g2 = m6_add(g, m6_add(m6_mul(m6_t(a1), h), m6_mul(h, a1)));
    g1 = m6_add(g1, a_matrix_backward(ga1));
    g2 = m6_add(g2, a_matrix_backward(ga2));
    let gb = b_matrix_backward(s1, s2, m6_scale(g, 0.25));
    return GradPair(m6_add(g1, gb.g1), m6_add(g2, gb.g2));
}

struct CompoundGrad { g1: M6, g2: M6, gt: V6 }

// Gradients through compound(sigma1, sigma2, t1bar): w.r.t. sigma1, sigma2 and
// the left perturbation of t1bar (Ad(exp(d^) T) ~ (I + d^curly) Ad(T)).
fn compound_backward(sigma1: M6, sigma2: M6, t1bar: Pose, g: M6) -> CompoundGrad {
    let ad = adjoint(t1bar);
    let s2 = m6_mul(m6_mul(ad, sigma2), m6_t(ad));
    let gp = compound_moved_backward(sigma1, s2, g);
    let g_sigma2 = m6_mul(m6_mul(m6_t(ad), gp.g2), ad);
    let m = m6_add(m6_mul(gp.g2, s2), m6_mul(m6_t(gp.g2), s2));
    return CompoundGrad(gp.g1, g_sigma2, curly_wedge_adjoint(m));
}
