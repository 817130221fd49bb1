//! The covariance that does not move: one diagonal Gaussian per axis fitted
//! to a set of step errors (the maximum-likelihood variances of zero-mean
//! errors), scored like the network's. A network whose covariances carry
//! information must beat it on held-out NLL; one that does not is a fixed
//! interval with extra steps.

use super::calibration::step_residuals;
use super::consistency::{consistency_by_window, Consistency};
use crate::lie::Pose;
use nalgebra::{Matrix6, Vector6};

/// The smallest variance kept per axis, so that an axis without error
/// (a trajectory that never moves on it) still gives a definite matrix.
const MIN_VARIANCE: f64 = 1e-18;

/// The diagonal covariance of zero-mean Gaussian errors most likely to give
/// `errors`: per axis the mean of the squared errors.
pub fn fit_constant_covariance(errors: &[Vector6<f64>]) -> Option<Matrix6<f64>> {
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let variances = Vector6::from_fn(|a, _| {
        (errors.iter().map(|e| e[a] * e[a]).sum::<f64>() / n).max(MIN_VARIANCE)
    });
    Some(Matrix6::from_diagonal(&variances))
}

/// The constant covariance fitted on the step errors of `fit` (ground
/// truth, estimate), scored on `tracks` for windows of 1..=`max_window`
/// steps as [`consistency_by_window`] scores a network's.
pub fn constant_covariance_consistency(
    fit: &[(Vec<Pose>, Vec<Pose>)],
    tracks: &[(Vec<Pose>, Vec<Pose>)],
    max_window: usize,
) -> Option<(Matrix6<f64>, Vec<Consistency>)> {
    let errors: Vec<Vector6<f64>> = fit
        .iter()
        .flat_map(|(gt, est)| step_residuals(gt, est))
        .collect();
    let sigma = fit_constant_covariance(&errors)?;
    let constant: Vec<Vec<Matrix6<f64>>> = tracks
        .iter()
        .map(|(_, est)| vec![sigma; est.len().saturating_sub(1)])
        .collect();
    let scored: Vec<(&[Pose], &[Pose], &[Matrix6<f64>])> = tracks
        .iter()
        .zip(&constant)
        .map(|((gt, est), c)| (gt.as_slice(), est.as_slice(), c.as_slice()))
        .collect();
    Some((sigma, consistency_by_window(&scored, max_window, &[])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::se3;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn the_fit_recovers_known_variances_within_sampling_error() {
        let sd = [0.02, 0.005, 0.1, 0.001, 0.003, 0.0007];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let n = 20_000;
        let errors: Vec<Vector6<f64>> = (0..n)
            .map(|_| Vector6::from_fn(|a, _| Normal::new(0.0, sd[a]).unwrap().sample(&mut rng)))
            .collect();
        let s = fit_constant_covariance(&errors).unwrap();
        for (a, want) in sd.iter().enumerate() {
            // The sample variance of n normals has relative sd sqrt(2 / n) = 1 %.
            let ratio = s[(a, a)] / (want * want);
            assert!((ratio - 1.0).abs() < 0.05, "axis {a}: {ratio}");
        }
        assert_eq!(s[(0, 1)], 0.0);
        assert!(fit_constant_covariance(&[]).is_none());
    }

    /// Errors whose size changes along the track: a covariance that follows
    /// them has a lower NLL than the constant one, which in turn is the best
    /// constant (a constant 4x too wide or narrow scores worse).
    #[test]
    fn a_covariance_that_follows_the_error_beats_the_constant_on_nll() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let steps = 4000;
        let scale = |i: usize| {
            if (i / 200).is_multiple_of(2) {
                0.002
            } else {
                0.02
            }
        };
        let mut gt = vec![Pose::identity()];
        let mut est = vec![Pose::identity()];
        let mut covs = Vec::new();
        for i in 0..steps {
            let motion = Vector6::new(0.0, 0.0, 1.0, 0.0, 0.01, 0.0);
            let step_gt = se3::exp(&motion);
            let e = Vector6::from_fn(|_, _| scale(i) * unit.sample(&mut rng));
            // e = log(T_est T_gt^-1) for the step: T_est = exp(e) T_gt.
            let step_est = se3::exp(&e) * step_gt;
            gt.push(*gt.last().unwrap() * step_gt);
            est.push(*est.last().unwrap() * step_est);
            covs.push(Matrix6::identity() * scale(i) * scale(i));
        }
        let network = consistency_by_window(&[(&gt, &est, &covs)], 1, &[]);
        let (sigma, constant) = constant_covariance_consistency(
            &[(gt.clone(), est.clone())],
            &[(gt.clone(), est.clone())],
            1,
        )
        .unwrap();
        assert!(
            network[0].gaussian_nll < constant[0].gaussian_nll - 1.0,
            "{} against {}",
            network[0].gaussian_nll,
            constant[0].gaussian_nll
        );
        for factor in [0.25, 4.0] {
            let c = vec![sigma * factor; steps];
            let other = consistency_by_window(&[(&gt, &est, &c)], 1, &[]);
            assert!(
                other[0].gaussian_nll > constant[0].gaussian_nll,
                "factor {factor}"
            );
        }
    }
}
