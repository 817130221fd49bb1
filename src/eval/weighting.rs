//! The weighting analysis: how much weight the composed windows of the loss
//! get, as the precision of their compounded covariance against the number of
//! compounded steps. For each window length `w` and every start, the steps'
//! covariances are compounded (first order, `first_order_propagation`), and the
//! per-axis precision of the translation and rotation blocks,
//! `|Sigma_block^-1|^(1/3)`, is averaged geometrically over the starts, then
//! divided by its value at `w = 1`.

use super::first_order_propagation::compound_first_order;
use crate::lie::Pose;
use nalgebra::{Matrix3, Matrix6};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct WeightingPoint {
    pub steps: usize,
    pub windows: usize,
    pub translation: f64,
    pub rotation: f64,
}

fn log_precision(block: &Matrix3<f64>) -> f64 {
    -block.determinant().max(f64::MIN_POSITIVE).ln() / 3.0
}

/// `relative[i]` are the steps' relative poses, `step_cov[i]` their covariances.
pub fn weighting_curve(relative: &[Pose], step_cov: &[Matrix6<f64>], max_steps: usize) -> Vec<WeightingPoint> {
    let n = relative.len().min(step_cov.len());
    let max_steps = max_steps.min(n);
    let mut log_t = vec![0.0f64; max_steps];
    let mut log_r = vec![0.0f64; max_steps];
    let mut windows = vec![0usize; max_steps];
    for start in 0..n {
        let mut pose = relative[start];
        let mut sigma = step_cov[start];
        for w in 1..=max_steps {
            if w > 1 {
                let j = start + w - 1;
                if j >= n {
                    break;
                }
                sigma = compound_first_order(&sigma, &pose, &step_cov[j]);
                pose = pose * relative[j];
            }
            log_t[w - 1] += log_precision(&sigma.fixed_view::<3, 3>(0, 0).into_owned());
            log_r[w - 1] += log_precision(&sigma.fixed_view::<3, 3>(3, 3).into_owned());
            windows[w - 1] += 1;
        }
    }
    if max_steps == 0 {
        return Vec::new();
    }
    let base_t = log_t[0] / windows[0] as f64;
    let base_r = log_r[0] / windows[0] as f64;
    (0..max_steps)
        .map(|i| WeightingPoint {
            steps: i + 1,
            windows: windows[i],
            translation: (log_t[i] / windows[i] as f64 - base_t).exp(),
            rotation: (log_r[i] / windows[i] as f64 - base_r).exp(),
        })
        .collect()
}
