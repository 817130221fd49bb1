//! Relative pose error of one-frame steps:
//! `E_i = (P_{i-1}^-1 P_i)^-1 (G_{i-1}^-1 G_i)`, the same error pose as the
//! KITTI metric uses for a segment, taken over one frame.
//!
//! One-frame rotations are tiny (~0.1 deg), and pose files print 7 digits, so
//! their rotation blocks are orthonormal only to ~1e-7: `acos((tr R - 1) / 2)`
//! would read that rounding as ~0.03 deg. The angle here comes from
//! `atan2(|vee(R)|, (tr R - 1) / 2)`, which the symmetric rounding barely moves.

use crate::lie::{so3, Pose};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Rpe {
    pub steps: usize,
    pub trans_mean_m: f64,
    pub trans_rmse_m: f64,
    pub rot_mean_deg: f64,
    pub rot_rmse_deg: f64,
}

/// Rotation angle (rad) robust to a slightly non-orthonormal `R`.
pub fn rotation_angle(r: &nalgebra::Matrix3<f64>) -> f64 {
    so3::vee(r).norm().atan2(0.5 * (r.trace() - 1.0))
}

pub fn one_frame_rpe(gt: &[Pose], est: &[Pose]) -> Rpe {
    let mut n = 0usize;
    let (mut t_sum, mut t_sq, mut r_sum, mut r_sq) = (0.0, 0.0, 0.0, 0.0);
    for (g, e) in gt.windows(2).zip(est.windows(2)) {
        let error = (e[0].inverse() * e[1]).inverse() * (g[0].inverse() * g[1]);
        let t = error.t.norm();
        let r = rotation_angle(&error.r).to_degrees();
        n += 1;
        t_sum += t;
        t_sq += t * t;
        r_sum += r;
        r_sq += r * r;
    }
    if n == 0 {
        return Rpe {
            steps: 0,
            trans_mean_m: 0.0,
            trans_rmse_m: 0.0,
            rot_mean_deg: 0.0,
            rot_rmse_deg: 0.0,
        };
    }
    let k = 1.0 / n as f64;
    Rpe {
        steps: n,
        trans_mean_m: t_sum * k,
        trans_rmse_m: (t_sq * k).sqrt(),
        rot_mean_deg: r_sum * k,
        rot_rmse_deg: (r_sq * k).sqrt(),
    }
}
