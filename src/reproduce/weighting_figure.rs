//! The weighting figure: (a) how much weight the `uvo` model's compounded
//! windows get, the normalised precision `|Sigma^-1|^(1/3)` against the
//! number of compounded steps (`eval::weighting`); (b) how large the
//! composed-loss term is against the window length, `uvo` (its Mahalanobis
//! part `r^T Sigma_w^-1 r`, and the whole NLL term) against `mse-composed`
//! (the weighted square of the composed tangent error), each on the test
//! steps of the trained models.

use super::predictions::LoadedSequence;
use super::stats::SeedStat;
use crate::eval::line_chart::{write_chart, LineChart, Series};
use crate::eval::markdown_report::table as markdown_table;
use crate::eval::weighting::weighting_curve;
use crate::infer::SequencePrediction;
use crate::lie::compound::{compound, Order};
use crate::lie::pose_file::relative_poses;
use crate::lie::se3;
use crate::ops::loss_config::DEEPVO_ROTATION_WEIGHT;
use anyhow::Result;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Mean composed terms of one model for windows of 1..=max steps.
#[derive(Clone, Debug)]
struct WindowTerms {
    mahalanobis: Vec<f64>,
    nll: Vec<f64>,
    weighted_square: Vec<f64>,
}

fn window_terms(seqs: &[LoadedSequence], preds: &[SequencePrediction], max: usize) -> WindowTerms {
    let k = DEEPVO_ROTATION_WEIGHT;
    let (mut maha, mut nll, mut sq, mut count) = (
        vec![0.0; max],
        vec![0.0; max],
        vec![0.0; max],
        vec![0usize; max],
    );
    for (s, p) in seqs.iter().zip(preds) {
        let gt = relative_poses(&s.gt);
        let n = gt.len().min(p.steps.len());
        for start in 0..n {
            let (mut t, mut sigma, mut t_gt) =
                (p.steps[start].pose, p.steps[start].covariance, gt[start]);
            for w in 1..=max {
                if w > 1 {
                    let j = start + w - 1;
                    if j >= n {
                        break;
                    }
                    sigma = compound(&sigma, &p.steps[j].covariance, &t, Order::Fourth);
                    t = t * p.steps[j].pose;
                    t_gt = t_gt * gt[j];
                }
                let r = se3::log(&(t * t_gt.inverse()));
                let e = se3::log(&t) - se3::log(&t_gt);
                let Some(chol) = sigma.cholesky() else { break };
                let m = r.dot(&chol.solve(&r));
                let log_det = 2.0 * (0..6).map(|i| chol.l()[(i, i)].ln()).sum::<f64>();
                let q = (0..6)
                    .map(|i| if i < 3 { e[i] * e[i] } else { k * e[i] * e[i] })
                    .sum::<f64>();
                if !(m.is_finite() && log_det.is_finite() && q.is_finite()) {
                    break;
                }
                maha[w - 1] += m;
                nll[w - 1] += m + log_det;
                sq[w - 1] += q;
                count[w - 1] += 1;
            }
        }
    }
    let mean = |v: Vec<f64>| {
        v.iter()
            .zip(&count)
            .map(|(x, &c)| if c > 0 { x / c as f64 } else { f64::NAN })
            .collect()
    };
    WindowTerms {
        mahalanobis: mean(maha),
        nll: mean(nll),
        weighted_square: mean(sq),
    }
}

/// The pooled weighting curve of one model: per-sequence curves averaged in
/// the log domain, weighted by their window counts.
fn pooled_weighting(preds: &[SequencePrediction], max: usize) -> Vec<(f64, f64)> {
    let mut sum = vec![(0.0, 0.0, 0usize); max];
    for p in preds {
        for (i, pt) in weighting_curve(&p.relative_poses(), &p.step_covariances(), max)
            .iter()
            .enumerate()
        {
            if pt.translation.is_finite()
                && pt.rotation.is_finite()
                && pt.windows > 0
                && pt.translation > 0.0
                && pt.rotation > 0.0
            {
                let w = pt.windows as f64;
                sum[i].0 += w * pt.translation.ln();
                sum[i].1 += w * pt.rotation.ln();
                sum[i].2 += pt.windows;
            }
        }
    }
    sum.iter()
        .map(|&(t, r, n)| {
            if n > 0 {
                ((t / n as f64).exp(), (r / n as f64).exp())
            } else {
                (f64::NAN, f64::NAN)
            }
        })
        .collect()
}

#[derive(Clone, Debug, Serialize)]
pub struct WindowPoint {
    pub steps: usize,
    /// Normalised precision of the `uvo` model's compounded covariance.
    pub precision_translation: SeedStat,
    pub precision_rotation: SeedStat,
    /// `uvo`: mean `r^T Sigma_w^-1 r` and mean whole NLL term.
    pub uvo_mahalanobis: SeedStat,
    pub uvo_nll: SeedStat,
    /// `mse-composed`: mean weighted square of the composed tangent error.
    pub mse_composed: SeedStat,
}

#[derive(Clone, Debug, Serialize)]
pub struct WeightingResult {
    pub points: Vec<WindowPoint>,
    /// (PNG, SVG) of the precision and of the loss-magnitude figure.
    pub figures: Vec<(PathBuf, PathBuf)>,
}

fn stat_at(per_model: &[Vec<f64>], i: usize) -> SeedStat {
    let v: Vec<f64> = per_model
        .iter()
        .map(|m| m[i])
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        SeedStat {
            mean: f64::NAN,
            spread: None,
            seeds: 0,
        }
    } else {
        SeedStat::of(&v)
    }
}

/// `uvo` and `mse-composed` are the trained models' test predictions, one entry per seed.
pub fn weighting(
    test: &[LoadedSequence],
    uvo: &[&[SequencePrediction]],
    mse_composed: &[&[SequencePrediction]],
    max: usize,
    figures: &Path,
) -> Result<WeightingResult> {
    let curves: Vec<Vec<(f64, f64)>> = uvo.iter().map(|p| pooled_weighting(p, max)).collect();
    let uvo_terms: Vec<WindowTerms> = uvo.iter().map(|p| window_terms(test, p, max)).collect();
    let mse_terms: Vec<WindowTerms> = mse_composed
        .iter()
        .map(|p| window_terms(test, p, max))
        .collect();
    let pick = |f: &dyn Fn(&(f64, f64)) -> f64| -> Vec<Vec<f64>> {
        curves.iter().map(|c| c.iter().map(f).collect()).collect()
    };
    let (pt, pr) = (pick(&|p| p.0), pick(&|p| p.1));
    let um: Vec<Vec<f64>> = uvo_terms.iter().map(|t| t.mahalanobis.clone()).collect();
    let un: Vec<Vec<f64>> = uvo_terms.iter().map(|t| t.nll.clone()).collect();
    let ms: Vec<Vec<f64>> = mse_terms
        .iter()
        .map(|t| t.weighted_square.clone())
        .collect();
    let points: Vec<WindowPoint> = (0..max)
        .map(|i| WindowPoint {
            steps: i + 1,
            precision_translation: stat_at(&pt, i),
            precision_rotation: stat_at(&pr, i),
            uvo_mahalanobis: stat_at(&um, i),
            uvo_nll: stat_at(&un, i),
            mse_composed: stat_at(&ms, i),
        })
        .collect();
    let line = |label: &str, color: usize, f: &dyn Fn(&WindowPoint) -> f64| Series {
        label: label.to_string(),
        points: points.iter().map(|p| (p.steps as f64, f(p))).collect(),
        color,
        dashed: false,
    };
    let precision = LineChart {
        title: "uvo: weight of compounded windows".into(),
        x_label: "compounded steps".into(),
        y_label: "normalised |Sigma^-1|^(1/3)".into(),
        log_y: true,
        diagonal: false,
        reference_y: None,
        legend: plotters::prelude::SeriesLabelPosition::UpperLeft,
        series: vec![
            line("translation block", 0, &|p| p.precision_translation.mean),
            line("rotation block", 1, &|p| p.precision_rotation.mean),
        ],
    };
    // Each term relative to its one-step value, so both fit one log axis.
    let first = points.first();
    let rel = |v: f64, base: Option<f64>| {
        base.filter(|b| *b > 0.0 && b.is_finite())
            .map_or(f64::NAN, |b| v / b)
    };
    let (bm, bs) = (
        first.map(|p| p.uvo_mahalanobis.mean),
        first.map(|p| p.mse_composed.mean),
    );
    let loss = LineChart {
        title: "Composed-loss term vs window length (relative to one step)".into(),
        x_label: "window length (steps)".into(),
        y_label: "mean term / mean one-step term".into(),
        log_y: true,
        diagonal: false,
        reference_y: None,
        legend: plotters::prelude::SeriesLabelPosition::UpperLeft,
        series: vec![
            line("uvo: r^T Sigma_w^-1 r", 3, &|p| {
                rel(p.uvo_mahalanobis.mean, bm)
            }),
            line("mse-composed: weighted |log T - log T_gt|^2", 4, &|p| {
                rel(p.mse_composed.mean, bs)
            }),
        ],
    };
    let figures = vec![
        write_chart(&precision, figures, "weighting_precision")?,
        write_chart(&loss, figures, "weighting_loss")?,
    ];
    Ok(WeightingResult { points, figures })
}

impl WeightingResult {
    pub fn markdown(&self) -> String {
        let mut rows = vec![[
            "steps",
            "uvo precision, translation",
            "uvo precision, rotation",
            "uvo r^T Sigma^-1 r",
            "uvo NLL term",
            "mse-composed term",
        ]
        .map(String::from)
        .to_vec()];
        rows.extend(self.points.iter().map(|p| {
            vec![
                p.steps.to_string(),
                p.precision_translation.show(3),
                p.precision_rotation.show(3),
                p.uvo_mahalanobis.show(2),
                p.uvo_nll.show(2),
                p.mse_composed.show(4),
            ]
        }));
        markdown_table(&rows)
    }
}
