// SE(3) in f32 for the loss kernels: tangent order [rho; phi], left
// perturbations (shared/spec/uvo-math.md, "Conventions"). Mirrors src/lie.
// Prepended to shaders/se3_compound.wgsl and shaders/uvo_loss.wgsl (WGSL has
// no includes). WGSL matrices are column-major: m[c][r] is row r, column c.
//
// f32 thresholds: the coefficients that cancel ((t - sin t)/t^3 and the Q
// block's) use their Taylor series below SERIES_ANGLE, where a handful of
// terms is exact to f32 precision; closed forms above.

const SERIES_ANGLE: f32 = 1.0;
const TINY_ANGLE: f32 = 1e-4;

struct Pose { r: mat3x3<f32>, t: vec3<f32> }
struct V6 { r: vec3<f32>, p: vec3<f32> }
// A 6x6 matrix by 3x3 blocks [[rr, rp], [pr, pp]] (r = rho, p = phi).
struct M6 { rr: mat3x3<f32>, rp: mat3x3<f32>, pr: mat3x3<f32>, pp: mat3x3<f32> }

fn eye3() -> mat3x3<f32> { return mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0)); }
fn zero3() -> mat3x3<f32> { return mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0)); }
fn trace3(m: mat3x3<f32>) -> f32 { return m[0][0] + m[1][1] + m[2][2]; }
fn outer3(a: vec3<f32>, b: vec3<f32>) -> mat3x3<f32> { return mat3x3<f32>(a * b.x, a * b.y, a * b.z); }

// a^, with hat(a) * b = cross(a, b).
fn hat(a: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(vec3<f32>(0.0, a.z, -a.y), vec3<f32>(-a.z, 0.0, a.x), vec3<f32>(a.y, -a.x, 0.0));
}

// The antisymmetric part read back as a vector (inverse of hat).
fn vee(m: mat3x3<f32>) -> vec3<f32> {
    return 0.5 * vec3<f32>(m[1][2] - m[2][1], m[2][0] - m[0][2], m[0][1] - m[1][0]);
}

fn v6_zero() -> V6 { return V6(vec3<f32>(0.0), vec3<f32>(0.0)); }
fn v6_add(a: V6, b: V6) -> V6 { return V6(a.r + b.r, a.p + b.p); }
fn v6_sub(a: V6, b: V6) -> V6 { return V6(a.r - b.r, a.p - b.p); }
fn v6_scale(a: V6, s: f32) -> V6 { return V6(a.r * s, a.p * s); }
fn v6_dot(a: V6, b: V6) -> f32 { return dot(a.r, b.r) + dot(a.p, b.p); }
fn v6_get(a: V6, i: u32) -> f32 { if (i < 3u) { return a.r[i]; } return a.p[i - 3u]; }

fn m6_zero() -> M6 { return M6(zero3(), zero3(), zero3(), zero3()); }
fn m6_add(a: M6, b: M6) -> M6 { return M6(a.rr + b.rr, a.rp + b.rp, a.pr + b.pr, a.pp + b.pp); }
fn m6_sub(a: M6, b: M6) -> M6 { return M6(a.rr - b.rr, a.rp - b.rp, a.pr - b.pr, a.pp - b.pp); }
fn m6_scale(a: M6, s: f32) -> M6 { return M6(a.rr * s, a.rp * s, a.pr * s, a.pp * s); }
fn m6_t(a: M6) -> M6 { return M6(transpose(a.rr), transpose(a.pr), transpose(a.rp), transpose(a.pp)); }
fn m6_mul(a: M6, b: M6) -> M6 {
    return M6(a.rr * b.rr + a.rp * b.pr, a.rr * b.rp + a.rp * b.pp, a.pr * b.rr + a.pp * b.pr, a.pr * b.rp + a.pp * b.pp);
}
fn m6_mulv(a: M6, v: V6) -> V6 { return V6(a.rr * v.r + a.rp * v.p, a.pr * v.r + a.pp * v.p); }
// a^T v without forming the transpose.
fn m6_tmulv(a: M6, v: V6) -> V6 { return V6(transpose(a.rr) * v.r + transpose(a.pr) * v.p, transpose(a.rp) * v.r + transpose(a.pp) * v.p); }
fn m6_diag(v: V6) -> M6 {
    let z = zero3();
    return M6(mat3x3<f32>(vec3<f32>(v.r.x, 0.0, 0.0), vec3<f32>(0.0, v.r.y, 0.0), vec3<f32>(0.0, 0.0, v.r.z)), z, z,
              mat3x3<f32>(vec3<f32>(v.p.x, 0.0, 0.0), vec3<f32>(0.0, v.p.y, 0.0), vec3<f32>(0.0, 0.0, v.p.z)));
}
fn m6_get(a: M6, i: u32, j: u32) -> f32 {
    if (i < 3u) {
        if (j < 3u) { return a.rr[j][i]; }
        return a.rp[j - 3u][i];
    }
    if (j < 3u) { return a.pr[j][i - 3u]; }
    return a.pp[j - 3u][i - 3u];
}
fn m6_diagonal(a: M6) -> V6 {
    return V6(vec3<f32>(a.rr[0][0], a.rr[1][1], a.rr[2][2]), vec3<f32>(a.pp[0][0], a.pp[1][1], a.pp[2][2]));
}

fn pose_mul(a: Pose, b: Pose) -> Pose { return Pose(a.r * b.r, a.r * b.t + a.t); }
fn pose_inv(a: Pose) -> Pose { let rt = transpose(a.r); return Pose(rt, -(rt * a.t)); }

// Ad(T) = [[C, t^ C], [0, C]].
fn adjoint(a: Pose) -> M6 { return M6(a.r, hat(a.t) * a.r, zero3(), a.r); }

// Coefficients of exp and J: sin t / t, (1 - cos t)/t^2 (half-angle form, no
// cancellation), (t - sin t)/t^3 (series below SERIES_ANGLE).
fn coef_a(t: f32) -> f32 { if (t < TINY_ANGLE) { return 1.0 - t * t / 6.0; } return sin(t) / t; }
fn coef_b(t: f32) -> f32 {
    if (t < TINY_ANGLE) { return 0.5 - t * t / 24.0; }
    let h = sin(0.5 * t) / t;
    return 2.0 * h * h;
}
fn coef_c(t: f32) -> f32 {
    let t2 = t * t;
    if (t < SERIES_ANGLE) {
        return 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 * (1.0 / 362880.0 - t2 / 39916800.0)));
    }
    return (t - sin(t)) / (t2 * t);
}

fn so3_exp(phi: vec3<f32>) -> mat3x3<f32> {
    let t = length(phi);
    let k = hat(phi);
    return eye3() + k * coef_a(t) + (k * k) * coef_b(t);
}

fn so3_left_jacobian(phi: vec3<f32>) -> mat3x3<f32> {
    let t = length(phi);
    let k = hat(phi);
    return eye3() + k * coef_b(t) + (k * k) * coef_c(t);
}

fn so3_left_jacobian_inv(phi: vec3<f32>) -> mat3x3<f32> {
    let t = length(phi);
    let t2 = t * t;
    let k = hat(phi);
    var b: f32;
    if (t < SERIES_ANGLE) {
        b = 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 / 47900160.0)));
    } else {
        // 1/t^2 - (1 + cos t)/(2 t sin t), written with t/2 so that t -> pi is fine.
        b = 1.0 / t2 - cos(0.5 * t) / (2.0 * t * sin(0.5 * t));
    }
    return eye3() - k * 0.5 + (k * k) * b;
}

// Rotation angle in [0, pi] via atan2; near pi the axis comes from the
// symmetric part (the antisymmetric one vanishes there).
fn so3_log(r: mat3x3<f32>) -> vec3<f32> {
    let c = clamp(0.5 * (trace3(r) - 1.0), -1.0, 1.0);
    let w = vee(r);
    let s = length(w);
    let t = atan2(s, c);
    if (c < 0.0 && s < 0.25) {
        let sym = 0.5 * (r + transpose(r)) - eye3() * c;
        var axis = sym[0];
        if (sym[1][1] > sym[0][0] && sym[1][1] >= sym[2][2]) { axis = sym[1]; }
        if (sym[2][2] > sym[0][0] && sym[2][2] > sym[1][1]) { axis = sym[2]; }
        axis = normalize(axis);
        if (dot(w, axis) < 0.0) { axis = -axis; }
        return axis * t;
    }
    if (s < 1e-7) { return w; }
    return w * (t / s);
}

fn se3_exp(xi: V6) -> Pose { return Pose(so3_exp(xi.p), so3_left_jacobian(xi.p) * xi.r); }

fn se3_log(a: Pose) -> V6 {
    let phi = so3_log(a.r);
    return V6(so3_left_jacobian_inv(phi) * a.t, phi);
}

// The Q(rho, phi) block of the SE(3) left Jacobian (Barfoot eq. 7.86).
fn se3_q(rho: vec3<f32>, phi: vec3<f32>) -> mat3x3<f32> {
    let t = length(phi);
    let t2 = t * t;
    let px = hat(phi);
    let rx = hat(rho);
    let c1 = coef_c(t);
    var c2: f32;
    var c3: f32;
    if (t < SERIES_ANGLE) {
        c2 = 1.0 / 24.0 - t2 * (1.0 / 720.0 - t2 * (1.0 / 40320.0 - t2 * (1.0 / 3628800.0 - t2 / 479001600.0)));
        c3 = 1.0 / 120.0 - t2 * (1.0 / 2520.0 - t2 * (1.0 / 120960.0 - t2 * (1.0 / 9979200.0 - t2 / 1245404160.0)));
    } else {
        let sn = sin(t);
        let cs = cos(t);
        c2 = (t2 + 2.0 * cs - 2.0) / (2.0 * t2 * t2);
        c3 = (2.0 * t - 3.0 * sn + t * cs) / (2.0 * t2 * t2 * t);
    }
    let prp = px * rx * px;
    return rx * 0.5 + (px * rx + rx * px + prp) * c1
        + (px * px * rx + rx * px * px - prp * 3.0) * c2
        + (prp * px + px * prp) * c3;
}

// J_l(xi) with exp((xi + d)^) ~ exp((J_l d)^) exp(xi^).
fn se3_left_jacobian(xi: V6) -> M6 {
    let j = so3_left_jacobian(xi.p);
    return M6(j, se3_q(xi.r, xi.p), zero3(), j);
}

// J_l(xi)^-1 = [[J^-1, -J^-1 Q J^-1], [0, J^-1]].
fn se3_left_jacobian_inv(xi: V6) -> M6 {
    let ji = so3_left_jacobian_inv(xi.p);
    return M6(ji, (ji * se3_q(xi.r, xi.p) * ji) * -1.0, zero3(), ji);
}
