//! Compounding two uncertain SE(3) poses (Barfoot & Furgale), 2nd and 4th
//! order, and the propagation of relative-pose covariances along a chain.
//! Formulas and conventions: `shared/spec/uvo-math.md`, "Compounding two
//! uncertain poses". Left perturbations, tangent order `[rho; phi]`.

use super::covariance_file::{definiteness_problem, Definiteness};
use super::se3::Pose;
use nalgebra::{Matrix3, Matrix6};

/// How many terms of the compounding series to keep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// `Sigma1 + Ad Sigma2 Ad^T` (the usual first-order Jacobian propagation).
    Second,
    /// Adds the `A1`, `A2` and `B` terms.
    Fourth,
}

impl Order {
    pub fn from_number(n: u32) -> Option<Order> {
        match n {
            2 => Some(Order::Second),
            4 => Some(Order::Fourth),
            _ => None,
        }
    }
}

/// The 3x3 block `(bi, bj)` (0 = rho, 1 = phi) of a 6x6 matrix.
pub fn block(m: &Matrix6<f64>, bi: usize, bj: usize) -> Matrix3<f64> {
    m.fixed_view::<3, 3>(3 * bi, 3 * bj).into_owned()
}

pub fn set_block(m: &mut Matrix6<f64>, bi: usize, bj: usize, b: &Matrix3<f64>) {
    m.fixed_view_mut::<3, 3>(3 * bi, 3 * bj).copy_from(b);
}

/// `<<A>> = -tr(A) I + A`.
pub fn dbl(a: &Matrix3<f64>) -> Matrix3<f64> {
    a - Matrix3::identity() * a.trace()
}

/// `<<A, B>> = <<A>> <<B>> + <<B A>>`.
pub fn dbl2(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    dbl(a) * dbl(b) + dbl(&(b * a))
}

/// `A(S) = [[<<S_pp>>, <<S_rp + S_rp^T>>], [0, <<S_pp>>]]`, which equals
/// `E[e^curly e^curly]` for `e ~ N(0, S)`.
pub fn a_matrix(s: &Matrix6<f64>) -> Matrix6<f64> {
    let pp = dbl(&block(s, 1, 1));
    let rp = block(s, 0, 1);
    let mut a = Matrix6::zeros();
    set_block(&mut a, 0, 0, &pp);
    set_block(&mut a, 0, 1, &dbl(&(rp + rp.transpose())));
    set_block(&mut a, 1, 1, &pp);
    a
}

/// `B(S1, S2) = E[e1^curly S2 (e1^curly)^T]` for `e1 ~ N(0, S1)`, in blocks.
/// The second term of `B_rp` is `<<S1_rp^T, S2_pp>>`: with a non-symmetric
/// cross block (any compounded covariance) `<<S1_rp, S2_pp>>` would be wrong.
pub fn b_matrix(s1: &Matrix6<f64>, s2: &Matrix6<f64>) -> Matrix6<f64> {
    let (s1rr, s1rp, s1pp) = (block(s1, 0, 0), block(s1, 0, 1), block(s1, 1, 1));
    let (s2rr, s2rp, s2pp) = (block(s2, 0, 0), block(s2, 0, 1), block(s2, 1, 1));
    let brr = dbl2(&s1pp, &s2rr)
        + dbl2(&s1rp.transpose(), &s2rp)
        + dbl2(&s1rp, &s2rp.transpose())
        + dbl2(&s1rr, &s2pp);
    let brp = dbl2(&s1pp, &s2rp.transpose()) + dbl2(&s1rp.transpose(), &s2pp);
    let bpp = dbl2(&s1pp, &s2pp);
    let mut b = Matrix6::zeros();
    set_block(&mut b, 0, 0, &brr);
    set_block(&mut b, 0, 1, &brp);
    set_block(&mut b, 1, 0, &brp.transpose());
    set_block(&mut b, 1, 1, &bpp);
    b
}

/// Covariance of `T1 T2` given `Sigma1` and `S2 = Ad(T1bar) Sigma2 Ad(T1bar)^T`
/// (the second covariance already moved into the first pose's frame).
pub fn compound_moved(s1: &Matrix6<f64>, s2: &Matrix6<f64>, order: Order) -> Matrix6<f64> {
    let mut out = s1 + s2;
    if order == Order::Fourth {
        let a1 = a_matrix(s1);
        let a2 = a_matrix(s2);
        out += (a1 * s2 + s2 * a1.transpose() + a2 * s1 + s1 * a2.transpose()) / 12.0;
        out += b_matrix(s1, s2) / 4.0;
    }
    out
}

/// Covariance of `T = T1 T2` with `T1 = exp(e1^) T1bar`, `T2 = exp(e2^) T2bar`,
/// independent `e1 ~ N(0, sigma1)`, `e2 ~ N(0, sigma2)`: `T = exp(e^) T1bar T2bar`.
pub fn compound(
    sigma1: &Matrix6<f64>,
    sigma2: &Matrix6<f64>,
    t1bar: &Pose,
    order: Order,
) -> Matrix6<f64> {
    let ad = t1bar.adjoint();
    compound_moved(sigma1, &(ad * sigma2 * ad.transpose()), order)
}

/// `compound`, kept a covariance: the 4th-order series is a truncation that
/// holds while the uncertainty is small. With rotation variances of order
/// 1 rad^2 (an untrained network's steps) its negative `A` terms can outweigh
/// the rest and leave a matrix that is not positive semi-definite, which no
/// Gaussian has and no reader of covariance files accepts. Such a step keeps
/// the 2nd order, a sum of two covariances and so always semi-definite. The
/// training loss's kernels and their references use the plain series
/// (`compound`); this is for the covariances the tools hand on.
pub fn compound_definite(
    sigma1: &Matrix6<f64>,
    sigma2: &Matrix6<f64>,
    t1bar: &Pose,
    order: Order,
) -> Matrix6<f64> {
    let out = compound(sigma1, sigma2, t1bar, order);
    if order == Order::Fourth && !semi_definite(&out) {
        return compound(sigma1, sigma2, t1bar, Order::Second);
    }
    out
}

/// Semi-definite as the covariance files' reader counts it. A matrix with
/// non-finite entries counts as semi-definite here: it is left for
/// `first_overflow`'s callers to refuse (and the eigensolver would not end).
pub(crate) fn semi_definite(m: &Matrix6<f64>) -> bool {
    m.iter().any(|v| !v.is_finite())
        || definiteness_problem(m, Definiteness::SemiDefinite).is_none()
}

/// Covariances of the global poses `P_i = P_{i-1} T_i` (left perturbation,
/// world frame), given the global poses and the covariances of the relative
/// poses `T_i = P_{i-1}^-1 P_i` (`covariances[i - 1]` belongs to `T_i`).
/// `P_0` is taken as certain, so the result starts with zeros. The chain is
/// folded left to right: `T1bar` of step i is `P_{i-1}`; each step is
/// `compound_definite`, so every result is a covariance.
pub fn propagate(global: &[Pose], covariances: &[Matrix6<f64>], order: Order) -> Vec<Matrix6<f64>> {
    assert_eq!(
        global.len(),
        covariances.len() + 1,
        "one covariance per relative pose"
    );
    let mut out = Vec::with_capacity(global.len());
    let mut sigma = Matrix6::zeros();
    out.push(sigma);
    for (prev, c) in global.iter().zip(covariances) {
        sigma = compound_definite(&sigma, c, prev, order);
        out.push(sigma);
    }
    out
}

/// The first frame whose propagated covariance is not finite: variances
/// near f64's range (1e300) overflow in the compounding, and callers refuse
/// such a result rather than hand on NaN.
pub fn first_overflow(global: &[Matrix6<f64>]) -> Option<usize> {
    global.iter().position(|m| m.iter().any(|v| !v.is_finite()))
}
