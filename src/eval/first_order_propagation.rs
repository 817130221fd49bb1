//! First-order propagation of per-step covariances along a trajectory, used
//! for the plots when no propagated global covariances are given (the
//! 4th-order compounding of `shared/spec/uvo-math.md` is the propagation
//! helper's; at first order it reduces to its first two terms):
//! `Sigma <- Sigma1 + Ad(T1) Sigma2 Ad(T1)^T` for `T = T1 T2`.

use crate::lie::{so3, Pose};
use nalgebra::{Matrix2, Matrix3, Matrix3x6, Matrix6};

/// First-order covariance of `T1 T2` (left perturbations, independent).
pub fn compound_first_order(sigma1: &Matrix6<f64>, t1: &Pose, sigma2: &Matrix6<f64>) -> Matrix6<f64> {
    let ad = t1.adjoint();
    sigma1 + ad * sigma2 * ad.transpose()
}

/// Covariance of every global pose `P_i` (world frame, `P_0` exact) from the
/// per-step covariances `step_cov[i-1]` of `T_i = P_{i-1}^-1 P_i`.
pub fn global_covariances(global: &[Pose], step_cov: &[Matrix6<f64>]) -> Vec<Matrix6<f64>> {
    let mut out = Vec::with_capacity(global.len());
    if global.is_empty() {
        return out;
    }
    out.push(Matrix6::zeros());
    for (i, c) in step_cov.iter().enumerate().take(global.len() - 1) {
        let next = compound_first_order(&out[i], &global[i], c);
        out.push(next);
    }
    out
}

/// Covariance of the position `t` of `exp(eps^) P`: to first order the
/// position moves by `rho + phi x t = [I, -t^] eps`.
pub fn position_covariance(pose: &Pose, sigma: &Matrix6<f64>) -> Matrix3<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-so3::hat(&pose.t)));
    j * sigma * j.transpose()
}

/// The bird's-eye (x, z) block of a position covariance.
pub fn xz_block(c: &Matrix3<f64>) -> Matrix2<f64> {
    Matrix2::new(c[(0, 0)], c[(0, 2)], c[(2, 0)], c[(2, 2)])
}
