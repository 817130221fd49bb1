//! The edge residual and its Jacobians under right (body-frame)
//! perturbations `T <- T exp(delta^)` of the two poses.
//!
//! The solver updates poses on the right although the crate's uncertainty
//! convention is a left perturbation: a left update rotates a pose about the
//! world origin, so far from the origin a small rotation comes with a large
//! translation (the lever arm), the residuals are far more nonlinear in the
//! update, and Gauss-Newton converges only linearly (sphere2500: 11
//! iterations instead of 6). The optimum is the same either way.
//!
//! With `E = Z^-1 T_i^-1 T_j` and `e = log(E)`: perturbing `T_j` gives
//! `E exp(d^)`; perturbing `T_i` gives `Z^-1 exp(-d^) T_i^-1 T_j = E exp((-Ad(T_j^-1 T_i) d)^)`;
//! and `log(E exp(u^)) = e + J_r(e)^-1 u + O(u^2)` with `J_r(e) = J_l(-e)`. So
//!
//! ```text
//! de/d(delta_j) =  J_r(e)^-1
//! de/d(delta_i) = -J_r(e)^-1 Ad(T_j^-1 T_i)
//! ```

use crate::lie::{se3, Pose};
use nalgebra::{Matrix6, Vector6};

/// `log(Z^-1 T_i^-1 T_j)`, with `z_inv = Z^-1`.
pub fn edge_residual(t_i: &Pose, t_j: &Pose, z_inv: &Pose) -> Vector6<f64> {
    se3::log(&(z_inv * &(t_i.inverse() * *t_j)))
}

/// The residual with its Jacobians for `T_i` and for `T_j`.
pub fn edge_residual_and_jacobians(
    t_i: &Pose,
    t_j: &Pose,
    z_inv: &Pose,
) -> (Vector6<f64>, Matrix6<f64>, Matrix6<f64>) {
    let e = edge_residual(t_i, t_j, z_inv);
    let jr_inv = se3::left_jacobian_inv(&(-e));
    let j_i = -(jr_inv * (t_j.inverse() * *t_i).adjoint());
    (e, j_i, jr_inv)
}

/// `T exp(delta^)`: the update the solver applies.
pub fn retract(t: &Pose, delta: &Vector6<f64>) -> Pose {
    t * &se3::exp(delta)
}
