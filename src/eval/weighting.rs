//! The weighting analysis: how much weight the composed windows of the loss
//! get, as the precision of their compounded covariance against the number of
//! compounded steps. For each window length `w` and every start, the steps'
//! covariances are compounded (4th order, `lie::compound`, as the loss does),
//! and the per-axis precision of the translation and rotation blocks,
//! `|Sigma_block^-1|^(1/3)`, is averaged geometrically over the starts, then
//! divided by its value at `w = 1`. Windows whose compounded covariance is
//! no longer finite (absurd step covariances overflow) are left out of the
//! average; `windows` counts those that remain.

use crate::lie::compound::{compound, Order};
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

/// `ln |block^-1|^(1/3)`, computed on the block scaled to unit size so that
/// the determinant of a huge or tiny (finite) block does not overflow.
/// A singular block counts as determinant `f64::MIN_POSITIVE` in unit scale.
/// `None` when the block is not finite.
fn log_precision(block: &Matrix3<f64>) -> Option<f64> {
    if !block.iter().all(|v| v.is_finite()) {
        return None;
    }
    let scale = block.amax();
    if scale == 0.0 {
        return Some(-f64::MIN_POSITIVE.ln() / 3.0);
    }
    let unit_det = (block / scale).determinant().max(f64::MIN_POSITIVE);
    Some(-(unit_det.ln() / 3.0 + scale.ln()))
}

/// `relative[i]` are the steps' relative poses, `step_cov[i]` their covariances.
pub fn weighting_curve(
    relative: &[Pose],
    step_cov: &[Matrix6<f64>],
    max_steps: usize,
) -> Vec<WeightingPoint> {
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
                sigma = compound(&sigma, &step_cov[j], &pose, Order::Fourth);
                pose = pose * relative[j];
            }
            let t = log_precision(&sigma.fixed_view::<3, 3>(0, 0).into_owned());
            let r = log_precision(&sigma.fixed_view::<3, 3>(3, 3).into_owned());
            match (t, r) {
                (Some(t), Some(r)) => {
                    log_t[w - 1] += t;
                    log_r[w - 1] += r;
                    windows[w - 1] += 1;
                }
                // Longer windows from this start only grow further.
                _ => break,
            }
        }
    }
    if max_steps == 0 {
        return Vec::new();
    }
    // With no finite window of one step there is nothing to normalise by:
    // the points are NaN (null in JSON) and the figure leaves them out.
    let mean = |sum: f64, count: usize| {
        if count > 0 {
            sum / count as f64
        } else {
            f64::NAN
        }
    };
    let base_t = mean(log_t[0], windows[0]);
    let base_r = mean(log_r[0], windows[0]);
    (0..max_steps)
        .map(|i| WeightingPoint {
            steps: i + 1,
            windows: windows[i],
            translation: (mean(log_t[i], windows[i]) - base_t).exp(),
            rotation: (mean(log_r[i], windows[i]) - base_r).exp(),
        })
        .collect()
}
