//! Table II, second part: the `uvo eval` consistency figures
//! (`eval::consistency`) of the models that predict covariances (`nll` and
//! `uvo`) on the test sequences, for single steps and for windows of 2..5
//! steps compounded with the engine's 4th-order compounding: NEES of the 6-D
//! error and its blocks, the share inside the chi-square 95 % band, NLL per
//! error, and per axis the 1- and 2-sigma coverage and mean z^2; mean and
//! spread over the seeds.

use super::predictions::LoadedSequence;
use super::stats::SeedStat;
use crate::eval::calibration::AXIS_NAMES;
use crate::eval::consistency::{consistency_by_window, Consistency, Track, MAX_WINDOW};
use crate::infer::SequencePrediction;
use crate::lie::Pose;
use serde::Serialize;
use std::fmt::Write as _;

#[derive(Clone, Debug, Serialize)]
pub struct ConsistencyRow {
    pub loss: String,
    pub window: usize,
    pub nees_6d: SeedStat,
    pub inside_band_pct: SeedStat,
    pub nees_translation: SeedStat,
    pub nees_rotation: SeedStat,
    pub gaussian_nll: SeedStat,
    /// Per axis `[rho_x .. phi_z]`.
    pub coverage_1sigma_pct: Vec<SeedStat>,
    pub coverage_2sigma_pct: Vec<SeedStat>,
    pub mean_z2: Vec<SeedStat>,
}

/// One model's figures on the test sequences; `None` when its covariances
/// are not finite and positive definite (a diverged model).
pub fn model_consistency(
    test: &[LoadedSequence],
    preds: &[SequencePrediction],
) -> Option<Vec<Consistency>> {
    let est: Vec<Vec<Pose>> = preds.iter().map(|p| p.global_poses()).collect();
    let covs: Vec<Vec<nalgebra::Matrix6<f64>>> =
        preds.iter().map(|p| p.step_covariances()).collect();
    let usable = covs
        .iter()
        .flatten()
        .all(|c| c.iter().all(|v| v.is_finite()) && c.cholesky().is_some());
    if !usable {
        return None;
    }
    let tracks: Vec<Track> = test
        .iter()
        .zip(&est)
        .zip(&covs)
        .map(|((s, e), c)| (s.gt.as_slice(), e.as_slice(), c.as_slice()))
        .collect();
    Some(consistency_by_window(&tracks, MAX_WINDOW, &[]))
}

/// Rows per window for the seeds of one loss (seeds without usable covariances left out).
pub fn rows(loss: &str, per_seed: &[Option<Vec<Consistency>>]) -> Vec<ConsistencyRow> {
    let ok: Vec<&Vec<Consistency>> = per_seed.iter().flatten().collect();
    let Some(first) = ok.first() else {
        return vec![];
    };
    (0..first.len())
        .map(|w| {
            let stat = |f: &dyn Fn(&Consistency) -> f64| {
                SeedStat::of(
                    &ok.iter()
                        .filter_map(|c| c.get(w))
                        .map(f)
                        .collect::<Vec<_>>(),
                )
            };
            let per_axis = |f: &dyn Fn(&Consistency, usize) -> f64| -> Vec<SeedStat> {
                (0..6).map(|a| stat(&|c| f(c, a))).collect()
            };
            ConsistencyRow {
                loss: loss.to_string(),
                window: first[w].window,
                nees_6d: stat(&|c| c.nees_6d.mean),
                inside_band_pct: stat(&|c| c.nees_6d.inside_band_pct),
                nees_translation: stat(&|c| c.nees_translation.mean),
                nees_rotation: stat(&|c| c.nees_rotation.mean),
                gaussian_nll: stat(&|c| c.gaussian_nll),
                coverage_1sigma_pct: per_axis(&|c, a| c.axes[a].coverage_pct[0]),
                coverage_2sigma_pct: per_axis(&|c, a| c.axes[a].coverage_pct[1]),
                mean_z2: per_axis(&|c, a| c.axes[a].mean_z2),
            }
        })
        .collect()
}

pub fn markdown(rows: &[ConsistencyRow]) -> String {
    let mut s = String::from(
        "| loss | window (steps) | NEES 6-D (ideal 6) | in chi2(6) 95 % band (%) | NEES translation (ideal 3) | NEES rotation (ideal 3) | NLL (nats) |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} |",
            r.loss,
            r.window,
            r.nees_6d.show(2),
            r.inside_band_pct.show(1),
            r.nees_translation.show(2),
            r.nees_rotation.show(2),
            r.gaussian_nll.show(2)
        );
    }
    s.push_str("\nPer axis, within 1 sigma / within 2 sigma (ideal 68.3 / 95.4 %) and mean z^2 (ideal 1):\n\n| loss | window |");
    for a in AXIS_NAMES {
        let _ = write!(s, " {a} |");
    }
    s.push_str(&format!("\n|{}\n", " --- |".repeat(8)));
    for r in rows {
        let _ = write!(s, "| `{}` | {} |", r.loss, r.window);
        for a in 0..6 {
            let _ = write!(
                s,
                " {:.1} / {:.1} %, z^2 {:.2} |",
                r.coverage_1sigma_pct[a].mean, r.coverage_2sigma_pct[a].mean, r.mean_z2[a].mean
            );
        }
        s.push('\n');
    }
    s
}
