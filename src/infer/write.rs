//! `OUT/NN.txt` (global poses, KITTI format), `OUT/NN_cov.txt` (per-step
//! covariance, 21 numbers a line) and `OUT/NN_global_cov.txt` (every global
//! pose's covariance, as `uvo propagate` writes it), each atomically.

use super::sequence::SequencePrediction;
use crate::lie::covariance_file::format_covariances;
use crate::lie::pose_file::{format_poses, write_atomic};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub fn write_prediction(out: &Path, name: &str, p: &SequencePrediction) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create folder", out.display()))?;
    let poses = out.join(format!("{name}.txt"));
    let cov = out.join(format!("{name}_cov.txt"));
    let global_cov = out.join(format!("{name}_global_cov.txt"));
    write_atomic(&poses, format_poses(&p.global_poses()).as_bytes())?;
    write_atomic(&cov, format_covariances(&p.step_covariances()).as_bytes())?;
    write_atomic(&global_cov, format_covariances(&p.global_covariances()).as_bytes())?;
    Ok(vec![poses, cov, global_cov])
}
