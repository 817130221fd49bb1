//! One step of network output `[xi (6), s (6)]` as a pose and covariance
//! (spec "Network output": `T = exp(xi^)`, `Sigma = diag(exp s)`).

use crate::lie::{se3, Pose};
use nalgebra::{Matrix6, Vector6};

#[derive(Clone, Debug)]
pub struct StepEstimate {
    pub xi: Vector6<f64>,
    pub pose: Pose,
    pub covariance: Matrix6<f64>,
}

pub fn decode_step(out: &[f32]) -> StepEstimate {
    let xi = Vector6::from_iterator(out[..6].iter().map(|&v| v as f64));
    let var = Vector6::from_iterator(out[6..12].iter().map(|&v| (v as f64).exp()));
    StepEstimate {
        pose: se3::exp(&xi),
        xi,
        covariance: Matrix6::from_diagonal(&var),
    }
}

/// Monte Carlo dropout: the mean of the sampled tangents, and the mean
/// predicted covariance plus the spread of the samples (law of total variance).
pub fn combine_samples(samples: &[StepEstimate]) -> StepEstimate {
    let n = samples.len() as f64;
    let mean: Vector6<f64> = samples.iter().map(|s| s.xi).sum::<Vector6<f64>>() / n;
    let mut cov: Matrix6<f64> = samples.iter().map(|s| s.covariance).sum::<Matrix6<f64>>() / n;
    if samples.len() > 1 {
        for s in samples {
            let d = s.xi - mean;
            cov += d * d.transpose() / (n - 1.0);
        }
    }
    StepEstimate {
        pose: se3::exp(&mean),
        xi: mean,
        covariance: cov,
    }
}
