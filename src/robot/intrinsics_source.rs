//! Where `uvo odometry` gets the camera's intrinsics: `--intrinsics`
//! given as `fx,fy,cx,cy`, or as a file (a ROS `camera_info` YAML when it
//! ends in .yaml / .yml, else a KITTI `calib.txt`), or, with no option, a
//! `calib.txt` in the frames' folder or the one above it (the KITTI layout:
//! `sequences/NN/calib.txt` beside `image_2/`).

use super::camera_info;
use crate::data::calib::{Calib, Intrinsics};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The intrinsics and a sentence saying where they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Found {
    pub intrinsics: Intrinsics,
    pub source: String,
}

/// `fx,fy,cx,cy`, if `text` is four comma-separated numbers.
fn parse_numbers(text: &str) -> Option<Result<Intrinsics>> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return None;
    }
    let mut v = [0.0; 4];
    for (i, p) in parts.iter().enumerate() {
        match p.parse::<f64>() {
            Ok(x) => v[i] = x,
            // One number among words: a file name with commas, or a typo.
            Err(_) if i == 0 => return None,
            Err(_) => {
                return Some(Err(anyhow::anyhow!(
                    "--intrinsics {text:?}: {} ({:?}) is not a number (expected fx,fy,cx,cy)",
                    ["fx", "fy", "cx", "cy"][i],
                    p
                )))
            }
        }
    }
    Some(Ok(Intrinsics {
        fx: v[0],
        fy: v[1],
        cx: v[2],
        cy: v[3],
    }))
}

fn from_file(path: &Path, calib_camera: usize, frame: (u32, u32)) -> Result<Found> {
    let yaml = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"));
    if yaml {
        let info = camera_info::read(path)?;
        if let Some((w, h)) = info.size {
            if (w, h) != frame {
                bail!(
                    "{}: the calibration is for {w}x{h} images, the frames are {}x{}",
                    path.display(),
                    frame.0,
                    frame.1
                );
            }
        }
        return Ok(Found {
            intrinsics: info.intrinsics,
            source: format!("{} (camera_info, {})", path.display(), info.matrix),
        });
    }
    if calib_camera > 3 {
        bail!("--calib-camera {calib_camera}: KITTI calib.txt has cameras 0 to 3");
    }
    let calib = Calib::read(path)?;
    Ok(Found {
        intrinsics: calib.intrinsics(calib_camera),
        source: format!("{} (KITTI calib, P{calib_camera})", path.display()),
    })
}

/// Resolves `--intrinsics` (or its absence) for frames of size `frame`
/// in `frames_dir`.
pub fn resolve(
    option: Option<&str>,
    frames_dir: &Path,
    calib_camera: usize,
    frame: (u32, u32),
) -> Result<Found> {
    match option {
        Some(text) => {
            if let Some(k) = parse_numbers(text) {
                return Ok(Found {
                    intrinsics: k?,
                    source: format!("--intrinsics {text}"),
                });
            }
            let path = PathBuf::from(text);
            if !path.is_file() {
                bail!(
                    "--intrinsics {text:?}: neither fx,fy,cx,cy nor a file (calib.txt or camera_info .yaml)"
                );
            }
            from_file(&path, calib_camera, frame).with_context(|| format!("--intrinsics {text}"))
        }
        None => {
            let candidates = [
                frames_dir.join("calib.txt"),
                frames_dir
                    .parent()
                    .map(|p| p.join("calib.txt"))
                    .unwrap_or_default(),
            ];
            if let Some(c) = candidates.iter().find(|c| c.is_file()) {
                return from_file(c, calib_camera, frame);
            }
            bail!(
                "no intrinsics: pass --intrinsics fx,fy,cx,cy, a KITTI calib.txt or a camera_info \
                 .yaml (none found at {} or {})",
                candidates[0].display(),
                candidates[1].display()
            )
        }
    }
}
