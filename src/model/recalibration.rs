//! A recalibration of a model's covariances fitted on held-out data
//! (`uvo recalibrate`), stored in the checkpoint's metadata under
//! `uvo_recalibration` and applied by every reader of the checkpoint
//! (`uvo infer`, `Odometry`, `uvo odometry`, `uvo loopclose`, `uvo demo`;
//! each has `--no-recalibration`).
//!
//! Per-axis sigma scaling: `S' = D S D`, `D = diag(d)`, with
//! `d_a^2 = mean_i(e_{i,a}^2 / S_{i,aa})` over the fitting steps, so that
//! every axis's mean `z^2` there is 1; correlations are kept. It corrects an
//! interval that is too wide or too narrow on an axis, not one that does not
//! move with the error (a scaling keeps every rank).
//!
//! The correlation of the errors in time: per axis and lag `d = 1..L`,
//! `r_a(d) = sum_t z_{t,a} z_{t+d,a} / sum_t z_{t,a}^2` over the fitting
//! sequences (`z = e / sigma`, not centred: a lasting bias is what it
//! measures), which windows of consecutive steps compound with
//! (`lie::correlated_window`). Dividing every lag by the same sum keeps the
//! correlations of any window of at most `L + 1` steps a covariance.

use anyhow::{bail, Context, Result};
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// Metadata key of the recalibration in a checkpoint.
pub const RECALIBRATION_KEY: &str = "uvo_recalibration";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recalibration {
    /// `d` per axis `[rho_x .. phi_z]`: each sigma is multiplied by it.
    pub sigma_scale: [f64; 6],
    /// Steps it was fitted on.
    pub steps: usize,
    /// What it was fitted on (data and sequences), for the record.
    pub fitted_on: String,
    /// Per axis, the correlation of the standardised step errors at lags
    /// 1, 2, ... (`lag_correlation[d - 1]`); empty: steps independent (and
    /// every recalibration written before it was fitted).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lag_correlation: Vec<[f64; 6]>,
}

impl Recalibration {
    /// Fits the per-axis scale to errors `e_i = log(T_est T_gt^-1)` and the
    /// model's covariances of the same steps.
    pub fn fit(
        errors: &[Vector6<f64>],
        covariances: &[Matrix6<f64>],
        fitted_on: String,
    ) -> Result<Recalibration> {
        if errors.len() != covariances.len() || errors.is_empty() {
            bail!(
                "recalibration needs one covariance per error and at least one step ({} errors, {} covariances)",
                errors.len(),
                covariances.len()
            );
        }
        let n = errors.len() as f64;
        let mut sigma_scale = [0.0; 6];
        for (a, d) in sigma_scale.iter_mut().enumerate() {
            let z2 = errors
                .iter()
                .zip(covariances)
                .map(|(e, s)| e[a] * e[a] / s[(a, a)])
                .sum::<f64>()
                / n;
            *d = z2.sqrt();
        }
        let r = Recalibration {
            sigma_scale,
            steps: errors.len(),
            fitted_on,
            lag_correlation: Vec::new(),
        };
        r.check().context("the fitting steps' covariances")?;
        Ok(r)
    }

    /// Fits the lag correlations `1..=max_lag` of the errors of each
    /// sequence in `sequences` (its errors and covariances, in frame order),
    /// pooled; a scale per axis does not change them.
    pub fn fit_lag_correlation(
        &mut self,
        sequences: &[(&[Vector6<f64>], &[Matrix6<f64>])],
        max_lag: usize,
    ) -> Result<()> {
        let standardised: Vec<Vec<Vector6<f64>>> = sequences
            .iter()
            .map(|(errors, covariances)| {
                errors
                    .iter()
                    .zip(covariances.iter())
                    .map(|(e, s)| Vector6::from_fn(|a, _| e[a] / s[(a, a)].sqrt()))
                    .collect()
            })
            .collect();
        let squares: [f64; 6] = std::array::from_fn(|a| {
            standardised
                .iter()
                .flatten()
                .map(|z| z[a] * z[a])
                .sum::<f64>()
        });
        self.lag_correlation = (1..=max_lag)
            .map(|d| {
                std::array::from_fn(|a| {
                    let products: f64 = standardised
                        .iter()
                        .flat_map(|z| z.iter().zip(z.iter().skip(d)))
                        .map(|(x, y)| x[a] * y[a])
                        .sum();
                    products / squares[a]
                })
            })
            .collect();
        self.check().context("the fitting steps' lag correlations")
    }

    fn check(&self) -> Result<()> {
        if let Some((a, d)) = self
            .sigma_scale
            .iter()
            .enumerate()
            .find(|(_, d)| !(d.is_finite() && **d > 0.0))
        {
            bail!("sigma scale of axis {a} is {d}: it must be a positive finite number");
        }
        crate::lie::correlated_window::check_lag_correlation(&self.lag_correlation)
    }

    /// The covariance as recalibrated: `D S D`.
    pub fn apply(&self, s: &Matrix6<f64>) -> Matrix6<f64> {
        Matrix6::from_fn(|i, j| s[(i, j)] * self.sigma_scale[i] * self.sigma_scale[j])
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a recalibration serialises")
    }

    /// From a checkpoint's metadata value; `file` names it in errors.
    pub fn from_json(text: &str, file: &std::path::Path) -> Result<Recalibration> {
        let r: Recalibration = serde_json::from_str(text).with_context(|| {
            format!(
                "{}: metadata {RECALIBRATION_KEY} is not a recalibration",
                file.display()
            )
        })?;
        r.check()
            .with_context(|| format!("{}: metadata {RECALIBRATION_KEY}", file.display()))?;
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    #[test]
    fn the_fit_makes_each_axis_mean_z2_one_and_keeps_correlations() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let truth = [2.0, 0.5, 1.0, 3.0, 0.1, 1.5];
        let mut errors = Vec::new();
        let mut covs = Vec::new();
        for i in 0..4000 {
            let sigma = Vector6::from_fn(|a, _| 1e-3 * (1.0 + (i % 7) as f64) * (a + 1) as f64);
            let s = Matrix6::from_diagonal(&sigma.component_mul(&sigma));
            errors.push(Vector6::from_fn(|a, _| {
                truth[a] * sigma[a] * rng.sample::<f64, _>(StandardNormal)
            }));
            covs.push(s);
        }
        let r = Recalibration::fit(&errors, &covs, "test".into()).unwrap();
        for a in 0..6 {
            assert!(
                (r.sigma_scale[a] / truth[a] - 1.0).abs() < 0.05,
                "axis {a}: {} vs {}",
                r.sigma_scale[a],
                truth[a]
            );
            let z2: f64 = errors
                .iter()
                .zip(&covs)
                .map(|(e, s)| e[a] * e[a] / r.apply(s)[(a, a)])
                .sum::<f64>()
                / errors.len() as f64;
            assert!((z2 - 1.0).abs() < 1e-9, "after the fit: {z2}");
        }
        // Correlations are kept.
        let mut s = Matrix6::identity();
        s[(0, 5)] = 0.5;
        s[(5, 0)] = 0.5;
        let t = r.apply(&s);
        let corr = |m: &Matrix6<f64>| m[(0, 5)] / (m[(0, 0)] * m[(5, 5)]).sqrt();
        assert!((corr(&t) - corr(&s)).abs() < 1e-12);
    }

    /// AR(1) errors per axis (`r(d) = a^d`), each sequence on its own
    /// sigmas: the fit finds the lags, whatever the sigmas' scale.
    #[test]
    fn the_lag_correlations_of_ar1_errors_are_recovered() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let a = [0.9, 0.0, 0.95, 0.5, -0.4, 0.3];
        let sequences: Vec<(Vec<Vector6<f64>>, Vec<Matrix6<f64>>)> = (0..4)
            .map(|_| {
                let mut z = Vector6::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
                let (mut errors, mut covs) = (Vec::new(), Vec::new());
                for t in 0..5000 {
                    if t > 0 {
                        z = Vector6::from_fn(|x, _| {
                            a[x] * z[x]
                                + (1.0f64 - a[x] * a[x]).sqrt()
                                    * rng.sample::<f64, _>(StandardNormal)
                        });
                    }
                    let sigma =
                        Vector6::from_fn(|x, _| 1e-3 * (1.0 + (t % 5) as f64) * (x + 1) as f64);
                    covs.push(Matrix6::from_diagonal(&sigma.component_mul(&sigma)));
                    errors.push(z.component_mul(&sigma));
                }
                (errors, covs)
            })
            .collect();
        let mut r = Recalibration {
            sigma_scale: [1.0; 6],
            steps: 0,
            fitted_on: String::new(),
            lag_correlation: vec![],
        };
        let borrowed: Vec<(&[Vector6<f64>], &[Matrix6<f64>])> = sequences
            .iter()
            .map(|(e, c)| (e.as_slice(), c.as_slice()))
            .collect();
        r.fit_lag_correlation(&borrowed, 3).unwrap();
        assert_eq!(r.lag_correlation.len(), 3);
        for (d, lag) in r.lag_correlation.iter().enumerate() {
            for x in 0..6 {
                let expected = a[x].powi(d as i32 + 1);
                assert!(
                    (lag[x] - expected).abs() < 0.04,
                    "lag {} axis {x}: {} vs {expected}",
                    d + 1,
                    lag[x]
                );
            }
        }
    }

    #[test]
    fn metadata_round_trips_and_a_bad_scale_is_refused_naming_the_file() {
        let r = Recalibration {
            sigma_scale: [1.0, 2.0, 0.5, 1.0, 1.0, 3.0],
            steps: 10,
            fitted_on: "x".into(),
            lag_correlation: vec![],
        };
        // Written before the lags existed: read as steps independent.
        let old = r#"{"sigma_scale":[1,2,0.5,1,1,3],"steps":10,"fitted_on":"x"}"#;
        assert_eq!(
            Recalibration::from_json(old, std::path::Path::new("o")).unwrap(),
            r
        );
        let mut lagged = r.clone();
        lagged.lag_correlation = vec![[0.9, 0.5, 0.1, 0.0, -0.2, 1.0]];
        let path = std::path::Path::new("m.safetensors");
        assert_eq!(
            Recalibration::from_json(&lagged.to_json(), path).unwrap(),
            lagged
        );
        lagged.lag_correlation[0][3] = 1.5;
        let err = format!(
            "{:#}",
            Recalibration::from_json(&lagged.to_json(), path).unwrap_err()
        );
        assert!(err.contains("lag 1 correlation of axis 3"), "{err}");
        assert_eq!(Recalibration::from_json(&r.to_json(), path).unwrap(), r);
        let bad = r.to_json().replace("0.5", "-0.5");
        let err = format!("{:#}", Recalibration::from_json(&bad, path).unwrap_err());
        assert!(
            err.contains("m.safetensors") && err.contains("axis 2"),
            "{err}"
        );
        assert!(Recalibration::from_json("{", path).is_err());
        assert!(Recalibration::fit(&[], &[], String::new()).is_err());
    }
}
