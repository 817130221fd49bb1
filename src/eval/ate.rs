//! Absolute trajectory error: RMSE of positions after an alignment.

use super::umeyama::{umeyama, Similarity, UmeyamaError};
use crate::lie::Pose;
use nalgebra::Vector3;
use serde::Serialize;

/// How the estimate is aligned to the ground truth before the ATE.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Alignment {
    /// No alignment: both trajectories start in frame 0.
    None,
    /// Rotation and translation (Umeyama without scale).
    Se3,
    /// Rotation, translation and scale (Umeyama with scale).
    Sim3,
}

impl Alignment {
    pub fn name(self) -> &'static str {
        match self {
            Alignment::None => "none",
            Alignment::Se3 => "se3",
            Alignment::Sim3 => "sim3",
        }
    }
}

/// The alignment that maps the estimate's positions onto the ground truth's.
pub fn fit_alignment(
    gt: &[Pose],
    est: &[Pose],
    alignment: Alignment,
) -> Result<Similarity, UmeyamaError> {
    let x: Vec<Vector3<f64>> = est.iter().map(|p| p.t).collect();
    let y: Vec<Vector3<f64>> = gt.iter().map(|p| p.t).collect();
    match alignment {
        Alignment::None => Ok(Similarity::identity()),
        Alignment::Se3 => umeyama(&x, &y, false),
        Alignment::Sim3 => umeyama(&x, &y, true),
    }
}

/// RMSE (m) of `|S p_est - p_gt|` over all frames.
pub fn ate_rmse(gt: &[Pose], est: &[Pose], s: &Similarity) -> f64 {
    if gt.is_empty() {
        return 0.0;
    }
    let sum: f64 = gt
        .iter()
        .zip(est)
        .map(|(g, e)| (s.apply(&e.t) - g.t).norm_squared())
        .sum();
    (sum / gt.len() as f64).sqrt()
}
