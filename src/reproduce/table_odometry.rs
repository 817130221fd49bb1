//! Table I: the KITTI metric (t_rel %, r_rel deg/100 m) of every loss on
//! every held-out test sequence and their mean, as mean and spread over the
//! seeds, with the mean-motion baseline as a reference row.

use super::predictions::LoadedSequence;
use super::stats::SeedStat;
use crate::eval::ate::Alignment;
use crate::eval::evaluate::{evaluate, EvalFigures};
use crate::eval::inputs::SequenceInput;
use crate::infer::baseline::{constant_motion_trajectory, mean_relative_pose};
use crate::lie::Pose;
use anyhow::Result;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// The method each loss stands for (spec, "Baseline losses").
pub fn loss_label(loss: &str) -> &'static str {
    match loss {
        "mse" => "DeepVO-style (`mse`)",
        "nll" => "ESP-VO / UA-VO-style (`nll`)",
        "mse-composed" => "CL-VO-style (`mse-composed`)",
        "uvo" => "UVO (`uvo`)",
        _ => "other",
    }
}

/// The KITTI figures of one estimate of every test sequence.
pub fn score(
    test: &[LoadedSequence],
    estimates: &[Vec<Pose>],
    est_dir: &std::path::Path,
) -> Result<EvalFigures> {
    let inputs: Vec<SequenceInput> = test
        .iter()
        .zip(estimates)
        .map(|(s, est)| SequenceInput {
            name: s.name.clone(),
            gt_path: PathBuf::from(&s.name),
            est_path: est_dir.join(format!("{}.txt", s.name)),
            gt: s.gt.clone(),
            est: est.clone(),
            step_cov: None,
            global_cov: None,
            lag_correlation: Vec::new(),
        })
        .collect();
    Ok(evaluate(&inputs, Alignment::None, None)?.figures)
}

#[derive(Clone, Debug, Serialize)]
pub struct OdometryCell {
    pub t_rel_pct: SeedStat,
    pub r_deg_per_100m: SeedStat,
    /// RMSE of the unaligned positions (m); for "Avg." the mean over the
    /// sequences; none for "pooled" (ATE has no pooled form).
    pub ate_rmse_m: Option<SeedStat>,
}

#[derive(Clone, Debug, Serialize)]
pub struct OdometryRow {
    pub label: String,
    /// The loss, or "baseline".
    pub loss: String,
    /// One per test sequence.
    pub sequences: Vec<OdometryCell>,
    /// The mean of the per-sequence figures (the paper's "Avg.").
    pub average: OdometryCell,
    /// All segments of all test sequences pooled (the benchmark's figure).
    pub pooled: OdometryCell,
}

#[derive(Clone, Debug, Serialize)]
pub struct OdometryTable {
    pub sequences: Vec<String>,
    /// Segments (100-800 m) per test sequence.
    pub segments: Vec<usize>,
    pub rows: Vec<OdometryRow>,
}

fn cell(
    figs: &[&EvalFigures],
    pick: impl Fn(&EvalFigures) -> (f64, f64),
    ate: Option<&dyn Fn(&EvalFigures) -> f64>,
) -> OdometryCell {
    let (t, r): (Vec<f64>, Vec<f64>) = figs.iter().map(|f| pick(f)).unzip();
    OdometryCell {
        t_rel_pct: SeedStat::of(&t),
        r_deg_per_100m: SeedStat::of(&r),
        ate_rmse_m: ate.map(|a| SeedStat::of(&figs.iter().map(|f| a(f)).collect::<Vec<_>>())),
    }
}

/// The mean over sequences of the unaligned ATE.
pub fn mean_ate(f: &EvalFigures) -> f64 {
    f.sequences.iter().map(|s| s.ate_rmse_m).sum::<f64>() / f.sequences.len().max(1) as f64
}

/// One row from the figures of the seeds of one method.
pub fn row(label: &str, loss: &str, seeds: &[EvalFigures]) -> OdometryRow {
    let figs: Vec<&EvalFigures> = seeds.iter().collect();
    let n = seeds.first().map_or(0, |f| f.sequences.len());
    OdometryRow {
        label: label.to_string(),
        loss: loss.to_string(),
        sequences: (0..n)
            .map(|i| {
                cell(
                    &figs,
                    |f| (f.sequences[i].t_rel_pct, f.sequences[i].r_deg_per_100m),
                    Some(&|f: &EvalFigures| f.sequences[i].ate_rmse_m),
                )
            })
            .collect(),
        average: cell(
            &figs,
            |f| {
                (
                    f.mean_of_sequences.t_rel_pct,
                    f.mean_of_sequences.r_deg_per_100m,
                )
            },
            Some(&mean_ate),
        ),
        pooled: cell(
            &figs,
            |f| (f.pooled.t_rel_pct, f.pooled.r_deg_per_100m),
            None,
        ),
    }
}

/// The mean-motion baseline's figures: every step the training set's mean relative pose.
pub fn baseline_figures(
    train_gt: &[Vec<Pose>],
    test: &[LoadedSequence],
    dir: &std::path::Path,
) -> Result<EvalFigures> {
    let step = mean_relative_pose(train_gt)?;
    let est: Vec<Vec<Pose>> = test
        .iter()
        .map(|s| constant_motion_trajectory(&step, s.gt.len()))
        .collect();
    score(test, &est, dir)
}

pub fn table(
    sequences: Vec<String>,
    segments: Vec<usize>,
    rows: Vec<OdometryRow>,
) -> OdometryTable {
    OdometryTable {
        sequences,
        segments,
        rows,
    }
}

impl OdometryTable {
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = write!(s, "| method |");
        for n in &self.sequences {
            let _ = write!(s, " {n} t_rel (%) | {n} r_rel (deg/100 m) |");
        }
        let _ = writeln!(s, " Avg. t_rel (%) | Avg. r_rel (deg/100 m) | pooled t_rel (%) | pooled r_rel (deg/100 m) | Avg. ATE (m) |");
        let _ = writeln!(s, "|{}", " --- |".repeat(1 + 2 * self.sequences.len() + 5));
        for r in &self.rows {
            let _ = write!(s, "| {} |", r.label);
            for c in r.sequences.iter().chain([&r.average, &r.pooled]) {
                let _ = write!(
                    s,
                    " {} | {} |",
                    c.t_rel_pct.show(2),
                    c.r_deg_per_100m.show(2)
                );
            }
            let ate = r.average.ate_rmse_m.map_or("-".into(), |a| a.show(1));
            let _ = writeln!(s, " {ate} |");
        }
        s
    }

    /// The learned row with the lowest average t_rel and the one with the lowest r_rel.
    pub fn best_learned(&self) -> (Option<&OdometryRow>, Option<&OdometryRow>) {
        let learned = || self.rows.iter().filter(|r| r.loss != "baseline");
        let by = |f: fn(&OdometryRow) -> f64| {
            learned()
                .filter(|r| f(r).is_finite())
                .min_by(|a, b| f(a).total_cmp(&f(b)))
        };
        (
            by(|r| r.average.t_rel_pct.mean),
            by(|r| r.average.r_deg_per_100m.mean),
        )
    }
}
