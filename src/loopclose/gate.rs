//! Verification of a loop candidate (i, j): the network's pose for the image
//! pair must agree with what the odometry says lies between frames i and j,
//! within both uncertainties, and must be a short hop (a revisit is close).
//!
//! Both poses estimate `P_i^-1 P_j` with left perturbations, `Z = exp(e1^) T`
//! and `O = exp(e2^) T`, so `log(Z O^-1) ~ e1 - e2` has covariance
//! `Sigma_Z + Sigma_O` to first order; its squared Mahalanobis distance is
//! chi-square(6) distributed when both covariances are right. The paper adds
//! its detector's loops without this test; [`LoopGate::without_consistency`]
//! does the same (the distance is still computed and reported), for
//! odometry whose compounded covariance does not hold its drift.

use super::chi_square::quantile6;
use crate::lie::correlated_window::propagate_correlated;
use crate::lie::pose_file::chain;
use crate::lie::{se3, Pose};
use anyhow::{bail, Result};
use nalgebra::Matrix6;

/// The odometry-implied pose `P_i^-1 P_j` and its covariance (4th-order
/// compounding of the steps i+1..j, frame i taken as certain, the steps'
/// errors correlated at `lag_correlation`, `lie::correlated_window`).
/// `steps[k]` is the relative pose of step k+1 (frame k -> k+1), `covs[k]` its covariance.
pub fn odometry_between(
    steps: &[Pose],
    covs: &[Matrix6<f64>],
    i: usize,
    j: usize,
    lag_correlation: &[[f64; 6]],
) -> (Pose, Matrix6<f64>) {
    assert!(
        i < j && j <= steps.len() && steps.len() == covs.len(),
        "frames {i} < {j} within {} steps",
        steps.len()
    );
    let poses = chain(&steps[i..j]);
    let sigma = propagate_correlated(&poses, &covs[i..j], lag_correlation);
    (
        *poses.last().expect("at least one step"),
        *sigma.last().expect("at least one step"),
    )
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopGate {
    /// Largest accepted squared Mahalanobis distance.
    pub threshold: f64,
    /// Largest accepted translation of the loop pose (m).
    pub max_translation: f64,
    /// Whether a candidate beyond `threshold` is rejected as inconsistent.
    pub consistency: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Accepted,
    /// The loop pose translates further than the gate allows.
    TooFar,
    /// The loop pose and the odometry disagree beyond their uncertainties.
    Inconsistent,
    /// The summed covariance is not positive definite or not finite.
    Unusable,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GateResult {
    pub verdict: Verdict,
    /// `r^T (Sigma_Z + Sigma_O)^-1 r`, `r = log(Z O^-1)` (NaN when unusable).
    pub mahalanobis_sq: f64,
    pub translation: f64,
}

impl LoopGate {
    /// The gate at the `probability` quantile of chi-square(6).
    pub fn new(probability: f64, max_translation: f64) -> Result<Self> {
        let Some(threshold) = quantile6(probability) else {
            bail!("gate probability must lie strictly between 0 and 1, got {probability}");
        };
        if !(max_translation > 0.0 && max_translation.is_finite()) {
            bail!("largest loop translation must be a positive number of metres, got {max_translation}");
        }
        Ok(LoopGate {
            threshold,
            max_translation,
            consistency: true,
        })
    }

    /// The same gate accepting a loop however far it lies from the odometry
    /// (still within the largest translation, with a usable covariance).
    pub fn without_consistency(self) -> Self {
        LoopGate {
            consistency: false,
            ..self
        }
    }

    /// Whether a checked loop agrees with the odometry within the threshold,
    /// whether or not this gate rejects by it.
    pub fn is_consistent(&self, result: &GateResult) -> bool {
        result.mahalanobis_sq <= self.threshold
    }

    pub fn check(
        &self,
        loop_pose: &Pose,
        loop_cov: &Matrix6<f64>,
        odometry_pose: &Pose,
        odometry_cov: &Matrix6<f64>,
    ) -> GateResult {
        let translation = loop_pose.t.norm();
        let r = se3::log(&(loop_pose * &odometry_pose.inverse()));
        let sum = loop_cov + odometry_cov;
        let mahalanobis_sq = match (sum.iter().all(|v| v.is_finite()), sum.cholesky()) {
            (true, Some(ch)) => r.dot(&ch.solve(&r)),
            _ => f64::NAN,
        };
        let verdict = if !mahalanobis_sq.is_finite() {
            Verdict::Unusable
        } else if translation.is_nan() || translation > self.max_translation {
            Verdict::TooFar
        } else if self.consistency && mahalanobis_sq > self.threshold {
            Verdict::Inconsistent
        } else {
            Verdict::Accepted
        };
        GateResult {
            verdict,
            mahalanobis_sq,
            translation,
        }
    }
}
