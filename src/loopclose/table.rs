//! The paper's Table III for one sequence: KITTI t_rel and r_rel of each
//! solution against ground truth, as estimated and after a Umeyama (sim3)
//! alignment, which removes the scale error as the paper's bracketed rows do.

use crate::eval::ate::{fit_alignment, Alignment};
use crate::eval::evaluate::apply;
use crate::eval::kitti_metric::{mean_error, sequence_errors};
use crate::eval::markdown_report::table;
use crate::eval::text_table::aligned;
use crate::lie::Pose;
use anyhow::{bail, Result};

/// Row labels, in the table's order.
pub const NO_LOOPS: &str = "no loops";
pub const FIXED_COVARIANCE: &str = "loops, fixed covariance";
pub const NETWORK_COVARIANCE: &str = "loops, network covariance";

/// One row of the paper's Table III.
#[derive(Clone, Debug, PartialEq)]
pub struct TableRow {
    pub label: String,
    pub unaligned_t_pct: f64,
    pub unaligned_r_deg_per_100m: f64,
    /// After Umeyama's sim3 alignment onto the ground truth.
    pub aligned_t_pct: f64,
    pub aligned_r_deg_per_100m: f64,
    /// KITTI segments (100..800 m) the figures average over.
    pub segments: usize,
    /// Scale of the sim3 alignment.
    pub sim3_scale: f64,
}

/// Scores one trajectory. A sequence with no 100 m segment has no KITTI figure: an error.
pub fn score_row(label: &str, gt: &[Pose], est: &[Pose]) -> Result<TableRow> {
    if gt.len() != est.len() {
        bail!(
            "{label}: {} estimated poses for {} ground-truth poses",
            est.len(),
            gt.len()
        );
    }
    let segments = sequence_errors(gt, est);
    if segments.is_empty() {
        bail!("the ground truth's path is shorter than the KITTI metric's shortest segment (100 m): no t_rel / r_rel to report");
    }
    let raw = mean_error(&segments);
    let sim = fit_alignment(gt, est, Alignment::Sim3)
        .map_err(|e| anyhow::anyhow!("{label}: sim3 alignment: {e}"))?;
    let moved: Vec<Pose> = est.iter().map(|p| apply(&sim, p)).collect();
    let al = mean_error(&sequence_errors(gt, &moved));
    Ok(TableRow {
        label: label.to_string(),
        unaligned_t_pct: raw.t_rel_pct,
        unaligned_r_deg_per_100m: raw.r_deg_per_100m,
        aligned_t_pct: al.t_rel_pct,
        aligned_r_deg_per_100m: al.r_deg_per_100m,
        segments: raw.segments,
        sim3_scale: sim.scale,
    })
}

fn cells(rows: &[TableRow]) -> Vec<Vec<String>> {
    let mut out = vec![vec![
        "solution".to_string(),
        "t_rel (%)".into(),
        "r_rel (deg/100m)".into(),
        "aligned t_rel (%)".into(),
        "aligned r_rel (deg/100m)".into(),
        "sim3 scale".into(),
    ]];
    for r in rows {
        out.push(vec![
            r.label.clone(),
            format!("{:.3}", r.unaligned_t_pct),
            format!("{:.3}", r.unaligned_r_deg_per_100m),
            format!("{:.3}", r.aligned_t_pct),
            format!("{:.3}", r.aligned_r_deg_per_100m),
            format!("{:.4}", r.sim3_scale),
        ]);
    }
    out
}

pub fn table_markdown(rows: &[TableRow]) -> String {
    table(&cells(rows))
}

pub fn table_text(rows: &[TableRow]) -> String {
    aligned(&cells(rows))
}
