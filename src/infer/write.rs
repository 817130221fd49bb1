//! `OUT/NN.txt` (global poses, KITTI format), `OUT/NN_cov.txt` (per-step
//! covariance, 21 numbers a line) and `OUT/NN_global_cov.txt` (every global
//! pose's covariance, as `uvo propagate` writes it), each atomically, and
//! `OUT/manifest.json` listing the sequences whose three files are complete.

use super::sequence::SequencePrediction;
use crate::files::Staged;
use crate::lie::covariance_file::format_covariances;
use crate::lie::pose_file::format_poses;
use crate::output_manifest;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub fn write_prediction(out: &Path, name: &str, p: &SequencePrediction) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    crate::files::remove_stale_temporaries(out);
    let poses = out.join(format!("{name}.txt"));
    let cov = out.join(format!("{name}_cov.txt"));
    let global_cov = out.join(format!("{name}_global_cov.txt"));
    // All three in full first: a full disk fails here, with the earlier output still listed and whole.
    let global = p.global_poses();
    let staged = [
        Staged::write(&poses, format_poses(&global).as_bytes())?,
        Staged::write(&cov, format_covariances(&p.step_covariances()).as_bytes())?,
        Staged::write(
            &global_cov,
            format_covariances(&p.global_covariances()).as_bytes(),
        )?,
    ];
    output_manifest::begin_group(out, WRITER, name)?;
    for s in staged {
        s.commit()?;
    }
    output_manifest::finish_group(
        out,
        WRITER,
        name,
        &[&poses, &cov, &global_cov],
        serde_json::json!({ "frames": global.len() }),
    )?;
    Ok(vec![poses, cov, global_cov])
}

/// The writer named in the output folder's manifest.
const WRITER: &str = "uvo infer";
