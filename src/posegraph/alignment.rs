//! Absolute trajectory error after the best rigid alignment (rotation and
//! translation, no scale: Kabsch, which is Umeyama's method without scale),
//! used to compare a solved graph with ground truth.

use crate::lie::Pose;
use anyhow::{bail, Result};
use nalgebra::{Matrix3, Vector3};

/// The rigid transform `(R, t)` minimising `sum |R a_k + t - b_k|^2`.
pub fn rigid_alignment(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Pose {
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for (x, y) in a.iter().zip(b) {
        cov += (y - cb) * (x - ca).transpose();
    }
    let svd = cov.svd(true, true);
    let u = svd.u.expect("svd with u");
    let v_t = svd.v_t.expect("svd with v");
    // Guard against a reflection when the points are nearly planar.
    let sign = (u * v_t).determinant().signum();
    let s = Matrix3::from_diagonal(&Vector3::new(
        1.0,
        1.0,
        if sign == 0.0 { 1.0 } else { sign },
    ));
    let r = u * s * v_t;
    Pose::new(r, cb - r * ca)
}

/// RMSE of positions after rigidly aligning `estimate` onto `truth`.
pub fn aligned_ate(estimate: &[Pose], truth: &[Pose]) -> Result<f64> {
    if estimate.len() != truth.len() {
        bail!(
            "trajectory lengths differ: {} estimated poses, {} true poses",
            estimate.len(),
            truth.len()
        );
    }
    if estimate.is_empty() {
        bail!("empty trajectories");
    }
    let a: Vec<Vector3<f64>> = estimate.iter().map(|p| p.t).collect();
    let b: Vec<Vector3<f64>> = truth.iter().map(|p| p.t).collect();
    let align = rigid_alignment(&a, &b);
    let sq: f64 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (align.transform_point(x) - y).norm_squared())
        .sum();
    Ok((sq / a.len() as f64).sqrt())
}
