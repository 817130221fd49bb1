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
        };
        r.check().context("the fitting steps' covariances")?;
        Ok(r)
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
        Ok(())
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

    #[test]
    fn metadata_round_trips_and_a_bad_scale_is_refused_naming_the_file() {
        let r = Recalibration {
            sigma_scale: [1.0, 2.0, 0.5, 1.0, 1.0, 3.0],
            steps: 10,
            fitted_on: "x".into(),
        };
        let path = std::path::Path::new("m.safetensors");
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
