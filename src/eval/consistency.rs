//! Whether covariances can be trusted, measured as VIO engineers measure
//! them, for single steps and for windows of k steps compounded with the
//! engine's 4th-order SE(3) compounding:
//!
//! - per axis: coverage of the `+-1, 2, 3 sigma` intervals (ideal 68.3 /
//!   95.4 / 99.7 %), mean `z^2 = e_a^2 / Sigma_aa` (ideal 1), sharpness
//!   (median sigma) and Spearman's correlation of sigma with `|e_a|` (an
//!   interval that does not move with the error is a fixed interval);
//! - NEES `e^T S^-1 e` of the 6-D error and of its translation and rotation
//!   blocks: mean (ideal 6 and 3) and the share inside the chi-square
//!   two-sided 95 % band;
//! - the calibration curve at levels 0.05 ... 0.95, per axis from the normal
//!   CDF and jointly from the chi-square-6 CDF of the NEES, with its
//!   miscalibration area (mean |observed - expected| over the levels).
//!
//! The error is the spec's left residual `e = log(T_est T_gt^-1)`, tangent
//! `[rho; phi]` (translation in m, rotation in rad); every figure here is
//! even in `e`, so `log(T_gt T_est^-1)` gives the same.

use super::calibration::{step_residuals, AXIS_NAMES};
use super::chi_square::{chi_square_cdf, chi_square_quantile};
use super::gaussian::two_sided_k;
use crate::lie::correlated_window::window_covariance;
use crate::lie::{se3, Pose};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::Serialize;

/// Levels of the calibration curve.
pub fn curve_levels() -> Vec<f64> {
    (1..=19).map(|i| i as f64 * 0.05).collect()
}

#[derive(Clone, Debug, Serialize)]
pub struct AxisConsistency {
    pub axis: &'static str,
    /// Share of errors inside `+-1, 2, 3 sigma` (%).
    pub coverage_pct: [f64; 3],
    pub mean_z2: f64,
    /// Median sigma (m for rho, rad for phi).
    pub median_sigma: f64,
    /// Spearman's rank correlation of sigma with `|e|`; none when either is constant.
    pub spearman_sigma_error: Option<f64>,
    pub miscalibration_area: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Nees {
    pub dof: usize,
    pub mean: f64,
    /// The two-sided 95 % band of chi-square(dof).
    pub band: [f64; 2],
    /// Share of steps whose NEES lies in the band (ideal 95 %).
    pub inside_band_pct: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ConsistencyCurve {
    pub levels: Vec<f64>,
    /// `per_axis[axis][level]`: observed share inside the level's interval.
    pub per_axis: Vec<Vec<f64>>,
    /// Observed share with `chi2_6 CDF(NEES) <= level`.
    pub joint: Vec<f64>,
    pub joint_miscalibration_area: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Consistency {
    pub steps: usize,
    /// Compounded steps per error (1: single steps).
    pub window: usize,
    pub axes: Vec<AxisConsistency>,
    pub nees_6d: Nees,
    pub nees_translation: Nees,
    pub nees_rotation: Nees,
    /// Mean over errors of `0.5 (e^T S^-1 e + log|S| + 6 log 2 pi)` (nats, SI units).
    pub gaussian_nll: f64,
    pub curve: ConsistencyCurve,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

pub use super::correlation::spearman;

fn area(observed: &[f64], levels: &[f64]) -> f64 {
    mean(
        &observed
            .iter()
            .zip(levels)
            .map(|(o, l)| (o - l).abs())
            .collect::<Vec<_>>(),
    )
}

fn nees_figures(values: &[f64], dof: usize) -> Nees {
    let band = [
        chi_square_quantile(0.025, dof),
        chi_square_quantile(0.975, dof),
    ];
    let inside = values
        .iter()
        .filter(|v| **v >= band[0] && **v <= band[1])
        .count();
    Nees {
        dof,
        mean: mean(values),
        band,
        inside_band_pct: 100.0 * inside as f64 / values.len().max(1) as f64,
    }
}

/// `e^T S^-1 e` for a positive-definite S (Cholesky); none when it is not.
fn mahalanobis<const D: usize>(
    e: &nalgebra::SVector<f64, D>,
    s: &nalgebra::SMatrix<f64, D, D>,
) -> Option<f64> {
    s.cholesky().map(|c| e.dot(&c.solve(e)))
}

/// The figures of `errors[i]` against `covariances[i]` (positive definite:
/// `uvo eval` checks them when it reads the file).
pub fn consistency(
    errors: &[Vector6<f64>],
    covariances: &[Matrix6<f64>],
    window: usize,
) -> Consistency {
    let n = errors.len().min(covariances.len());
    let (errors, covariances) = (&errors[..n], &covariances[..n]);
    let levels = curve_levels();
    let sigma = |i: usize, a: usize| covariances[i][(a, a)].max(0.0).sqrt();
    // Per axis the z-scores and the observed share inside each level's
    // interval: the curve, and from it each axis's miscalibration area.
    let z: Vec<Vec<f64>> = (0..6)
        .map(|a| (0..n).map(|i| errors[i][a] / sigma(i, a)).collect())
        .collect();
    let share_inside =
        |a: usize, k: f64| z[a].iter().filter(|z| z.abs() <= k).count() as f64 / n.max(1) as f64;
    let per_axis: Vec<Vec<f64>> = (0..6)
        .map(|a| {
            levels
                .iter()
                .map(|&p| share_inside(a, two_sided_k(p)))
                .collect()
        })
        .collect();
    let axes = (0..6)
        .map(|a| {
            let inside = |k: f64| 100.0 * share_inside(a, k);
            let sigmas: Vec<f64> = (0..n).map(|i| sigma(i, a)).collect();
            let abs_err: Vec<f64> = errors.iter().map(|e| e[a].abs()).collect();
            let observed = &per_axis[a];
            AxisConsistency {
                axis: AXIS_NAMES[a],
                coverage_pct: [inside(1.0), inside(2.0), inside(3.0)],
                mean_z2: mean(&z[a].iter().map(|z| z * z).collect::<Vec<_>>()),
                median_sigma: median(&sigmas),
                spearman_sigma_error: spearman(&sigmas, &abs_err),
                miscalibration_area: area(observed, &levels),
            }
        })
        .collect();

    let nees: Vec<f64> = (0..n)
        .map(|i| mahalanobis(&errors[i], &covariances[i]).unwrap_or(f64::INFINITY))
        .collect();
    let block = |i: usize, at: usize| -> f64 {
        let e: Vector3<f64> = errors[i].fixed_rows::<3>(at).into();
        let s: Matrix3<f64> = covariances[i].fixed_view::<3, 3>(at, at).into();
        mahalanobis(&e, &s).unwrap_or(f64::INFINITY)
    };
    let translation: Vec<f64> = (0..n).map(|i| block(i, 0)).collect();
    let rotation: Vec<f64> = (0..n).map(|i| block(i, 3)).collect();
    let cdf: Vec<f64> = nees.iter().map(|v| chi_square_cdf(*v, 6)).collect();
    let joint: Vec<f64> = levels
        .iter()
        .map(|&p| cdf.iter().filter(|c| **c <= p).count() as f64 / n.max(1) as f64)
        .collect();

    let log_2pi = (2.0 * std::f64::consts::PI).ln();
    let nll: Vec<f64> = (0..n)
        .map(|i| {
            let log_det = covariances[i].determinant().ln();
            0.5 * (nees[i] + log_det + 6.0 * log_2pi)
        })
        .collect();

    Consistency {
        steps: n,
        window,
        axes,
        nees_6d: nees_figures(&nees, 6),
        nees_translation: nees_figures(&translation, 3),
        nees_rotation: nees_figures(&rotation, 3),
        gaussian_nll: mean(&nll),
        curve: ConsistencyCurve {
            per_axis,
            joint_miscalibration_area: area(&joint, &levels),
            joint,
            levels,
        },
    }
}

/// Errors and covariances of every window of `k` consecutive steps (windows
/// overlap): the composed estimate against the composed ground truth, and
/// the step covariances compounded along the estimate (4th order), with
/// the steps' errors correlated at the lags of `lag_correlation` (none:
/// independent; `lie::correlated_window`).
pub fn window_errors(
    gt: &[Pose],
    est: &[Pose],
    step_covariances: &[Matrix6<f64>],
    k: usize,
    lag_correlation: &[[f64; 6]],
) -> (Vec<Vector6<f64>>, Vec<Matrix6<f64>>) {
    let steps = step_covariances
        .len()
        .min(est.len().saturating_sub(1))
        .min(gt.len().saturating_sub(1));
    let relative: Vec<Pose> = est.windows(2).map(|w| w[0].inverse() * w[1]).collect();
    let mut errors = Vec::new();
    let mut covariances = Vec::new();
    if k == 0 || steps < k {
        return (errors, covariances);
    }
    for start in 0..=steps - k {
        let window = start..start + k;
        let composed = relative[window.clone()]
            .iter()
            .skip(1)
            .fold(relative[start], |t, r| t * *r);
        let t_gt = gt[start].inverse() * gt[start + k];
        errors.push(se3::log(&(composed * t_gt.inverse())));
        covariances.push(window_covariance(
            &step_covariances[window.clone()],
            &relative[window],
            lag_correlation,
        ));
    }
    (errors, covariances)
}

/// An axis's coverage, mean z^2, median sigma and Spearman correlation as
/// table cells (`a / b / c % | z2 | sigma | rho`).
pub fn axis_cells(a: &AxisConsistency) -> String {
    format!(
        "{:.1} / {:.1} / {:.1} % | {:.2} | {:.3e} | {}",
        a.coverage_pct[0],
        a.coverage_pct[1],
        a.coverage_pct[2],
        a.mean_z2,
        a.median_sigma,
        a.spearman_sigma_error
            .map_or("-".into(), |r| format!("{r:.2}"))
    )
}

/// How the windows' covariances treat the steps' errors, in words.
pub fn window_model(lag_correlation: &[[f64; 6]]) -> String {
    if lag_correlation.is_empty() {
        return "with the steps' errors taken as independent".into();
    }
    format!(
        "with the steps' errors correlated at lags 1-{} as the covariances' writer recorded them (`uvo recalibrate --lags`; lag 1: {})",
        lag_correlation.len(),
        lag_correlation[0]
            .iter()
            .map(|r| format!("{r:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    )
}

/// The report's tables: per window the NEES, NLL and joint calibration;
/// per axis, for single steps and the longest window, coverage, z^2,
/// sharpness and how sigma follows the error.
pub fn markdown(windows: &[Consistency], lag_correlation: &[[f64; 6]]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "Error `e = log(T_est T_gt^-1)`, tangent `[rho; phi]` (m, rad); windows of k steps compound the step covariances along the estimate (4th order) {} and compare the composed estimate with the composed ground truth.\n\n",
        window_model(lag_correlation)
    );
    s.push_str(
        "| window (steps) | errors | NEES 6-D mean (ideal 6) | in chi2(6) 95 % band | NEES translation (ideal 3) | NEES rotation (ideal 3) | NLL (nats) | joint miscalibration area |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for c in windows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {:.1} % | {:.2} | {:.2} | {:.2} | {:.3} |",
            c.window,
            c.steps,
            c.nees_6d.mean,
            c.nees_6d.inside_band_pct,
            c.nees_translation.mean,
            c.nees_rotation.mean,
            c.gaussian_nll,
            c.curve.joint_miscalibration_area
        );
    }
    let shown: Vec<&Consistency> = match (windows.first(), windows.last()) {
        (Some(a), Some(b)) if a.window != b.window => vec![a, b],
        (Some(a), _) => vec![a],
        _ => vec![],
    };
    s.push_str("\n| window | axis | within 1 / 2 / 3 sigma (ideal 68.3 / 95.4 / 99.7 %) | mean z^2 (ideal 1) | median sigma | Spearman(sigma, abs e) | miscalibration area |\n| --- | --- | --- | --- | --- | --- | --- |\n");
    for c in shown {
        for a in &c.axes {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.3} |",
                c.window,
                a.axis,
                axis_cells(a),
                a.miscalibration_area
            );
        }
    }
    s
}

/// Windows of 1 ..= this many steps: the composed windows of the uvo loss (spec, W = 5).
pub const MAX_WINDOW: usize = 5;

/// One sequence's ground truth, estimate and step covariances.
pub type Track<'a> = (&'a [Pose], &'a [Pose], &'a [Matrix6<f64>]);

/// The figures of single steps (window 1) and of compounded windows of
/// 2..=`max_window` steps, every track's errors pooled, the windows
/// compounded with the steps' `lag_correlation` (empty: independent).
pub fn consistency_by_window(
    tracks: &[Track],
    max_window: usize,
    lag_correlation: &[[f64; 6]],
) -> Vec<Consistency> {
    let mut out = Vec::new();
    for k in 1..=max_window {
        let (mut e, mut c) = (Vec::new(), Vec::new());
        for (gt, est, covs) in tracks {
            let (ek, ck) = if k == 1 {
                let r = step_residuals(gt, est);
                let n = r.len().min(covs.len());
                (r[..n].to_vec(), covs[..n].to_vec())
            } else {
                window_errors(gt, est, covs, k, lag_correlation)
            };
            e.extend(ek);
            c.extend(ck);
        }
        if !e.is_empty() {
            out.push(consistency(&e, &c, k));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::gaussian::two_sided_coverage;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    /// A random positive-definite covariance with correlated axes and
    /// variances spread over four decades, as a network's are.
    fn covariance(rng: &mut rand::rngs::StdRng) -> Matrix6<f64> {
        let a = Matrix6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal) * 0.3);
        let d = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| 10f64.powf(-4.0 + i as f64 * 0.7)));
        // Each draw's overall scale over two decades, so that sigma varies as the error does.
        let scale = 10f64.powf(rng.random_range(-1.0..1.0));
        let m = d.map(f64::sqrt) * (Matrix6::identity() + a);
        m * m.transpose() * scale
    }

    fn draw(rng: &mut rand::rngs::StdRng, s: &Matrix6<f64>) -> Vector6<f64> {
        let l = s.cholesky().unwrap().l();
        l * Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal))
    }

    fn sample(n: usize, scale_of_truth: f64) -> (Vec<Vector6<f64>>, Vec<Matrix6<f64>>) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(42);
        let covs: Vec<Matrix6<f64>> = (0..n).map(|_| covariance(&mut rng)).collect();
        let errors = covs
            .iter()
            .map(|c| draw(&mut rng, &(c * scale_of_truth)))
            .collect();
        (errors, covs)
    }

    #[test]
    fn gaussian_errors_from_the_stated_covariances_give_the_ideal_figures() {
        let n = 20_000;
        let (e, c) = sample(n, 1.0);
        let r = consistency(&e, &c, 1);
        // Binomial sampling error of a share p over n: sqrt(p (1 - p) / n) ~ 0.33 %
        // at p = 0.683; 4 standard errors.
        for a in &r.axes {
            for (got, ideal) in a.coverage_pct.iter().zip([68.27, 95.45, 99.73]) {
                let se = 100.0 * ((ideal / 100.0) * (1.0 - ideal / 100.0) / n as f64).sqrt();
                assert!(
                    (got - ideal).abs() < 4.0 * se + 0.01,
                    "{}: {got} vs {ideal}",
                    a.axis
                );
            }
            // z^2 of a unit normal has variance 2: standard error sqrt(2 / n).
            assert!(
                (a.mean_z2 - 1.0).abs() < 4.0 * (2.0 / n as f64).sqrt(),
                "{}: {}",
                a.axis,
                a.mean_z2
            );
            assert!(
                a.miscalibration_area < 0.01,
                "{}: {}",
                a.axis,
                a.miscalibration_area
            );
            // Errors drawn with their sigma follow it.
            assert!(a.spearman_sigma_error.unwrap() > 0.3, "{}", a.axis);
        }
        // chi2(d) has variance 2d.
        assert!(
            (r.nees_6d.mean - 6.0).abs() < 4.0 * (12.0 / n as f64).sqrt(),
            "{}",
            r.nees_6d.mean
        );
        for b in [&r.nees_translation, &r.nees_rotation] {
            assert!(
                (b.mean - 3.0).abs() < 4.0 * (6.0 / n as f64).sqrt(),
                "{}",
                b.mean
            );
            assert!(
                (b.inside_band_pct - 95.0).abs() < 4.0 * 100.0 * (0.95f64 * 0.05 / n as f64).sqrt()
            );
        }
        assert!(r.curve.joint_miscalibration_area < 0.01);
        for (o, l) in r.curve.joint.iter().zip(&r.curve.levels) {
            assert!((o - l).abs() < 0.015, "joint curve at {l}: {o}");
        }
    }

    #[test]
    fn covariances_too_wide_or_too_narrow_move_the_figures_the_predicted_way() {
        let n = 5_000;
        // Truth four times the stated covariance: the stated sigma is half the
        // true one, so z = 2 z_true, mean z^2 = 4, +-1 sigma holds P(|z| < 0.5).
        let (e, c) = sample(n, 4.0);
        let narrow = consistency(&e, &c, 1);
        let expected = 100.0 * two_sided_coverage(0.5);
        for a in &narrow.axes {
            assert!((a.mean_z2 - 4.0).abs() < 0.3, "{}", a.mean_z2);
            assert!(
                (a.coverage_pct[0] - expected).abs() < 2.5,
                "{} vs {expected}",
                a.coverage_pct[0]
            );
        }
        assert!((narrow.nees_6d.mean - 24.0).abs() < 1.0);
        // Truth a quarter: z = z_true / 2, +-1 sigma holds P(|z| < 2), NEES a quarter.
        let (e, c) = sample(n, 0.25);
        let wide = consistency(&e, &c, 1);
        let expected = 100.0 * two_sided_coverage(2.0);
        for a in &wide.axes {
            assert!((a.mean_z2 - 0.25).abs() < 0.03);
            assert!(
                (a.coverage_pct[0] - expected).abs() < 1.2,
                "{} vs {expected}",
                a.coverage_pct[0]
            );
            assert!(a.coverage_pct[2] > 99.99, "+-3 sigma holds +-6 true sigma");
        }
        assert!((wide.nees_6d.mean - 1.5).abs() < 0.1);
        // The NLL is lowest for the true covariance.
        let (e, c) = sample(n, 1.0);
        let right = consistency(&e, &c, 1).gaussian_nll;
        let scaled =
            |f: f64| consistency(&e, &c.iter().map(|m| m * f).collect::<Vec<_>>(), 1).gaussian_nll;
        assert!(right < scaled(2.0) && right < scaled(0.5));
    }

    #[test]
    fn a_constant_sigma_does_not_follow_the_error() {
        let (e, _) = sample(2_000, 1.0);
        let fixed = vec![Matrix6::identity() * 1e-2; e.len()];
        let r = consistency(&e, &fixed, 1);
        assert!(r.axes.iter().all(|a| a.spearman_sigma_error.is_none()));
        assert!(
            (spearman(&[1.0, 2.0, 2.0, 5.0], &[0.1, 0.4, 0.4, 9.0]).unwrap() - 1.0).abs() < 1e-12
        );
    }

    /// Windows of steps whose errors last (an AR(1) of 0.9 on every axis):
    /// compounded as independent they are overconfident; with the lag
    /// correlations they hold the composed error as steps do.
    #[test]
    fn windows_of_correlated_errors_are_held_with_their_lags() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let a: f64 = 0.9;
        let c: Matrix6<f64> =
            Matrix6::from_diagonal(&Vector6::new(4e-4, 1e-4, 2.5e-3, 1e-6, 4e-6, 1e-6));
        let step = se3::exp(&Vector6::new(0.0, 0.0, 1.0, 0.0, 0.01, 0.0));
        let (mut gt, mut est, mut covs) = (vec![Pose::identity()], vec![Pose::identity()], vec![]);
        let mut z = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        for i in 0..4_000 {
            z = z * a
                + Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal))
                    * (1.0 - a * a).sqrt();
            let e = Vector6::from_fn(|x, _| z[x] * c[(x, x)].sqrt());
            gt.push(gt[i] * step);
            est.push(est[i] * (se3::exp(&e) * step));
            covs.push(c);
        }
        let lags: Vec<[f64; 6]> = (1..5).map(|d| [a.powi(d); 6]).collect();
        let with = consistency_by_window(&[(&gt, &est, &covs)], 5, &lags);
        let without = consistency_by_window(&[(&gt, &est, &covs)], 5, &[]);
        assert!(
            (with[0].nees_6d.mean - without[0].nees_6d.mean).abs() < 1e-12,
            "steps alike"
        );
        for (w, i) in with.iter().zip(&without).skip(1) {
            assert!(
                (w.nees_6d.mean - 6.0).abs() < 0.8,
                "window {} with the lags: NEES {}",
                w.window,
                w.nees_6d.mean
            );
            assert!(
                i.nees_6d.mean > 8.0,
                "window {} as independent: {}",
                i.window,
                i.nees_6d.mean
            );
        }
        assert!(
            without[4].nees_6d.mean > 15.0,
            "{}",
            without[4].nees_6d.mean
        );
    }

    /// Windows: steps perturbed by left noise of their stated covariance;
    /// the compounded covariance holds the composed error as a single step's does.
    #[test]
    fn compounded_windows_hold_the_composed_error() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let n = 3_000;
        let mut gt = vec![Pose::identity()];
        let mut est = vec![Pose::identity()];
        let mut covs = Vec::new();
        for i in 0..n {
            let step = se3::exp(&Vector6::new(
                0.01 * (i as f64 * 0.1).sin(),
                0.0,
                1.0,
                0.002,
                0.02 * (i as f64 * 0.05).cos(),
                0.0,
            ));
            let c = Matrix6::from_diagonal(&Vector6::new(4e-4, 1e-4, 2.5e-3, 1e-6, 4e-6, 1e-6));
            let noisy = se3::exp(&draw(&mut rng, &c)) * step;
            gt.push(gt[i] * step);
            est.push(est[i] * noisy);
            covs.push(c);
        }
        let by = consistency_by_window(&[(&gt, &est, &covs)], 5, &[]);
        assert_eq!(
            by.iter().map(|c| c.window).collect::<Vec<_>>(),
            [1, 2, 3, 4, 5]
        );
        for c in &by {
            assert!(
                (c.nees_6d.mean - 6.0).abs() < 0.35,
                "window {}: NEES {}",
                c.window,
                c.nees_6d.mean
            );
            for a in &c.axes {
                assert!(
                    (a.coverage_pct[0] - 68.27).abs() < 3.5,
                    "window {} {}: {}",
                    c.window,
                    a.axis,
                    a.coverage_pct[0]
                );
            }
        }
    }
}
