//! The covariance of a window of consecutive steps whose errors are
//! correlated in time. The compounding of `compound.rs` takes the steps'
//! errors as independent; a network's are not: the same bias (a speed
//! misjudged, a turn under-made) lasts over many frames, and windows
//! compounded as independent are then overconfident (docs/CALIBRATION.md).
//!
//! With `T = T_1 ... T_k`, `T_i = exp(e_i^) Tbar_i` (left perturbation), to
//! first order `T = exp(e^) Tbar` with `e = sum_i A_i e_i`,
//! `A_i = Ad(Tbar_1 ... Tbar_{i-1})`, so
//! `Cov(e) = sum_i A_i S_i A_i^T + sum_{i != j} A_i C_ij A_j^T`.
//! The first sum is the independent compounding, kept at 4th order; the
//! cross terms are added at first order, with
//! `C_ij = D_i R(|i - j|) D_j`: `D_i` the diagonal of step i's standard
//! deviations, `R(d)` the diagonal of each axis's lag-d correlation of the
//! standardised errors (`model::recalibration`), zero beyond the lags given.
//! A chain from frame 0 (`propagate_correlated`, the global covariances)
//! sums the same cross terms with `A_i = Ad(P_{i-1})`.

use super::compound::{compound_definite, propagate, semi_definite, Order};
use super::se3::Pose;
use anyhow::{bail, Result};
use nalgebra::{Matrix6, Vector6};
use std::collections::VecDeque;

/// The cross terms of a chain of correlated steps, summed as the steps
/// come: each step's `A_i D_i` is kept for as many later steps as there are
/// lags.
pub struct CrossTerms {
    lag_correlation: Vec<[f64; 6]>,
    /// `A_i D_i` of the latest steps, the newest last.
    recent: VecDeque<Matrix6<f64>>,
    sum: Matrix6<f64>,
}

impl CrossTerms {
    pub fn new(lag_correlation: &[[f64; 6]]) -> CrossTerms {
        CrossTerms {
            lag_correlation: lag_correlation.to_vec(),
            recent: VecDeque::with_capacity(lag_correlation.len() + 1),
            sum: Matrix6::zeros(),
        }
    }

    /// Adds a step of covariance `sigma` whose error moves into the chain's
    /// frame by `moved` (`Ad` of the chain before it): its cross terms with
    /// the steps before it join the sum.
    pub fn push(&mut self, moved: &Matrix6<f64>, sigma: &Matrix6<f64>) {
        if self.lag_correlation.is_empty() {
            return;
        }
        let spread =
            moved * Matrix6::from_diagonal(&Vector6::from_fn(|a, _| sigma[(a, a)].max(0.0).sqrt()));
        for (earlier, rho) in self.recent.iter().rev().zip(&self.lag_correlation) {
            let term = earlier
                * Matrix6::from_diagonal(&Vector6::from_row_slice(rho))
                * spread.transpose();
            self.sum += term + term.transpose();
        }
        self.recent.push_back(spread);
        if self.recent.len() > self.lag_correlation.len() {
            self.recent.pop_front();
        }
    }

    /// `independent` plus the cross terms, where the sum is a covariance
    /// (lag correlations no Gaussian has can make it not one: then
    /// `independent` alone).
    pub fn added_to(&self, independent: &Matrix6<f64>) -> Matrix6<f64> {
        // No lags, no cross terms: nothing to check (the streaming step's
        // hot path without a lagged recalibration).
        if self.lag_correlation.is_empty() {
            return *independent;
        }
        let total = independent + self.sum;
        if semi_definite(&total) {
            total
        } else {
            *independent
        }
    }
}

/// The covariance of `relative[0] ... relative[k-1]` given each step's
/// covariance and the correlation of the errors `lag_correlation[d - 1]`
/// (per axis `[rho; phi]`) at lag `d`. With no lags it is the independent
/// 4th-order compounding; where the cross terms would leave a matrix that
/// is not a covariance (correlations no Gaussian has), also.
pub fn window_covariance(
    step_covariances: &[Matrix6<f64>],
    relative: &[Pose],
    lag_correlation: &[[f64; 6]],
) -> Matrix6<f64> {
    assert_eq!(
        step_covariances.len(),
        relative.len(),
        "one covariance per step"
    );
    let Some(first) = step_covariances.first() else {
        return Matrix6::zeros();
    };
    let mut independent = *first;
    let mut cross = CrossTerms::new(lag_correlation);
    cross.push(&Matrix6::identity(), first);
    let mut composed = relative[0];
    for (sigma, step) in step_covariances.iter().zip(relative).skip(1) {
        independent = compound_definite(&independent, sigma, &composed, Order::Fourth);
        cross.push(&composed.adjoint(), sigma);
        composed = composed * *step;
    }
    cross.added_to(&independent)
}

/// `compound::propagate` (the covariance of every global pose, 4th order,
/// `P_0` certain) with the steps' errors correlated at the lags given.
pub fn propagate_correlated(
    global: &[Pose],
    covariances: &[Matrix6<f64>],
    lag_correlation: &[[f64; 6]],
) -> Vec<Matrix6<f64>> {
    let independent = propagate(global, covariances, Order::Fourth);
    if lag_correlation.is_empty() {
        return independent;
    }
    let mut cross = CrossTerms::new(lag_correlation);
    let mut out = Vec::with_capacity(independent.len());
    out.push(independent[0]);
    for ((prev, sigma), ind) in global.iter().zip(covariances).zip(&independent[1..]) {
        cross.push(&prev.adjoint(), sigma);
        out.push(cross.added_to(ind));
    }
    out
}

/// Every lag correlation a correlation: finite, within [-1, 1].
pub fn check_lag_correlation(lags: &[[f64; 6]]) -> Result<()> {
    for (d, lag) in lags.iter().enumerate() {
        if let Some((a, r)) = lag
            .iter()
            .enumerate()
            .find(|(_, r)| !(r.is_finite() && r.abs() <= 1.0))
        {
            bail!(
                "lag {} correlation of axis {a} is {r}: it must lie in [-1, 1]",
                d + 1
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::pose_file::chain;
    use crate::lie::se3;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    fn step(rng: &mut rand::rngs::StdRng) -> Pose {
        let xi = Vector6::new(
            0.02 * rng.random::<f64>(),
            0.01 * rng.random::<f64>(),
            0.8 + 0.2 * rng.random::<f64>(),
            0.01 * rng.random::<f64>(),
            0.05 * (rng.random::<f64>() - 0.5),
            0.01 * rng.random::<f64>(),
        );
        se3::exp(&xi)
    }

    fn diagonal(rng: &mut rand::rngs::StdRng) -> Matrix6<f64> {
        let v = [1e-6, 4e-6, 1e-3, 1e-6, 4e-6, 1e-6];
        Matrix6::from_diagonal(&Vector6::from_fn(|a, _| v[a] * (0.5 + rng.random::<f64>())))
    }

    #[test]
    fn without_lags_it_is_the_independent_compounding() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let steps: Vec<Pose> = (0..5).map(|_| step(&mut rng)).collect();
        let covs: Vec<Matrix6<f64>> = (0..5).map(|_| diagonal(&mut rng)).collect();
        let mut expected = covs[0];
        let mut composed = steps[0];
        for j in 1..5 {
            expected = compound_definite(&expected, &covs[j], &composed, Order::Fourth);
            composed = composed * steps[j];
        }
        assert_eq!(window_covariance(&covs, &steps, &[]), expected);
        let zero = vec![[0.0; 6]; 4];
        let with_zero = window_covariance(&covs, &steps, &zero);
        assert!((with_zero - expected).norm() <= 1e-18, "{with_zero}");
        assert_eq!(window_covariance(&covs[..1], &steps[..1], &zero), covs[0]);
    }

    /// Step errors drawn with the stated lag correlations (an AR(1) per
    /// axis, `rho(d) = a^d`), composed along the estimate: the window's
    /// error, whitened by the covariance, has a mean square of 6 only when
    /// the cross terms are in, and far more without them.
    #[test]
    fn correlated_errors_are_held_only_with_the_cross_terms() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let a: [f64; 6] = [0.9, 0.8, 0.95, 0.5, 0.85, 0.3];
        let k = 5;
        let lags: Vec<[f64; 6]> = (1..k)
            .map(|d| std::array::from_fn(|x| a[x].powi(d as i32)))
            .collect();
        let (mut with, mut without) = (0.0, 0.0);
        let trials = 4000;
        for _ in 0..trials {
            let steps: Vec<Pose> = (0..k).map(|_| step(&mut rng)).collect();
            let covs: Vec<Matrix6<f64>> = (0..k).map(|_| diagonal(&mut rng)).collect();
            // Standard normal AR(1) per axis, then scaled by each step's sigma.
            let mut z = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
            let mut truth = Pose::identity();
            let mut estimate = Pose::identity();
            for i in 0..k {
                if i > 0 {
                    z = Vector6::from_fn(|x, _| {
                        a[x] * z[x]
                            + (1.0 - a[x] * a[x]).sqrt() * rng.sample::<f64, _>(StandardNormal)
                    });
                }
                let e = Vector6::from_fn(|x, _| z[x] * covs[i][(x, x)].sqrt());
                truth = truth * steps[i];
                estimate = estimate * (se3::exp(&e) * steps[i]);
            }
            let r = se3::log(&(estimate * truth.inverse()));
            let nees = |s: Matrix6<f64>| (r.transpose() * s.try_inverse().unwrap() * r)[(0, 0)];
            with += nees(window_covariance(&covs, &steps, &lags));
            without += nees(window_covariance(&covs, &steps, &[]));
        }
        let (with, without) = (with / trials as f64, without / trials as f64);
        // The mean of a chi-square(6) over 4000 draws: 6 +- 0.06 (1 sd).
        assert!(
            (with - 6.0).abs() < 0.4,
            "with the cross terms: NEES {with}"
        );
        assert!(without > 12.0, "as independent: NEES {without}");
    }

    /// The global covariance of every frame is the window from frame 0 to
    /// it; without lags it is `propagate`'s.
    #[test]
    fn the_chain_from_frame_zero_is_the_window_to_each_frame() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let steps: Vec<Pose> = (0..9).map(|_| step(&mut rng)).collect();
        let covs: Vec<Matrix6<f64>> = (0..9).map(|_| diagonal(&mut rng)).collect();
        let global = chain(&steps);
        let lags = [
            [0.8, 0.9, 0.7, 0.6, 0.85, 0.3],
            [0.6, 0.8, 0.5, 0.3, 0.7, 0.1],
        ];
        let chained = propagate_correlated(&global, &covs, &lags);
        assert_eq!(chained[0], Matrix6::zeros());
        for n in 1..=9 {
            let window = window_covariance(&covs[..n], &steps[..n], &lags);
            let scale = window.norm();
            assert!((chained[n] - window).norm() <= 1e-9 * scale, "frame {n}");
        }
        assert_eq!(
            propagate_correlated(&global, &covs, &[]),
            propagate(&global, &covs, Order::Fourth)
        );
    }

    #[test]
    fn correlations_no_gaussian_has_fall_back_to_the_independent_window() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let steps: Vec<Pose> = (0..3).map(|_| step(&mut rng)).collect();
        let covs: Vec<Matrix6<f64>> = (0..3).map(|_| diagonal(&mut rng)).collect();
        // Every lag at -1: the sum of three steps would have a negative variance.
        let impossible = [[-1.0; 6], [-1.0; 6]];
        assert_eq!(
            window_covariance(&covs, &steps, &impossible),
            window_covariance(&covs, &steps, &[])
        );
    }
}
