//! TUM trajectory files: `poses.tum`, the 8 columns evo reads
//! (`t tx ty tz qx qy qz qw`, one space between), and `poses_cov.tum`, the
//! 20 columns of OpenVINS's ov_eval (`ov_eval/src/utils/Loader.cpp`, written
//! by its `Recorder.h`): the same 8, then the orientation covariance's upper
//! triangle `Pr11 Pr12 Pr13 Pr22 Pr23 Pr33`, then the position covariance's
//! `Pt11 Pt12 Pt13 Pt22 Pt23 Pt33` (orientation BEFORE position, the
//! opposite of ROS's order; the cross terms are not in the file). ov_eval
//! skips lines starting with `#` and splits on single spaces.
//!
//! Frames: the pose of `base_link` in `odom` (REP-103), as on `/uvo/pose`.
//! The position covariance is in `odom`'s axes; the orientation covariance
//! in `base_link`'s, because ov_eval's NEES takes the orientation error as
//! `-Log(R_gt R_est^T)` of JPL quaternions, i.e. `R_gt = R_est exp(d^)`
//! (`ov_eval/src/calc/ResultTrajectory.cpp`).
//!
//! Numbers are written in Rust's shortest round-trip form, so the files
//! read back to the same f64 that went into the MCAP; times with 9
//! decimals (nanoseconds, the resolution of a ROS stamp).

use super::ros_frame::{orientation_covariance_in_body, position_covariance, quaternion_xyzw};
use crate::lie::Pose;
use nalgebra::{Matrix3, Matrix6};

/// The header line ov_eval's recorder writes (a comment to both readers).
pub const OV_EVAL_HEADER: &str =
    "# timestamp(s) tx ty tz qx qy qz qw Pr11 Pr12 Pr13 Pr22 Pr23 Pr33 Pt11 Pt12 Pt13 Pt22 Pt23 Pt33";

/// Columns of a `poses.tum` line.
pub const TUM_COLUMNS: usize = 8;
/// Columns of a `poses_cov.tum` line.
pub const OV_EVAL_COLUMNS: usize = 20;

fn push_pose(line: &mut String, time: f64, pose: &Pose) {
    line.push_str(&format!("{time:.9}"));
    let q = quaternion_xyzw(&pose.r);
    for v in [pose.t.x, pose.t.y, pose.t.z, q[0], q[1], q[2], q[3]] {
        line.push_str(&format!(" {}", number(v)));
    }
}

/// Shortest round-trip text of `v` (`-0` as `0`).
pub fn number(v: f64) -> String {
    let v = if v == 0.0 { 0.0 } else { v };
    format!("{v:e}")
}

fn upper_triangle_3(m: &Matrix3<f64>) -> [f64; 6] {
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 2)],
    ]
}

/// `poses.tum`: one line per frame, `t tx ty tz qx qy qz qw`, no header.
pub fn format_tum(times: &[f64], poses: &[Pose]) -> String {
    assert_eq!(times.len(), poses.len(), "one time per pose");
    let mut s = String::with_capacity(poses.len() * 160);
    for (t, p) in times.iter().zip(poses) {
        push_pose(&mut s, *t, p);
        s.push('\n');
    }
    s
}

/// `poses_cov.tum`: ov_eval's header, then one line per frame of
/// [`OV_EVAL_COLUMNS`] numbers from the ROS pose covariances `ros`
/// (`(x, y, z, rot X, Y, Z)` in `odom`, as on `/uvo/pose`).
pub fn format_tum_with_covariance(times: &[f64], poses: &[Pose], ros: &[Matrix6<f64>]) -> String {
    assert_eq!(times.len(), poses.len(), "one time per pose");
    assert_eq!(ros.len(), poses.len(), "one covariance per pose");
    let mut s = String::with_capacity(poses.len() * 400);
    s.push_str(OV_EVAL_HEADER);
    s.push('\n');
    for ((t, p), c) in times.iter().zip(poses).zip(ros) {
        push_pose(&mut s, *t, p);
        let orientation = orientation_covariance_in_body(c, p);
        let position = position_covariance(c);
        for v in upper_triangle_3(&orientation)
            .iter()
            .chain(&upper_triangle_3(&position))
        {
            s.push_str(&format!(" {}", number(*v)));
        }
        s.push('\n');
    }
    s
}
