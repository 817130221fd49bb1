//! Uncertainty calibration of per-step covariances against the true
//! per-step errors: for each axis the share of steps whose error lies outside
//! `+-k sigma`, the whole coverage curve, the mean interval width and the
//! Gaussian negative log-likelihood; and the same shares for a fixed per-axis
//! interval fitted on a validation pair (the comparison of the paper's
//! Table II).

use super::gaussian::{two_sided_coverage, two_sided_k};
use crate::lie::{se3, Pose};
use nalgebra::{Matrix6, Vector6};
use serde::Serialize;

pub const AXIS_NAMES: [&str; 6] = ["rho_x", "rho_y", "rho_z", "phi_x", "phi_y", "phi_z"];

/// The `k` of the `+-k sigma` table.
pub const TABLE_K: [f64; 3] = [1.0, 2.0, 3.0];

/// Nominal coverages of the curve: 0.01, 0.02, ..., 0.99.
pub fn curve_levels() -> Vec<f64> {
    (1..=99).map(|i| i as f64 / 100.0).collect()
}

/// Left error of each step, `r_i = log(That_i Tgt_i^-1)`, from global poses.
pub fn step_residuals(gt: &[Pose], est: &[Pose]) -> Vec<Vector6<f64>> {
    gt.windows(2)
        .zip(est.windows(2))
        .map(|(g, e)| {
            let t_est = e[0].inverse() * e[1];
            let t_gt = g[0].inverse() * g[1];
            se3::log(&(t_est * t_gt.inverse()))
        })
        .collect()
}

/// A fixed interval per axis: the sorted absolute errors of a validation set,
/// from which the half-width holding a share `p` of them is read.
#[derive(Clone, Debug)]
pub struct FixedInterval {
    sorted_abs: [Vec<f64>; 6],
}

impl FixedInterval {
    pub fn fit(residuals: &[Vector6<f64>]) -> Self {
        let sorted_abs = std::array::from_fn(|a| {
            let mut v: Vec<f64> = residuals.iter().map(|r| r[a].abs()).collect();
            v.sort_by(f64::total_cmp);
            v
        });
        Self { sorted_abs }
    }

    /// Smallest half-width that holds at least a share `p` of the validation errors.
    pub fn half_width(&self, axis: usize, p: f64) -> f64 {
        let v = &self.sorted_abs[axis];
        if v.is_empty() {
            return 0.0;
        }
        let idx = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
        v[idx]
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct AxisInterval {
    pub axis: &'static str,
    /// Share of steps (%) whose error lies outside the interval.
    pub out_of_range_pct: f64,
    /// Mean full width of the interval (m for rho, rad for phi).
    pub mean_width: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct KRow {
    pub k: f64,
    /// What a calibrated Gaussian leaves outside `+-k sigma` (%).
    pub expected_out_of_range_pct: f64,
    pub predicted: Vec<AxisInterval>,
    /// The fixed interval with the same nominal coverage, fitted on validation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixed: Option<Vec<AxisInterval>>,
}

#[derive(Clone, Debug, Serialize)]
pub struct CoverageCurve {
    pub nominal: Vec<f64>,
    /// `predicted[axis][level]`: observed share inside the interval.
    pub predicted: Vec<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixed: Option<Vec<Vec<f64>>>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    pub steps: usize,
    pub axes: Vec<&'static str>,
    pub table: Vec<KRow>,
    pub coverage: CoverageCurve,
    /// Mean over steps of `0.5 (r^T Sigma^-1 r + log|Sigma| + 6 log 2 pi)` (nats).
    pub gaussian_nll: f64,
}

/// Calibration of `covariances[i]` against `residuals[i]` (same length, every
/// matrix positive definite: checked when the file is read).
pub fn calibrate(
    residuals: &[Vector6<f64>],
    covariances: &[Matrix6<f64>],
    fixed: Option<&FixedInterval>,
) -> Calibration {
    assert_eq!(
        residuals.len(),
        covariances.len(),
        "counts are checked when the files are read"
    );
    let n = residuals.len();
    let z: Vec<[f64; 6]> = residuals
        .iter()
        .zip(covariances)
        .map(|(r, c)| std::array::from_fn(|a| r[a] / c[(a, a)].sqrt()))
        .collect();
    let share_outside = |axis: usize, k: f64| -> f64 {
        if n == 0 {
            return 0.0;
        }
        z.iter().filter(|zi| zi[axis].abs() > k).count() as f64 / n as f64
    };
    let mean_sigma: [f64; 6] = std::array::from_fn(|a| {
        if n == 0 {
            0.0
        } else {
            covariances.iter().map(|c| c[(a, a)].sqrt()).sum::<f64>() / n as f64
        }
    });
    let fixed_outside = |f: &FixedInterval, axis: usize, p: f64| -> (f64, f64) {
        let w = f.half_width(axis, p);
        let out = if n == 0 {
            0.0
        } else {
            residuals.iter().filter(|r| r[axis].abs() > w).count() as f64 / n as f64
        };
        (out, 2.0 * w)
    };

    let table = TABLE_K
        .iter()
        .map(|&k| {
            let p = two_sided_coverage(k);
            KRow {
                k,
                expected_out_of_range_pct: 100.0 * (1.0 - p),
                predicted: (0..6)
                    .map(|a| AxisInterval {
                        axis: AXIS_NAMES[a],
                        out_of_range_pct: 100.0 * share_outside(a, k),
                        mean_width: 2.0 * k * mean_sigma[a],
                    })
                    .collect(),
                fixed: fixed.map(|f| {
                    (0..6)
                        .map(|a| {
                            let (out, width) = fixed_outside(f, a, p);
                            AxisInterval {
                                axis: AXIS_NAMES[a],
                                out_of_range_pct: 100.0 * out,
                                mean_width: width,
                            }
                        })
                        .collect()
                }),
            }
        })
        .collect();

    let nominal = curve_levels();
    let predicted = (0..6)
        .map(|a| {
            nominal
                .iter()
                .map(|&p| 1.0 - share_outside(a, two_sided_k(p)))
                .collect()
        })
        .collect();
    let fixed_curve = fixed.map(|f| {
        (0..6)
            .map(|a| {
                nominal
                    .iter()
                    .map(|&p| 1.0 - fixed_outside(f, a, p).0)
                    .collect()
            })
            .collect()
    });

    let log_2pi = (2.0 * std::f64::consts::PI).ln();
    let nll_sum: f64 = residuals
        .iter()
        .zip(covariances)
        .map(|(r, c)| {
            let chol = c
                .cholesky()
                .expect("positive definite: checked when the file is read");
            let l = chol.l();
            let log_det = 2.0 * (0..6).map(|i| l[(i, i)].ln()).sum::<f64>();
            let maha = r.dot(&chol.solve(r));
            0.5 * (maha + log_det + 6.0 * log_2pi)
        })
        .sum();

    Calibration {
        steps: n,
        axes: AXIS_NAMES.to_vec(),
        table,
        coverage: CoverageCurve {
            nominal,
            predicted,
            fixed: fixed_curve,
        },
        gaussian_nll: if n == 0 { 0.0 } else { nll_sum / n as f64 },
    }
}
