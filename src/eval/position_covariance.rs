//! From the covariance of a global pose to the covariance of its position,
//! for the ellipses. The pose covariances themselves come from the 4th-order
//! compounding of `lie::compound`; this last map is linearised: the position
//! `t` of `exp(eps^) P` moves by `rho + phi x t = [I, -t^] eps` to first order.

use crate::lie::{so3, Pose};
use nalgebra::{Matrix2, Matrix3, Matrix3x6, Matrix6};

/// Covariance of the position of `exp(eps^) pose`, `eps ~ N(0, sigma)`.
pub fn position_covariance(pose: &Pose, sigma: &Matrix6<f64>) -> Matrix3<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    j.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-so3::hat(&pose.t)));
    j * sigma * j.transpose()
}

/// The bird's-eye (x, z) block of a position covariance.
pub fn xz_block(c: &Matrix3<f64>) -> Matrix2<f64> {
    Matrix2::new(c[(0, 0)], c[(0, 2)], c[(2, 0)], c[(2, 2)])
}
