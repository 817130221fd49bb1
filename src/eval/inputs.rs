//! Reads and checks everything `uvo eval` needs before anything is computed
//! or written: a file pair or a folder pair of KITTI pose files, the optional
//! per-step and global covariances, and the optional validation pair.

use super::covariance_file::read_covariances;
use crate::lie::{pose_file::read_poses, Pose};
use anyhow::{bail, Context, Result};
use nalgebra::Matrix6;
use std::path::{Path, PathBuf};

/// One sequence, read and checked.
#[derive(Clone, Debug)]
pub struct SequenceInput {
    /// The GT file's stem (`00` for `00.txt`).
    pub name: String,
    pub gt_path: PathBuf,
    pub est_path: PathBuf,
    pub gt: Vec<Pose>,
    pub est: Vec<Pose>,
    /// One per step (frames - 1), when `--cov` is given.
    pub step_cov: Option<Vec<Matrix6<f64>>>,
    /// One per frame, read from `<est stem>_global_cov.txt` beside the estimate.
    pub global_cov: Option<Vec<Matrix6<f64>>>,
    /// The correlation of the step errors at lags 1, 2, ... that the
    /// writer of the step covariances recorded in its manifest (`uvo
    /// infer` with a recalibration fitted with lags); empty: none.
    pub lag_correlation: Vec<[f64; 6]>,
}

/// The lag correlations recorded with a step covariance file: its
/// manifest group's `lag_correlation`, checked as a recalibration checks them.
fn recorded_lag_correlation(cov_file: &Path) -> Result<Vec<[f64; 6]>> {
    let Some(detail) = crate::output_manifest::detail_of(cov_file)? else {
        return Ok(Vec::new());
    };
    let Some(value) = detail.get("lag_correlation") else {
        return Ok(Vec::new());
    };
    let lags: Vec<[f64; 6]> = serde_json::from_value(value.clone()).with_context(|| {
        format!(
            "{}: the manifest's lag_correlation of {} is not a list of 6 numbers a lag",
            cov_file
                .with_file_name(crate::output_manifest::MANIFEST_NAME)
                .display(),
            cov_file.display()
        )
    })?;
    crate::lie::correlated_window::check_lag_correlation(&lags).with_context(|| {
        format!(
            "{}: the manifest's lag_correlation of {}",
            cov_file
                .with_file_name(crate::output_manifest::MANIFEST_NAME)
                .display(),
            cov_file.display()
        )
    })?;
    Ok(lags)
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Pose files of a folder (`*.txt`), sorted by name; covariance files
/// (`*_cov.txt`) and timestamps (`*_times.txt`) that may sit beside them are skipped.
fn pose_files_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "txt"))
        .filter(|p| {
            let s = stem(p);
            !s.ends_with("_cov") && !s.ends_with("_times")
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: folder holds no pose file (NN.txt)", dir.display());
    }
    Ok(files)
}

/// The (name, gt, est) file triples of a file pair or a folder pair.
pub fn pair_files(gt: &Path, est: &Path) -> Result<Vec<(String, PathBuf, PathBuf)>> {
    match (gt.is_dir(), est.is_dir()) {
        (true, true) => pose_files_in(gt)?
            .into_iter()
            .map(|g| {
                let name = stem(&g);
                let e = est.join(g.file_name().expect("a listed file"));
                if !e.is_file() {
                    bail!(
                        "{}: no estimate for ground truth {}",
                        e.display(),
                        g.display()
                    );
                }
                Ok((name, g, e))
            })
            .collect(),
        (false, false) => {
            for p in [gt, est] {
                if !p.exists() {
                    bail!("{}: no such file", p.display());
                }
            }
            Ok(vec![(stem(gt), gt.to_path_buf(), est.to_path_buf())])
        }
        (true, false) => bail!(
            "{}: ground truth is a folder but the estimate {} is not",
            gt.display(),
            est.display()
        ),
        (false, true) => bail!(
            "{}: estimate is a folder but the ground truth {} is not",
            est.display(),
            gt.display()
        ),
    }
}

/// Reads a GT/estimate pair and checks that the pose counts agree.
pub fn read_pose_pair(gt_path: &Path, est_path: &Path) -> Result<(Vec<Pose>, Vec<Pose>)> {
    crate::output_manifest::check_listed(est_path)?;
    let gt = read_poses(gt_path)?;
    let est = read_poses(est_path)?;
    if gt.len() != est.len() {
        let (short, long, n_short, n_long) = if est.len() < gt.len() {
            (est_path, gt_path, est.len(), gt.len())
        } else {
            (gt_path, est_path, gt.len(), est.len())
        };
        bail!(
            "{}:{}: pose counts differ: this file ends after {} poses but {} has {}",
            short.display(),
            n_short + 1,
            n_short,
            long.display(),
            n_long
        );
    }
    if gt.len() < 2 {
        bail!(
            "{}: needs at least 2 poses, found {}",
            gt_path.display(),
            gt.len()
        );
    }
    Ok((gt, est))
}

/// The per-step covariance file of a sequence: COV itself for a file pair;
/// `COV/NN_cov.txt` (else `COV/NN.txt`) for a folder pair.
fn step_cov_path(cov: &Path, name: &str) -> Result<PathBuf> {
    if !cov.is_dir() {
        if !cov.is_file() {
            bail!("{}: no such covariance file", cov.display());
        }
        crate::output_manifest::check_listed(cov)?;
        return Ok(cov.to_path_buf());
    }
    for candidate in [
        cov.join(format!("{name}_cov.txt")),
        cov.join(format!("{name}.txt")),
    ] {
        if candidate.is_file() {
            crate::output_manifest::check_listed(&candidate)?;
            return Ok(candidate);
        }
    }
    bail!(
        "{}: no covariance file {name}_cov.txt or {name}.txt for sequence {name}",
        cov.display()
    )
}

/// `<est folder>/<est stem>_global_cov.txt`, when it exists.
pub fn global_cov_path(est_path: &Path) -> Option<PathBuf> {
    let p = est_path.with_file_name(format!("{}_global_cov.txt", stem(est_path)));
    p.is_file().then_some(p)
}

pub fn read_sequences(gt: &Path, est: &Path, cov: Option<&Path>) -> Result<Vec<SequenceInput>> {
    let triples = pair_files(gt, est)?;
    if cov.is_some_and(|c| c.is_dir() != gt.is_dir()) {
        bail!(
            "{}: --cov must be a folder when GT and EST are folders, and a file when they are files",
            cov.expect("checked").display()
        );
    }
    let mut out = Vec::with_capacity(triples.len());
    for (name, gt_path, est_path) in triples {
        let (gt, est) = read_pose_pair(&gt_path, &est_path)?;
        let mut lag_correlation = Vec::new();
        let step_cov = match cov {
            None => None,
            Some(c) => {
                let path = step_cov_path(c, &name)?;
                lag_correlation = recorded_lag_correlation(&path)?;
                let covs = read_covariances(&path, true)?;
                if covs.len() != gt.len() - 1 {
                    bail!(
                        "{}:{}: {} covariances, but {} has {} steps (one per frame after the first)",
                        path.display(),
                        covs.len().min(gt.len() - 1) + 1,
                        covs.len(),
                        est_path.display(),
                        gt.len() - 1
                    );
                }
                Some(covs)
            }
        };
        let global_cov = match global_cov_path(&est_path) {
            None => None,
            Some(path) => {
                crate::output_manifest::check_listed(&path)?;
                let covs = read_covariances(&path, false)?;
                if covs.len() != gt.len() {
                    bail!(
                        "{}:{}: {} global covariances, but {} has {} poses",
                        path.display(),
                        covs.len().min(gt.len()) + 1,
                        covs.len(),
                        est_path.display(),
                        gt.len()
                    );
                }
                Some(covs)
            }
        };
        out.push(SequenceInput {
            name,
            gt_path,
            est_path,
            gt,
            est,
            step_cov,
            global_cov,
            lag_correlation,
        });
    }
    Ok(out)
}
