//! uvo's poses and covariances in ROS's conventions (REP-103, REP-105).
//!
//! uvo's pose `P_i` is camera i's optical frame (x right, y down, z forward)
//! in camera 0's, with a LEFT perturbation `P = exp(eps^) Pbar`,
//! `eps = [rho; phi]` (`shared/spec/uvo-math.md`). ROS wants `base_link` in
//! `odom`, x forward, y left, z up, and a covariance over
//! `(x, y, z, rotation about X, Y, Z)`: position errors `p = pbar + dp` and
//! rotation errors `R = exp(dtheta^) Rbar` about the fixed axes of the frame
//! the pose is given in. With `E` the camera's pose in `base_link` (the
//! extrinsic) and `odom` defined as `base_link` at frame 0:
//!
//! - pose: `T_i = E P_i E^-1`;
//! - pose covariance: `S_ros = A(p) Ad(E) S Ad(E)^T A(p)^T`,
//!   `A(p) = [[I, -p^], [0, I]]`, `p` the position of `T_i`;
//! - twist (in `base_link`, over the step into frame i):
//!   `xi = log(E T_step E^-1) / dt`, covariance
//!   `J_l(xi dt)^-1 Ad(E) S_step Ad(E)^T J_l(xi dt)^-T / dt^2`.
//!
//! The derivation is in docs/ROBOT.md; tests/applications/robot.rs checks both against
//! Monte Carlo samples drawn in uvo's convention and measured in ROS's.

use crate::lie::{se3, so3, Pose};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// `R_c`: camera optical axes to REP-103 body axes, `v_ros = R_c v_cam`
/// (x_ros = z_cam, y_ros = -x_cam, z_ros = -y_cam).
pub fn optical_to_body() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)
}

/// The default extrinsic: the camera at `base_link`'s origin, its axes
/// turned by [`optical_to_body`].
pub fn default_extrinsic() -> Pose {
    Pose::new(optical_to_body(), Vector3::zeros())
}

/// `base_link` in `odom` for a camera pose `P` (camera 0 frame):
/// `E P E^-1`, so that frame 0 is the origin of `odom`.
pub fn base_pose(camera: &Pose, extrinsic: &Pose) -> Pose {
    extrinsic * camera * extrinsic.inverse()
}

/// `A(p) = [[I, -p^], [0, I]]`: a left perturbation `[rho; phi]` of a pose
/// at position `p` as the position error and the rotation error about the
/// fixed axes, to first order (`p' = exp(phi^) p + J rho ~ p + rho - p^ phi`).
pub fn position_rotation_jacobian(position: &Vector3<f64>) -> Matrix6<f64> {
    let mut a = Matrix6::identity();
    a.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-so3::hat(position)));
    a
}

/// A global pose covariance (uvo: left perturbation in camera 0's frame) as
/// ROS's pose covariance of `base_link` in `odom`.
pub fn pose_covariance(covariance: &Matrix6<f64>, camera: &Pose, extrinsic: &Pose) -> Matrix6<f64> {
    let base = base_pose(camera, extrinsic);
    let m = position_rotation_jacobian(&base.t) * extrinsic.adjoint();
    m * covariance * m.transpose()
}

/// The body-frame twist `[v; w]` of `base_link` over one step of `dt`
/// seconds: `log(E T_step E^-1) / dt`, the constant velocity (in
/// `base_link`'s axes) that makes the step.
pub fn body_twist(step: &Pose, extrinsic: &Pose, dt: f64) -> Vector6<f64> {
    se3::log(&base_pose(step, extrinsic)) / dt
}

/// A step covariance (uvo: left perturbation of `T_step` in camera i-1's
/// frame) as the covariance of [`body_twist`].
pub fn twist_covariance(
    covariance: &Matrix6<f64>,
    step: &Pose,
    extrinsic: &Pose,
    dt: f64,
) -> Matrix6<f64> {
    let xi = se3::log(&base_pose(step, extrinsic));
    let m = se3::left_jacobian_inv(&xi) * extrinsic.adjoint() / dt;
    m * covariance * m.transpose()
}

/// The orientation block of a ROS pose covariance (rotation about the fixed
/// axes of `odom`) turned into `base_link`'s axes, `R^T S_rot R`: the
/// orientation error OpenVINS's ov_eval measures (`R = Rbar exp(d^)`).
pub fn orientation_covariance_in_body(ros: &Matrix6<f64>, base: &Pose) -> Matrix3<f64> {
    let rot = ros.fixed_view::<3, 3>(3, 3).into_owned();
    base.r.transpose() * rot * base.r
}

/// The position block of a ROS pose covariance.
pub fn position_covariance(ros: &Matrix6<f64>) -> Matrix3<f64> {
    ros.fixed_view::<3, 3>(0, 0).into_owned()
}

/// A 6x6 matrix as ROS's `float64[36]`, row-major.
pub fn row_major(m: &Matrix6<f64>) -> [f64; 36] {
    let mut out = [0.0; 36];
    for i in 0..6 {
        for j in 0..6 {
            out[6 * i + j] = m[(i, j)];
        }
    }
    out
}

/// The unit quaternion `(x, y, z, w)` of a rotation matrix (Hamilton, as
/// ROS's `geometry_msgs/Quaternion`), with `w >= 0`.
pub fn quaternion_xyzw(r: &Matrix3<f64>) -> [f64; 4] {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(*r),
    );
    let q = q.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k, s * q.w]
}

/// The rotation matrix of a unit quaternion `(x, y, z, w)`.
pub fn rotation_from_xyzw(q: &[f64; 4]) -> Matrix3<f64> {
    let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[3], q[0], q[1], q[2],
    ));
    uq.to_rotation_matrix().into_inner()
}
