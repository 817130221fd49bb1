//! A ROS `camera_info` YAML file: the calibration file that
//! `camera_calibration` writes and camera drivers load
//! (`image_width`, `image_height`, `camera_matrix: {data: [9]}`,
//! `distortion_coefficients: {data: [..]}`, `projection_matrix: {data: [12]}`),
//! or a `sensor_msgs/msg/CameraInfo` as `ros2 topic echo --once` prints it
//! (`width`, `height`, `k`, `d`, `p`).
//!
//! uvo takes rectified frames, so it reads the projection matrix P (the
//! camera of `image_rect`: `fx = P[0]`, `cx = P[2]`, `fy = P[5]`, `cy = P[6]`),
//! and K only where P is missing or zero; K with non-zero distortion and no
//! P is refused (the frames would need undistorting first).

use crate::data::calib::Intrinsics;
use anyhow::{bail, Context, Result};
use std::path::Path;
use yaml_rust2::{Yaml, YamlLoader};

#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    pub intrinsics: Intrinsics,
    /// The image size the calibration is for (None where the file says 0 or nothing).
    pub size: Option<(u32, u32)>,
    /// Which matrix gave the intrinsics: "P" or "K".
    pub matrix: &'static str,
}

fn number(v: &Yaml) -> Option<f64> {
    match v {
        Yaml::Real(s) => s.parse().ok(),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The numbers of a matrix given as `{data: [..]}` or as a plain list.
fn matrix(doc: &Yaml, keys: &[&str], path: &Path) -> Result<Option<Vec<f64>>> {
    for key in keys {
        let node = &doc[*key];
        if node.is_badvalue() {
            continue;
        }
        let list = match &node["data"] {
            Yaml::Array(a) => a,
            _ => match node {
                Yaml::Array(a) => a,
                _ => bail!(
                    "{}: field {key}: expected a list of numbers or {{data: [...]}}",
                    path.display()
                ),
            },
        };
        let mut out = Vec::with_capacity(list.len());
        for (i, v) in list.iter().enumerate() {
            let x = number(v).with_context(|| {
                format!(
                    "{}: field {key}, entry {}: not a number ({v:?})",
                    path.display(),
                    i + 1
                )
            })?;
            if !x.is_finite() {
                bail!(
                    "{}: field {key}, entry {}: not finite ({x})",
                    path.display(),
                    i + 1
                );
            }
            out.push(x);
        }
        return Ok(Some(out));
    }
    Ok(None)
}

fn integer(doc: &Yaml, keys: &[&str]) -> Option<i64> {
    keys.iter().find_map(|k| doc[*k].as_i64())
}

pub fn parse(text: &str, path: &Path) -> Result<CameraInfo> {
    let docs = YamlLoader::load_from_str(text)
        .map_err(|e| anyhow::anyhow!("{}: not YAML: {e}", path.display()))?;
    let Some(doc) = docs.first() else {
        bail!("{}: empty camera_info file", path.display());
    };
    let p = matrix(doc, &["projection_matrix", "p", "P"], path)?;
    let k = matrix(doc, &["camera_matrix", "k", "K"], path)?;
    let d = matrix(doc, &["distortion_coefficients", "d", "D"], path)?;
    let (intrinsics, which) = match (&p, &k) {
        (Some(p), _) if p.len() == 12 && p[0] != 0.0 => (
            Intrinsics {
                fx: p[0],
                fy: p[5],
                cx: p[2],
                cy: p[6],
            },
            "P",
        ),
        (Some(p), _) if p.len() != 12 => bail!(
            "{}: field projection_matrix: expected 12 numbers (3x4 row-major), found {}",
            path.display(),
            p.len()
        ),
        (_, Some(k)) if k.len() == 9 => {
            if d.as_ref().is_some_and(|d| d.iter().any(|&c| c != 0.0)) {
                bail!(
                    "{}: the camera has lens distortion (distortion_coefficients not all zero) \
                     and no projection_matrix: uvo takes rectified frames; rectify them \
                     (image_proc) and give the rectified camera's projection_matrix",
                    path.display()
                );
            }
            (
                Intrinsics {
                    fx: k[0],
                    fy: k[4],
                    cx: k[2],
                    cy: k[5],
                },
                "K",
            )
        }
        (_, Some(k)) => bail!(
            "{}: field camera_matrix: expected 9 numbers (3x3 row-major), found {}",
            path.display(),
            k.len()
        ),
        _ => bail!(
            "{}: no projection_matrix (P) or camera_matrix (K): not a camera_info file?",
            path.display()
        ),
    };
    let w = integer(doc, &["image_width", "width"]).unwrap_or(0);
    let h = integer(doc, &["image_height", "height"]).unwrap_or(0);
    if w < 0 || h < 0 || w > u32::MAX as i64 || h > u32::MAX as i64 {
        bail!("{}: image size {w}x{h} is not a size", path.display());
    }
    let size = (w > 0 && h > 0).then_some((w as u32, h as u32));
    Ok(CameraInfo {
        intrinsics,
        size,
        matrix: which,
    })
}

pub fn read(path: &Path) -> Result<CameraInfo> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read camera_info", path.display()))?;
    parse(&text, path)
}
