//! Table II: per axis, the share of test steps outside the `uvo` model's
//! `+-k sigma` interval and its mean width, against a fixed interval of the
//! same nominal coverage fitted on the validation split (pooled over the
//! test sequences; mean and spread over seeds), and the coverage curve.

use super::predictions::LoadedSequence;
use super::stats::SeedStat;
use crate::eval::calibration::{calibrate, step_residuals, Calibration, FixedInterval, AXIS_NAMES};
use crate::eval::line_chart::{write_chart, LineChart, Series};
use crate::eval::markdown_report::table as markdown_table;
use crate::infer::SequencePrediction;
use anyhow::Result;
use nalgebra::{Matrix6, Vector6};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn residuals_and_covariances(
    seqs: &[LoadedSequence],
    preds: &[SequencePrediction],
) -> (Vec<Vector6<f64>>, Vec<Matrix6<f64>>) {
    let mut r = Vec::new();
    let mut c = Vec::new();
    for (s, p) in seqs.iter().zip(preds) {
        r.extend(step_residuals(&s.gt, &p.global_poses()));
        c.extend(p.step_covariances());
    }
    (r, c)
}

/// `calibrate` needs finite, positive-definite covariances: a diverged
/// model's are not, and its seed is left out of the table (and said so).
fn usable(c: &[Matrix6<f64>]) -> bool {
    c.iter()
        .all(|m| m.iter().all(|v| v.is_finite()) && (0..6).all(|i| m[(i, i)] > 0.0))
}

/// The calibration of one `uvo` model: test steps against its covariances,
/// the fixed interval fitted on its validation steps. `None` when its
/// covariances are not usable.
pub fn calibrate_model(
    test: &[LoadedSequence],
    test_pred: &[SequencePrediction],
    val: &[LoadedSequence],
    val_pred: &[SequencePrediction],
) -> Option<Calibration> {
    let (res, cov) = residuals_and_covariances(test, test_pred);
    let (val_res, _) = residuals_and_covariances(val, val_pred);
    if !usable(&cov) || res.iter().any(|r| !r.iter().all(|v| v.is_finite())) {
        return None;
    }
    let fixed = FixedInterval::fit(&val_res);
    Some(calibrate(&res, &cov, Some(&fixed)))
}

#[derive(Clone, Debug, Serialize)]
pub struct AxisCell {
    pub axis: &'static str,
    pub uvo_out_of_range_pct: SeedStat,
    pub uvo_mean_width: SeedStat,
    pub fixed_out_of_range_pct: SeedStat,
    pub fixed_mean_width: SeedStat,
}

#[derive(Clone, Debug, Serialize)]
pub struct CalibrationRow {
    pub k: f64,
    pub expected_out_of_range_pct: f64,
    pub axes: Vec<AxisCell>,
}

#[derive(Clone, Debug, Serialize)]
pub struct CalibrationTable {
    /// The loss whose models' intervals are scored.
    pub loss: String,
    /// Seeds whose calibration is in the table.
    pub seeds: Vec<u64>,
    /// Seeds left out (covariances not finite / not positive).
    pub unusable_seeds: Vec<u64>,
    pub steps: usize,
    pub rows: Vec<CalibrationRow>,
    pub gaussian_nll: Option<SeedStat>,
    /// Coverage figures written (PNG, SVG).
    pub figure: Option<(PathBuf, PathBuf)>,
}

/// The table of the `loss` models of every seed; its coverage figure is `figures/STEM.{png,svg}`.
pub fn table(
    loss: &str,
    per_seed: &[(u64, Option<Calibration>)],
    figures: &Path,
    stem: &str,
) -> Result<CalibrationTable> {
    let ok: Vec<(u64, &Calibration)> = per_seed
        .iter()
        .filter_map(|(s, c)| c.as_ref().map(|c| (*s, c)))
        .collect();
    let unusable_seeds = per_seed
        .iter()
        .filter(|(_, c)| c.is_none())
        .map(|(s, _)| *s)
        .collect();
    let Some((_, first)) = ok.first() else {
        return Ok(CalibrationTable {
            loss: loss.to_string(),
            seeds: vec![],
            unusable_seeds,
            steps: 0,
            rows: vec![],
            gaussian_nll: None,
            figure: None,
        });
    };
    let stat = |f: &dyn Fn(&Calibration) -> f64| {
        SeedStat::of(&ok.iter().map(|(_, c)| f(c)).collect::<Vec<_>>())
    };
    let rows = (0..first.table.len())
        .map(|ki| CalibrationRow {
            k: first.table[ki].k,
            expected_out_of_range_pct: first.table[ki].expected_out_of_range_pct,
            axes: (0..6)
                .map(|a| AxisCell {
                    axis: AXIS_NAMES[a],
                    uvo_out_of_range_pct: stat(&|c| c.table[ki].predicted[a].out_of_range_pct),
                    uvo_mean_width: stat(&|c| c.table[ki].predicted[a].mean_width),
                    fixed_out_of_range_pct: stat(&|c| {
                        c.table[ki]
                            .fixed
                            .as_ref()
                            .map_or(f64::NAN, |f| f[a].out_of_range_pct)
                    }),
                    fixed_mean_width: stat(&|c| {
                        c.table[ki]
                            .fixed
                            .as_ref()
                            .map_or(f64::NAN, |f| f[a].mean_width)
                    }),
                })
                .collect(),
        })
        .collect();
    // The curve averaged over the seeds, per axis and nominal level.
    let nominal = &first.coverage.nominal;
    let mean_curve =
        |get: &dyn Fn(&Calibration) -> Option<&Vec<Vec<f64>>>, a: usize| -> Vec<(f64, f64)> {
            nominal
                .iter()
                .enumerate()
                .map(|(l, &p)| {
                    (
                        p,
                        ok.iter()
                            .filter_map(|(_, c)| get(c).map(|v| v[a][l]))
                            .sum::<f64>()
                            / ok.len() as f64,
                    )
                })
                .collect()
        };
    let mut series = Vec::new();
    for a in 0..6 {
        series.push(Series {
            label: format!("{} {loss}", AXIS_NAMES[a]),
            points: mean_curve(&|c| Some(&c.coverage.predicted), a),
            color: a,
            dashed: false,
        });
    }
    for a in 0..6 {
        let label = if a == 0 {
            "fixed interval (dashed)".to_string()
        } else {
            String::new()
        };
        series.push(Series {
            label,
            points: mean_curve(&|c| c.coverage.fixed.as_ref(), a),
            color: a,
            dashed: true,
        });
    }
    let chart = LineChart {
        title: format!("Coverage of the {loss} intervals vs a fixed interval (test steps)"),
        x_label: "nominal coverage (Gaussian)".into(),
        y_label: "observed coverage".into(),
        log_y: false,
        diagonal: true,
        reference_y: None,
        legend: plotters::prelude::SeriesLabelPosition::UpperLeft,
        series,
    };
    let figure = Some(write_chart(&chart, figures, stem)?);
    Ok(CalibrationTable {
        loss: loss.to_string(),
        seeds: ok.iter().map(|(s, _)| *s).collect(),
        unusable_seeds,
        steps: first.steps,
        rows,
        gaussian_nll: Some(stat(&|c| c.gaussian_nll)),
        figure,
    })
}

impl CalibrationTable {
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        if self.rows.is_empty() {
            let _ = writeln!(
                s,
                "No `{}` model gave usable covariances (seeds {:?}); no table.",
                self.loss, self.unusable_seeds
            );
            return s;
        }
        for r in &self.rows {
            let _ = writeln!(
                s,
                "**+-{} sigma** (a calibrated Gaussian leaves {:.1} % outside):\n",
                r.k, r.expected_out_of_range_pct
            );
            let mut rows = vec![vec![
                "axis".to_string(),
                format!("{} out of range (%)", self.loss),
                "fixed out of range (%)".into(),
                format!("{} mean interval", self.loss),
                "fixed interval".into(),
            ]];
            rows.extend(r.axes.iter().map(|a| {
                vec![
                    a.axis.to_string(),
                    a.uvo_out_of_range_pct.show(1),
                    a.fixed_out_of_range_pct.show(1),
                    show_width(&a.uvo_mean_width),
                    show_width(&a.fixed_mean_width),
                ]
            }));
            s.push_str(&markdown_table(&rows));
            let _ = writeln!(s);
        }
        s
    }
}

/// Widths span decades (m and rad per step): three significant digits.
fn show_width(v: &SeedStat) -> String {
    match v.spread {
        Some(sp) => format!("{:.3e} ± {:.1e}", v.mean, sp),
        None => format!("{:.3e}", v.mean),
    }
}
