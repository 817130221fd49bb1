//! Relative pose error of one-frame steps:
//! `E_i = (P_{i-1}^-1 P_i)^-1 (G_{i-1}^-1 G_i)`, the same error pose as the
//! KITTI metric uses for a segment, taken over one frame.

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

pub fn one_frame_rpe(gt: &[Pose], est: &[Pose]) -> Rpe {
    let mut n = 0usize;
    let (mut t_sum, mut t_sq, mut r_sum, mut r_sq) = (0.0, 0.0, 0.0, 0.0);
    for (g, e) in gt.windows(2).zip(est.windows(2)) {
        let error = (e[0].inverse() * e[1]).inverse() * (g[0].inverse() * g[1]);
        let t = error.t.norm();
        let r = so3::angle(&error.r).to_degrees();
        n += 1;
        t_sum += t;
        t_sq += t * t;
        r_sum += r;
        r_sq += r * r;
    }
    if n == 0 {
        return Rpe { steps: 0, trans_mean_m: 0.0, trans_rmse_m: 0.0, rot_mean_deg: 0.0, rot_rmse_deg: 0.0 };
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
