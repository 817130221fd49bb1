//! The files of `uvo odometry`'s output folder, all from one run: written
//! in full to temporaries first (a full disk fails before any file is
//! replaced), then renamed into place, with `manifest.json` listing the
//! set only once every file is in (`crate::output_manifest`, as `uvo infer`
//! does), so a kill at any moment leaves no half-written file and a folder
//! that tells whether its files are of one run.

use crate::files::{remove_stale_temporaries, Staged};
use crate::output_manifest;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub const POSES: &str = "poses.txt";
pub const STEP_COVARIANCES: &str = "step_cov.txt";
pub const GLOBAL_COVARIANCES: &str = "global_cov.txt";
pub const TUM: &str = "poses.tum";
pub const TUM_WITH_COVARIANCE: &str = "poses_cov.tum";
pub const MCAP: &str = "odometry.mcap";

/// The writer and group named in the folder's manifest.
pub const WRITER: &str = "uvo odometry";
pub const GROUP: &str = "odometry";

/// The contents of every output file.
pub struct OdometryFiles {
    pub poses: String,
    pub step_covariances: String,
    pub global_covariances: String,
    pub tum: String,
    pub tum_with_covariance: String,
    pub mcap: Vec<u8>,
}

/// Writes every file into `out`; returns their paths.
pub fn write(out: &Path, files: &OdometryFiles, detail: serde_json::Value) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("--out {}: cannot create folder", out.display()))?;
    remove_stale_temporaries(out);
    let contents: [(&str, &[u8]); 6] = [
        (POSES, files.poses.as_bytes()),
        (STEP_COVARIANCES, files.step_covariances.as_bytes()),
        (GLOBAL_COVARIANCES, files.global_covariances.as_bytes()),
        (TUM, files.tum.as_bytes()),
        (TUM_WITH_COVARIANCE, files.tum_with_covariance.as_bytes()),
        (MCAP, &files.mcap),
    ];
    let paths: Vec<PathBuf> = contents.iter().map(|(name, _)| out.join(name)).collect();
    let staged = contents
        .iter()
        .zip(&paths)
        .map(|((_, bytes), path)| Staged::write(path, bytes))
        .collect::<Result<Vec<_>>>()?;
    output_manifest::begin_group(out, WRITER, GROUP)?;
    for s in staged {
        s.commit()?;
    }
    let refs: Vec<&Path> = paths.iter().map(PathBuf::as_path).collect();
    output_manifest::finish_group(out, WRITER, GROUP, &refs, detail)?;
    Ok(paths)
}
