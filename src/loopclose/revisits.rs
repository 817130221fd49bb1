//! Ground-truth revisits of a sequence and the detector's precision and
//! recall against them. The synthetic world lists its revisits in
//! `sequences/NN/loops.txt`; for other data (real KITTI) they come from the
//! ground-truth poses by the same rule: a frame j revisits the closest earlier
//! frame i within `radius` metres horizontally and at least `min_gap` frames back.

use crate::data::kitti::sequence_dir;
use crate::data::synth::trajectory::revisits;
use crate::lie::Pose;
use crate::posegraph::loop_detect_score::{read_revisits, score};
use anyhow::Result;
use std::path::Path;

/// The detector against ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorScore {
    /// From the place recognition.
    pub candidates: usize,
    /// After the verification by the network pose and the covariance gate.
    pub accepted: usize,
    /// Ground-truth revisit frames (`loops.txt` or from the GT poses).
    pub true_revisits: usize,
    /// Of the accepted loops against the ground truth (NaN if undefined).
    pub precision: f64,
    pub recall: f64,
    /// The same for the candidates before verification.
    pub candidate_precision: f64,
    pub candidate_recall: f64,
    /// Where the ground-truth revisits came from (empty without ground truth).
    pub revisit_source: String,
}

/// Ground-truth revisits `(j, i, distance)` and a note saying where they come from.
pub fn ground_truth_revisits(
    data: &Path,
    sequence: &str,
    poses: &[Pose],
    radius: f64,
    min_gap: usize,
) -> Result<(Vec<(usize, usize, f64)>, String)> {
    let file = sequence_dir(data, sequence).join("loops.txt");
    if file.exists() {
        let listed = read_revisits(&file)?;
        if let Some(&(j, _, _)) = listed.iter().find(|(j, _, _)| *j >= poses.len()) {
            anyhow::bail!(
                "{}: revisit frame {j} is beyond the sequence's {} frames",
                file.display(),
                poses.len()
            );
        }
        return Ok((listed, format!("{}", file.display())));
    }
    Ok((
        revisits(poses, min_gap, radius),
        format!("ground-truth poses: within {radius} m, at least {min_gap} frames apart"),
    ))
}

fn or_nan(v: f64, defined: bool) -> f64 {
    if defined {
        v
    } else {
        f64::NAN
    }
}

/// Scores candidate and accepted pairs `(j, i)`; without ground truth
/// (`truth == None`) only the counts are known.
pub fn score_detector(
    candidates: &[(usize, usize)],
    accepted: &[(usize, usize)],
    truth: Option<(&[(usize, usize, f64)], &[Pose], String)>,
    radius: f64,
    min_gap: usize,
) -> DetectorScore {
    let Some((listed, poses, source)) = truth else {
        return DetectorScore {
            candidates: candidates.len(),
            accepted: accepted.len(),
            true_revisits: 0,
            precision: f64::NAN,
            recall: f64::NAN,
            candidate_precision: f64::NAN,
            candidate_recall: f64::NAN,
            revisit_source: String::new(),
        };
    };
    let c = score(candidates, listed, poses, radius, min_gap);
    let a = score(accepted, listed, poses, radius, min_gap);
    DetectorScore {
        candidates: candidates.len(),
        accepted: accepted.len(),
        true_revisits: listed.len(),
        precision: or_nan(a.precision, !accepted.is_empty()),
        recall: or_nan(a.recall, !listed.is_empty()),
        candidate_precision: or_nan(c.precision, !candidates.is_empty()),
        candidate_recall: or_nan(c.recall, !listed.is_empty()),
        revisit_source: source,
    }
}
