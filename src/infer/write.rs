//! `OUT/NN.txt` (global poses, KITTI format), `OUT/NN_cov.txt` (per-step
//! covariance, 21 numbers a line) and `OUT/NN_global_cov.txt` (every global
//! pose's covariance, as `uvo propagate` writes it), and `OUT/manifest.json`
//! listing the sequences whose three files are complete, with the checkpoint
//! and revision that wrote them.
//!
//! A run's sequences are staged (written in full to temporaries) one by one
//! and committed together once the last is staged: a sequence that cannot
//! be read or a full disk then fails before any earlier file was replaced.

use super::sequence::SequencePrediction;
use crate::files::Staged;
use crate::lie::covariance_file::format_covariances;
use crate::lie::pose_file::format_poses;
use crate::model::recalibration::Recalibration;
use crate::output_manifest;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// One sequence's three files, written to their temporaries.
pub struct StagedSequence {
    name: String,
    frames: usize,
    files: [Staged; 3],
}

impl StagedSequence {
    pub fn paths(&self) -> Vec<PathBuf> {
        self.files
            .iter()
            .map(|s| s.target().to_path_buf())
            .collect()
    }
}

/// Writes one sequence's files to temporaries in `out` (made if missing).
pub fn stage_prediction(out: &Path, name: &str, p: &SequencePrediction) -> Result<StagedSequence> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    let global = p.global_poses();
    let files = [
        Staged::write(
            &out.join(format!("{name}.txt")),
            format_poses(&global).as_bytes(),
        )?,
        Staged::write(
            &out.join(format!("{name}_cov.txt")),
            format_covariances(&p.step_covariances()).as_bytes(),
        )?,
        Staged::write(
            &out.join(format!("{name}_global_cov.txt")),
            format_covariances(&p.global_covariances()).as_bytes(),
        )?,
    ];
    Ok(StagedSequence {
        name: name.to_string(),
        frames: global.len(),
        files,
    })
}

/// Moves every staged sequence into place and lists them in the manifest,
/// each with `provenance` (the checkpoint and revision). Their groups are
/// taken off the list first, so a kill in between leaves them unlisted.
pub fn commit_predictions(
    out: &Path,
    staged: Vec<StagedSequence>,
    provenance: &serde_json::Value,
) -> Result<()> {
    let names: Vec<&str> = staged.iter().map(|s| s.name.as_str()).collect();
    output_manifest::begin_groups(out, WRITER, &names)?;
    let mut groups = Vec::new();
    for s in staged {
        let paths = s.paths();
        for f in s.files {
            f.commit()?;
        }
        let mut detail = serde_json::json!({ "frames": s.frames });
        if let (Some(d), Some(p)) = (detail.as_object_mut(), provenance.as_object()) {
            d.extend(p.clone());
        }
        groups.push((s.name, paths, detail));
    }
    output_manifest::finish_groups(out, WRITER, &groups)
}

/// Stages and commits one sequence (the library's callers write one at a
/// time), its manifest group recording `detail` (see [`covariance_detail`]).
pub fn write_prediction(
    out: &Path,
    name: &str,
    p: &SequencePrediction,
    detail: &serde_json::Value,
) -> Result<Vec<PathBuf>> {
    crate::files::remove_stale_temporaries(out);
    let staged = stage_prediction(out, name, p)?;
    let paths = staged.paths();
    commit_predictions(out, vec![staged], detail)?;
    Ok(paths)
}

/// What the readers of the step covariances need recorded beside them: the
/// lag correlations of the errors of the recalibration applied, with which
/// `uvo eval` compounds windows (`lie::correlated_window`); `{}` without.
pub fn covariance_detail(applied: Option<&Recalibration>) -> serde_json::Value {
    match applied.filter(|r| !r.lag_correlation.is_empty()) {
        Some(r) => serde_json::json!({ "lag_correlation": r.lag_correlation }),
        None => serde_json::json!({}),
    }
}

/// What the manifest records of the run that wrote a group: the checkpoint
/// (its path and a fingerprint of its bytes) and uvo's revision.
pub fn provenance(checkpoint: &Path) -> Result<serde_json::Value> {
    let bytes = std::fs::read(checkpoint)
        .with_context(|| format!("--checkpoint {}: cannot read", checkpoint.display()))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    crate::data::cache::fnv(&mut h, &bytes);
    Ok(serde_json::json!({
        "checkpoint": checkpoint.display().to_string(),
        "checkpoint_fnv1a": format!("{h:016x}"),
        "revision": env!("UVO_GIT_REVISION"),
    }))
}

/// The writer named in the output folder's manifest.
const WRITER: &str = "uvo infer";
