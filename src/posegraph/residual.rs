//! The edge residual and its Jacobians under left perturbations
//! `T <- exp(delta^) T` of the two poses.
//!
//! With `A = Z^-1 T_i^-1` and `E = A T_j`, the residual is `e = log(E)`.
//! Perturbing `T_j` gives `A exp(d^) T_j = exp((Ad(A) d)^) E`, perturbing `T_i`
//! gives `exp((-Ad(A) d)^) E`, and `log(exp(u^) E) = e + J_l(e)^-1 u + O(u^2)`, so
//! `de/d(delta_j) = J_l(e)^-1 Ad(A) = -de/d(delta_i)`.

use crate::lie::{se3, Pose};
use nalgebra::{Matrix6, Vector6};

/// `log(Z^-1 T_i^-1 T_j)`, with `z_inv = Z^-1`.
pub fn edge_residual(t_i: &Pose, t_j: &Pose, z_inv: &Pose) -> Vector6<f64> {
    se3::log(&(z_inv * &(t_i.inverse() * *t_j)))
}

/// The residual and `de/d(delta_j)` (the Jacobian for `T_i` is its negative).
pub fn edge_residual_and_jacobian(t_i: &Pose, t_j: &Pose, z_inv: &Pose) -> (Vector6<f64>, Matrix6<f64>) {
    let a = z_inv * &t_i.inverse();
    let e = se3::log(&(a * *t_j));
    let jac = se3::left_jacobian_inv(&e) * a.adjoint();
    (e, jac)
}
