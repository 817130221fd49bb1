//! Uncertainty calibration on synthetic errors drawn from known Gaussians:
//! the shares outside +-k sigma, the coverage curve, the widths and the NLL
//! match their theoretical values; a mis-scaled covariance and a fixed
//! interval behave as theory says.

use crate::eval_common;
use eval_common::{diag_cov, noisy_trajectory, SIGMA};
use nalgebra::{Matrix6, Vector6};
use uvo::eval::calibration::{calibrate, curve_levels, step_residuals, FixedInterval};
use uvo::eval::gaussian::{erf, two_sided_coverage, two_sided_k};

const STEPS: usize = 20000;

/// Four standard errors of a share `p` estimated from `STEPS` samples.
fn tolerance(p: f64) -> f64 {
    4.0 * (p * (1.0 - p) / STEPS as f64).sqrt()
}

#[test]
fn the_gaussian_helpers_match_tabulated_values() {
    assert!((erf(1.0) - 0.842_700_792_949_715).abs() < 2e-7);
    assert!((erf(-0.5) + 0.520_499_877_813_047).abs() < 2e-7);
    assert!(erf(0.0).abs() < 2e-7);
    assert!((two_sided_coverage(1.0) - 0.682_689_492_137_086).abs() < 2e-7);
    assert!((two_sided_coverage(3.0) - 0.997_300_203_936_740).abs() < 2e-7);
    assert!((two_sided_k(0.95) - 1.959_963_984_540_054).abs() < 1e-5);
    assert!((two_sided_k(0.5) - 0.674_489_750_196_082).abs() < 1e-5);
}

#[test]
fn residuals_are_the_drawn_left_errors() {
    let n = noisy_trajectory(500, &SIGMA, 11);
    let r = step_residuals(&n.gt, &n.est);
    assert_eq!(r.len(), 500);
    for (a, b) in r.iter().zip(&n.eps) {
        assert!((a - b).abs().max() < 1e-9, "{a} vs {b}");
    }
}

#[test]
fn calibrated_covariances_give_the_theoretical_coverage() {
    let n = noisy_trajectory(STEPS, &SIGMA, 21);
    let r = step_residuals(&n.gt, &n.est);
    let covs = vec![diag_cov(&SIGMA); STEPS];
    let c = calibrate(&r, &covs, None);
    assert_eq!(c.steps, STEPS);
    for row in &c.table {
        let expected = 1.0 - two_sided_coverage(row.k);
        assert!((row.expected_out_of_range_pct / 100.0 - expected).abs() < 1e-6);
        for (a, ax) in row.predicted.iter().enumerate() {
            let got = ax.out_of_range_pct / 100.0;
            assert!(
                (got - expected).abs() < tolerance(expected),
                "k {} axis {}: {got} vs {expected}",
                row.k,
                ax.axis
            );
            assert!((ax.mean_width - 2.0 * row.k * SIGMA[a]).abs() < 1e-12);
        }
        assert!(row.fixed.is_none());
    }
    // The whole curve lies on the diagonal.
    for axis in &c.coverage.predicted {
        for (p, got) in curve_levels().iter().zip(axis) {
            assert!((got - p).abs() < tolerance(*p), "{got} vs {p}");
        }
    }
    // E[nll] = 0.5 (6 + log|Sigma| + 6 log 2 pi); the sample mean's spread is
    // sqrt(0.5 * 6 / 2) / sqrt(N) per step (chi-square with 6 dof).
    let log_det: f64 = SIGMA.iter().map(|s| 2.0 * s.ln()).sum();
    let expected = 0.5 * (6.0 + log_det + 6.0 * (2.0 * std::f64::consts::PI).ln());
    let spread = (0.5f64 * 6.0 / 2.0).sqrt() / (STEPS as f64).sqrt();
    assert!(
        (c.gaussian_nll - expected).abs() < 4.0 * spread,
        "{} vs {expected}",
        c.gaussian_nll
    );
}

#[test]
fn overconfident_covariances_leave_the_predicted_share_outside() {
    // The reported sigma is half the true one: +-k sigma_reported holds the
    // share of +-k/2 true sigma.
    let n = noisy_trajectory(STEPS, &SIGMA, 31);
    let r = step_residuals(&n.gt, &n.est);
    let half: [f64; 6] = std::array::from_fn(|a| SIGMA[a] * 0.5);
    let c = calibrate(&r, &vec![diag_cov(&half); STEPS], None);
    for row in &c.table {
        let expected = 1.0 - two_sided_coverage(row.k / 2.0);
        for ax in &row.predicted {
            let got = ax.out_of_range_pct / 100.0;
            assert!(
                (got - expected).abs() < tolerance(expected),
                "k {}: {got} vs {expected}",
                row.k
            );
        }
    }
}

#[test]
fn full_covariances_are_used_in_the_likelihood() {
    // Correlated errors: eps = L z with a full L. The NLL with the full
    // covariance is the Gaussian's; with its diagonal alone it is worse.
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
    let l = Matrix6::from_fn(|i, j| {
        if j <= i {
            if i == j {
                0.01
            } else {
                0.006
            }
        } else {
            0.0
        }
    });
    let cov = l * l.transpose();
    let r: Vec<Vector6<f64>> = (0..STEPS)
        .map(|_| {
            let z = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
            l * z
        })
        .collect();
    let full = calibrate(&r, &vec![cov; STEPS], None);
    let diag = calibrate(
        &r,
        &vec![Matrix6::from_diagonal(&cov.diagonal()); STEPS],
        None,
    );
    let expected = 0.5 * (6.0 + cov.determinant().ln() + 6.0 * (2.0 * std::f64::consts::PI).ln());
    assert!(
        (full.gaussian_nll - expected).abs() < 0.05,
        "{} vs {expected}",
        full.gaussian_nll
    );
    assert!(diag.gaussian_nll > full.gaussian_nll + 0.1);
}

#[test]
fn a_fixed_interval_fitted_on_validation_holds_its_nominal_share() {
    let val = noisy_trajectory(STEPS, &SIGMA, 51);
    let test = noisy_trajectory(STEPS, &SIGMA, 52);
    let fixed = FixedInterval::fit(&step_residuals(&val.gt, &val.est));
    let r = step_residuals(&test.gt, &test.est);
    let c = calibrate(&r, &vec![diag_cov(&SIGMA); STEPS], Some(&fixed));
    for row in &c.table {
        let expected = 1.0 - two_sided_coverage(row.k);
        let fixed_row = row.fixed.as_ref().expect("fitted");
        for (a, ax) in fixed_row.iter().enumerate() {
            let got = ax.out_of_range_pct / 100.0;
            // Two samples (validation and test) contribute sampling error.
            assert!(
                (got - expected).abs() < 1.5 * tolerance(expected),
                "k {}: {got} vs {expected}",
                row.k
            );
            // Its width estimates 2 k sigma from the validation quantile.
            assert!(
                (ax.mean_width / (2.0 * row.k * SIGMA[a]) - 1.0).abs() < 0.06,
                "{} axis {a}",
                ax.mean_width
            );
        }
    }
    let curve = c.coverage.fixed.as_ref().expect("fitted");
    assert_eq!(curve.len(), 6);
    assert_eq!(curve[0].len(), curve_levels().len());
}
