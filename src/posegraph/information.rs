//! How a g2o edge's numbers become a measurement and an information matrix on
//! the `[rho; phi]` tangent of this crate.
//!
//! g2o's `EdgeSE3` error is `d = Z^-1 (T_i^-1 T_j)`, written as the vector
//! `[t(d); qv(d)]`: the translation of `d` and the vector part of its unit
//! quaternion (sign chosen with `qw >= 0`); the information matrix weighs that
//! vector. The solver's residual is `e = log(d) = [rho; phi]` of the same `d`.
//! The two vectors are related exactly by
//!
//! ```text
//! t(d)  = J(phi) rho                  (J: left Jacobian of SO(3))
//! qv(d) = sin(|phi| / 2) phi / |phi|
//! ```
//!
//! so g2o's translation is not `rho` (it is `J rho`) and its rotation part is
//! about half of `phi`. Their derivative at `e = 0` is `D = diag(1,1,1, 1/2,1/2,1/2)`,
//! and the information on `[rho; phi]` is taken as `Lambda = D Omega D`
//! (rotation block / 4, cross blocks / 2): it gives the same cost as g2o to
//! second order in the residual, which is where a solved graph lives.
//!
//! GTSAM's `readG2o` instead uses the rotation block of `Omega` as the
//! information of `phi` unchanged (no 1/4); [`InfoConvention::Gtsam`]
//! reproduces that, so that both tools minimise the same cost.

use crate::lie::Pose;
use nalgebra::{Matrix3, Matrix6, Quaternion, Rotation3, UnitQuaternion, Vector3};

use super::g2o::{upper_triangle_index, PoseNumbers};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum InfoConvention {
    /// `Lambda = D Omega D`: the first-order exact map of g2o's error vector.
    G2o,
    /// `Lambda = Omega`: the information read as if g2o's error were `[rho; phi]`,
    /// as GTSAM's readG2o does.
    Gtsam,
}

/// The symmetric 6x6 from the 21 upper-triangle numbers.
pub fn g2o_information_matrix(upper: &[f64; 21]) -> Matrix6<f64> {
    Matrix6::from_fn(|r, c| upper[upper_triangle_index(r, c)])
}

/// The information on `[rho; phi]` for the chosen convention.
pub fn tangent_information(omega: &Matrix6<f64>, convention: InfoConvention) -> Matrix6<f64> {
    match convention {
        InfoConvention::G2o => {
            let d = Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 0.5, 0.5, 0.5));
            d * omega * d
        }
        InfoConvention::Gtsam => *omega,
    }
}

/// Inverse of [`tangent_information`]: the g2o information that reads back as `lambda`.
pub fn g2o_information(lambda: &Matrix6<f64>, convention: InfoConvention) -> Matrix6<f64> {
    match convention {
        InfoConvention::G2o => {
            let d_inv =
                Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 2.0, 2.0, 2.0));
            d_inv * lambda * d_inv
        }
        InfoConvention::Gtsam => *lambda,
    }
}

/// The 21 upper-triangle numbers of a symmetric 6x6 (its upper triangle is read).
pub fn upper_triangle(m: &Matrix6<f64>) -> [f64; 21] {
    let mut out = [0.0; 21];
    for r in 0..6 {
        for c in r..6 {
            out[upper_triangle_index(r, c)] = m[(r, c)];
        }
    }
    out
}

/// The pose of `x y z qx qy qz qw`; `None` when the quaternion's length is
/// zero or overflows (any other quaternion is normalised, as g2o does).
pub fn pose_from_numbers(n: &PoseNumbers) -> Option<Pose> {
    let q = Quaternion::new(n[6], n[3], n[4], n[5]);
    let norm = q.norm();
    if !(norm > 1e-12 && norm.is_finite()) {
        return None;
    }
    let r: Matrix3<f64> = UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner();
    Some(Pose::new(r, Vector3::new(n[0], n[1], n[2])))
}

/// `x y z qx qy qz qw` of a pose, with `qw >= 0`.
pub fn numbers_from_pose(p: &Pose) -> PoseNumbers {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(p.r));
    let mut c = q.into_inner().coords; // (x, y, z, w)
    if c[3] < 0.0 {
        c = -c;
    }
    [p.t.x, p.t.y, p.t.z, c[0], c[1], c[2], c[3]]
}
