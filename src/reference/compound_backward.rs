//! Reverse mode of the 4th-order compounding (`lie::compound`): given the
//! gradient `G` of a scalar with respect to the compounded covariance (all 36
//! entries), the gradients with respect to `Sigma1`, `Sigma2` and the left
//! perturbation of `T1bar` (through the adjoint that moves `Sigma2`).

use crate::lie::compound::{a_matrix, block, dbl, set_block, Order};
use crate::lie::so3;
use crate::lie::Pose;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// `g` with `<M, a^> = g . a` for all `a` (Frobenius product).
pub fn hat_adjoint(m: &Matrix3<f64>) -> Vector3<f64> {
    so3::vee(m) * 2.0
}

/// `g` with `<M, d^curly> = g . d` for all `d = [rho; phi]`.
pub fn curly_wedge_adjoint(m: &Matrix6<f64>) -> Vector6<f64> {
    let g_rho = hat_adjoint(&block(m, 0, 1));
    let g_phi = hat_adjoint(&block(m, 0, 0)) + hat_adjoint(&block(m, 1, 1));
    Vector6::new(g_rho.x, g_rho.y, g_rho.z, g_phi.x, g_phi.y, g_phi.z)
}

/// Gradients of `<G, <<X, Y>>>` with respect to X and Y.
pub fn dbl2_backward(
    x: &Matrix3<f64>,
    y: &Matrix3<f64>,
    g: &Matrix3<f64>,
) -> (Matrix3<f64>, Matrix3<f64>) {
    let dg = dbl(g);
    let gx = dbl(&(g * dbl(y).transpose())) + y.transpose() * dg;
    let gy = dbl(&(dbl(x).transpose() * g)) + dg * x.transpose();
    (gx, gy)
}

/// Adds the gradient of `<gA, A(S)>` with respect to S into `gs`.
fn a_matrix_backward(ga: &Matrix6<f64>, gs: &mut Matrix6<f64>) {
    let pp = dbl(&block(ga, 0, 0)) + dbl(&block(ga, 1, 1));
    let x = dbl(&block(ga, 0, 1));
    set_block(gs, 1, 1, &(block(gs, 1, 1) + pp));
    set_block(gs, 0, 1, &(block(gs, 0, 1) + x + x.transpose()));
}

/// Adds the gradients of `<gB, B(S1, S2)>` into `g1`, `g2`.
fn b_matrix_backward(
    s1: &Matrix6<f64>,
    s2: &Matrix6<f64>,
    gb: &Matrix6<f64>,
    g1: &mut Matrix6<f64>,
    g2: &mut Matrix6<f64>,
) {
    let (s1rr, s1rp, s1pp) = (block(s1, 0, 0), block(s1, 0, 1), block(s1, 1, 1));
    let (s2rr, s2rp, s2pp) = (block(s2, 0, 0), block(s2, 0, 1), block(s2, 1, 1));
    let g_rr = block(gb, 0, 0);
    let g_rp = block(gb, 0, 1) + block(gb, 1, 0).transpose();
    let g_pp = block(gb, 1, 1);
    let (mut g1rr, mut g1rp, mut g1pp) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    let (mut g2rr, mut g2rp, mut g2pp) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    // B_rr
    let (a, b) = dbl2_backward(&s1pp, &s2rr, &g_rr);
    g1pp += a;
    g2rr += b;
    let (a, b) = dbl2_backward(&s1rp.transpose(), &s2rp, &g_rr);
    g1rp += a.transpose();
    g2rp += b;
    let (a, b) = dbl2_backward(&s1rp, &s2rp.transpose(), &g_rr);
    g1rp += a;
    g2rp += b.transpose();
    let (a, b) = dbl2_backward(&s1rr, &s2pp, &g_rr);
    g1rr += a;
    g2pp += b;
    // B_rp
    let (a, b) = dbl2_backward(&s1pp, &s2rp.transpose(), &g_rp);
    g1pp += a;
    g2rp += b.transpose();
    let (a, b) = dbl2_backward(&s1rp.transpose(), &s2pp, &g_rp);
    g1rp += a.transpose();
    g2pp += b;
    // B_pp
    let (a, b) = dbl2_backward(&s1pp, &s2pp, &g_pp);
    g1pp += a;
    g2pp += b;
    for (g, rr, rp, pp) in [(g1, g1rr, g1rp, g1pp), (g2, g2rr, g2rp, g2pp)] {
        set_block(g, 0, 0, &(block(g, 0, 0) + rr));
        set_block(g, 0, 1, &(block(g, 0, 1) + rp));
        set_block(g, 1, 1, &(block(g, 1, 1) + pp));
    }
}

/// Reverse of `compound_moved(s1, s2, order)`: gradients w.r.t. `s1`, `s2`.
pub fn compound_moved_backward(
    s1: &Matrix6<f64>,
    s2: &Matrix6<f64>,
    g: &Matrix6<f64>,
    order: Order,
) -> (Matrix6<f64>, Matrix6<f64>) {
    let mut g1 = *g;
    let mut g2 = *g;
    if order == Order::Fourth {
        let h = g / 12.0;
        let a1 = a_matrix(s1);
        let a2 = a_matrix(s2);
        let ga1 = h * s2.transpose() + h.transpose() * s2;
        let ga2 = h * s1.transpose() + h.transpose() * s1;
        g2 += a1.transpose() * h + h * a1;
        g1 += a2.transpose() * h + h * a2;
        a_matrix_backward(&ga1, &mut g1);
        a_matrix_backward(&ga2, &mut g2);
        b_matrix_backward(s1, s2, &(g / 4.0), &mut g1, &mut g2);
    }
    (g1, g2)
}

/// Gradients of a scalar through `Sigma = compound(sigma1, sigma2, t1bar)`:
/// returns (w.r.t. `sigma1`, w.r.t. `sigma2`, w.r.t. the left perturbation
/// of `t1bar`, using `Ad(exp(d^) T) ~ (I + d^curly) Ad(T)`).
pub fn compound_backward(
    sigma1: &Matrix6<f64>,
    sigma2: &Matrix6<f64>,
    t1bar: &Pose,
    g: &Matrix6<f64>,
    order: Order,
) -> (Matrix6<f64>, Matrix6<f64>, Vector6<f64>) {
    let ad = t1bar.adjoint();
    let s2 = ad * sigma2 * ad.transpose();
    let (g1, gs2) = compound_moved_backward(sigma1, &s2, g, order);
    let g_sigma2 = ad.transpose() * gs2 * ad;
    // dS2 = d^ S2 + S2 d^T  =>  <gS2, dS2> = <gS2 S2 + gS2^T S2, d^>.
    let m = gs2 * s2 + gs2.transpose() * s2;
    (g1, g_sigma2, curly_wedge_adjoint(&m))
}
