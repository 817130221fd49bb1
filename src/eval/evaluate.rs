//! Everything `uvo eval` reports, computed from checked inputs: the figures
//! (serialised as the `--json` object) and what the plots need.

use super::ate::{ate_rmse, fit_alignment, Alignment};
use super::calibration::{calibrate, step_residuals, Calibration, FixedInterval};
use super::consistency::{consistency_by_window, Consistency, Track, MAX_WINDOW};
use super::inputs::SequenceInput;
use super::kitti_metric::{
    mean_error, per_length_errors, sequence_errors, LengthError, MeanError, SegmentError,
};
use super::rpe::one_frame_rpe;
use super::umeyama::Similarity;
use super::weighting::{weighting_curve, WeightingPoint};
use crate::lie::correlated_window::propagate_correlated;
use crate::lie::{pose_file::relative_poses, Pose};
use anyhow::{bail, Context, Result};
use nalgebra::Matrix6;
use serde::Serialize;

/// Longest window of the weighting analysis (steps).
pub const WEIGHTING_MAX_STEPS: usize = 20;

#[derive(Clone, Debug, Serialize)]
pub struct SequenceFigures {
    pub name: String,
    pub frames: usize,
    pub segments: usize,
    pub t_rel_pct: f64,
    pub r_deg_per_100m: f64,
    pub ate_rmse_m: f64,
    pub ate_align: Alignment,
    /// The fitted scale, for `--align sim3` only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sim3_scale: Option<f64>,
    /// RMSE of the one-frame RPE.
    pub rpe_trans_m: f64,
    pub rpe_rot_deg: f64,
    pub rpe_trans_mean_m: f64,
    pub rpe_rot_mean_deg: f64,
    pub per_length: Vec<LengthError>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weighting: Option<Vec<WeightingPoint>>,
    /// Coverage, z^2, sharpness, NEES, NLL and the calibration curve of single
    /// steps and of windows of 2..=5 compounded steps (`consistency`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub consistency: Option<Vec<Consistency>>,
}

#[derive(Clone, Debug, Serialize)]
pub struct MeanOfSequences {
    /// How many sequences have a segment (the others have no figure to average).
    pub scored_sequences: usize,
    pub t_rel_pct: f64,
    pub r_deg_per_100m: f64,
}

/// The `--json` object.
#[derive(Clone, Debug, Serialize)]
pub struct EvalFigures {
    pub sequences: Vec<SequenceFigures>,
    /// All segments of all sequences pooled, as the benchmark computes it.
    pub pooled: MeanError,
    /// Mean of the per-sequence figures (the paper's "Avg." rows), over the
    /// sequences that have at least one segment.
    pub mean_of_sequences: MeanOfSequences,
    /// The consistency figures over every sequence's steps and windows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub consistency: Option<Vec<Consistency>>,
    /// The step errors' correlation at lags 1, 2, ... that the windows were
    /// compounded with (recorded by the covariances' writer); empty: the
    /// steps taken as independent.
    pub window_lag_correlation: Vec<[f64; 6]>,
}

/// Where the global covariances of the ellipses came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GlobalCovSource {
    File,
    /// Propagated from the per-step covariances (4th-order compounding,
    /// with the lag correlations the covariances' writer recorded).
    Propagated,
}

/// What the plots need beyond the figures.
#[derive(Clone, Debug)]
pub struct SequenceDetail {
    pub name: String,
    pub gt: Vec<Pose>,
    /// The estimate after the alignment.
    pub est_aligned: Vec<Pose>,
    pub alignment: Similarity,
    pub segments: Vec<SegmentError>,
    /// Global covariances of the (unaligned) estimate, when known.
    pub global_cov: Option<(Vec<Matrix6<f64>>, GlobalCovSource)>,
}

pub struct Evaluation {
    pub figures: EvalFigures,
    pub details: Vec<SequenceDetail>,
}

/// A pose moved by an alignment (rotation and position; a scale scales positions).
pub fn apply(s: &Similarity, p: &Pose) -> Pose {
    Pose {
        r: s.r * p.r,
        t: s.apply(&p.t),
    }
}

pub fn evaluate(
    inputs: &[SequenceInput],
    alignment: Alignment,
    fixed: Option<&FixedInterval>,
) -> Result<Evaluation> {
    let mut sequences = Vec::with_capacity(inputs.len());
    let mut details = Vec::with_capacity(inputs.len());
    let mut all_segments = Vec::new();
    for s in inputs {
        let segments = sequence_errors(&s.gt, &s.est);
        let mean = mean_error(&segments);
        let sim = fit_alignment(&s.gt, &s.est, alignment)
            .with_context(|| format!("{}: --align {}", s.est_path.display(), alignment.name()))?;
        let rpe = one_frame_rpe(&s.gt, &s.est);
        let calibration = s
            .step_cov
            .as_ref()
            .map(|c| calibrate(&step_residuals(&s.gt, &s.est), c, fixed));
        let weighting = s
            .step_cov
            .as_ref()
            .map(|c| weighting_curve(&relative_poses(&s.est), c, WEIGHTING_MAX_STEPS));
        let consistency = s
            .step_cov
            .as_ref()
            .map(|c| consistency_by_window(&[(&s.gt, &s.est, c)], MAX_WINDOW, &s.lag_correlation));
        let global_cov = match (&s.global_cov, &s.step_cov) {
            (Some(g), _) => Some((g.clone(), GlobalCovSource::File)),
            (None, Some(c)) if !s.est.is_empty() => {
                let steps = c.len().min(s.est.len() - 1);
                Some((
                    propagate_correlated(&s.est[..=steps], &c[..steps], &s.lag_correlation),
                    GlobalCovSource::Propagated,
                ))
            }
            (None, _) => None,
        };
        sequences.push(SequenceFigures {
            name: s.name.clone(),
            frames: s.gt.len(),
            segments: mean.segments,
            t_rel_pct: mean.t_rel_pct,
            r_deg_per_100m: mean.r_deg_per_100m,
            ate_rmse_m: ate_rmse(&s.gt, &s.est, &sim),
            ate_align: alignment,
            sim3_scale: (alignment == Alignment::Sim3).then_some(sim.scale),
            rpe_trans_m: rpe.trans_rmse_m,
            rpe_rot_deg: rpe.rot_rmse_deg,
            rpe_trans_mean_m: rpe.trans_mean_m,
            rpe_rot_mean_deg: rpe.rot_mean_deg,
            per_length: per_length_errors(&segments),
            calibration,
            weighting,
            consistency,
        });
        details.push(SequenceDetail {
            name: s.name.clone(),
            gt: s.gt.clone(),
            est_aligned: s.est.iter().map(|p| apply(&sim, p)).collect(),
            alignment: sim,
            segments: segments.clone(),
            global_cov,
        });
        all_segments.extend(segments);
    }
    let pooled = mean_error(&all_segments);
    // A sequence shorter than 100 m of path has no figure to average.
    let scored: Vec<&SequenceFigures> = sequences.iter().filter(|s| s.segments > 0).collect();
    let k = 1.0 / scored.len().max(1) as f64;
    let mean_of_sequences = MeanOfSequences {
        scored_sequences: scored.len(),
        t_rel_pct: scored.iter().map(|s| s.t_rel_pct).sum::<f64>() * k,
        r_deg_per_100m: scored.iter().map(|s| s.r_deg_per_100m).sum::<f64>() * k,
    };
    let tracks: Vec<Track> = inputs
        .iter()
        .filter_map(|s| {
            s.step_cov
                .as_ref()
                .map(|c| (s.gt.as_slice(), s.est.as_slice(), c.as_slice()))
        })
        .collect();
    // One model's covariances: every sequence with the same correlations.
    let with_covariances: Vec<&SequenceInput> =
        inputs.iter().filter(|s| s.step_cov.is_some()).collect();
    let lags = with_covariances
        .first()
        .map(|s| s.lag_correlation.clone())
        .unwrap_or_default();
    if let Some(other) = with_covariances.iter().find(|s| s.lag_correlation != lags) {
        bail!(
            "{} and {}: their covariances were written with different lag correlations (another model or recalibration); score them apart",
            with_covariances[0].est_path.display(),
            other.est_path.display()
        );
    }
    let consistency =
        (!tracks.is_empty()).then(|| consistency_by_window(&tracks, MAX_WINDOW, &lags));
    Ok(Evaluation {
        figures: EvalFigures {
            sequences,
            pooled,
            mean_of_sequences,
            consistency,
            window_lag_correlation: lags,
        },
        details,
    })
}
