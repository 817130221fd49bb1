//! The frames' times (seconds): from `--times FILE` or `--fps F`, or,
//! with neither, a `times.txt` in the frames' folder or the one above it
//! (the KITTI layout). One time per frame, each finite, non-negative (a
//! bag's log time is unsigned) and later than the one before (the twist
//! divides by the step's duration).

use crate::data::kitti::read_times;
use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

pub struct Times {
    pub seconds: Vec<f64>,
    pub source: String,
}

fn checked(seconds: Vec<f64>, frames: usize, path: &Path) -> Result<Vec<f64>> {
    if seconds.len() != frames {
        bail!(
            "{}: {} times for {frames} frames (one a line, one per frame)",
            path.display(),
            seconds.len()
        );
    }
    for (i, t) in seconds.iter().enumerate() {
        if *t < 0.0 {
            bail!("{}: time {} ({t} s) is negative", path.display(), i + 1);
        }
        if i > 0 && *t <= seconds[i - 1] {
            bail!(
                "{}: time {} ({t} s) is not later than the one before ({} s)",
                path.display(),
                i + 1,
                seconds[i - 1]
            );
        }
    }
    Ok(seconds)
}

pub fn resolve(
    times: Option<&Path>,
    fps: Option<f64>,
    frames_dir: &Path,
    frames: usize,
) -> Result<Times> {
    match (times, fps) {
        (Some(_), Some(_)) => bail!("--times and --fps: give one of them"),
        (None, Some(f)) => {
            if !(f.is_finite() && f > 0.0) {
                bail!("--fps {f}: must be a positive number of frames per second");
            }
            Ok(Times {
                seconds: (0..frames).map(|i| i as f64 / f).collect(),
                source: format!("--fps {f}"),
            })
        }
        (Some(path), None) => Ok(Times {
            seconds: checked(read_times(path)?, frames, path)?,
            source: path.display().to_string(),
        }),
        (None, None) => {
            let candidates: Vec<PathBuf> = [Some(frames_dir), frames_dir.parent()]
                .into_iter()
                .flatten()
                .map(|d| d.join("times.txt"))
                .collect();
            if let Some(path) = candidates.iter().find(|c| c.is_file()) {
                return Ok(Times {
                    seconds: checked(read_times(path)?, frames, path)?,
                    source: path.display().to_string(),
                });
            }
            bail!(
                "no frame times: pass --times FILE or --fps F (no times.txt in {} or the folder above)",
                frames_dir.display()
            )
        }
    }
}
