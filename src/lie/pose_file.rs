//! KITTI pose files: one line per frame, 12 numbers, `[R | t]` row-major.
//! Errors name the file and the 1-based line.

use super::c_format::format_c_exp;
use super::se3::Pose;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// Rotation blocks further than this from orthonormal are refused.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

/// Positions further than this from the origin on any axis (metres) are
/// refused: no trajectory spans 10 000 km, and coordinates of 1e200 made the
/// metrics overflow to inf and the plots' axis ticks never end.
pub const MAX_COORDINATE_M: f64 = 1e7;

/// Parses whitespace-separated numbers of one line; names file and line on error.
pub fn parse_numbers(text: &str, path: &Path, line_no: usize) -> Result<Vec<f64>> {
    text.split_whitespace()
        .enumerate()
        .map(|(k, tok)| {
            let v: f64 = tok.parse().map_err(|_| {
                anyhow::anyhow!(
                    "{}:{}: field {} is not a number: {:?}",
                    path.display(),
                    line_no,
                    k + 1,
                    tok
                )
            })?;
            if !v.is_finite() {
                bail!(
                    "{}:{}: field {} is not finite ({})",
                    path.display(),
                    line_no,
                    k + 1,
                    tok
                );
            }
            Ok(v)
        })
        .collect()
}

/// Why a pose read from outside (a file, an array) is refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PoseProblem {
    /// The rotation block is further than [`ORTHONORMAL_TOLERANCE`] from a
    /// rotation (the error of [`Pose::orthonormality_error`]).
    NotARotation(f64),
    /// Position coordinate `axis` lies beyond [`MAX_COORDINATE_M`].
    TooFar { axis: usize, value: f64 },
}

/// The checks every pose file line passes, for callers with poses from
/// elsewhere (the Python package's arrays), so both refuse the same poses.
pub fn pose_problem(pose: &Pose) -> Option<PoseProblem> {
    let err = pose.orthonormality_error();
    // A NaN (from a non-finite entry) is refused too.
    if err.is_nan() || err > ORTHONORMAL_TOLERANCE {
        return Some(PoseProblem::NotARotation(err));
    }
    (0..3)
        .find(|&k| pose.t[k].is_nan() || pose.t[k].abs() > MAX_COORDINATE_M)
        .map(|axis| PoseProblem::TooFar {
            axis,
            value: pose.t[axis],
        })
}

/// Parses the text of a KITTI pose file (blank lines are not allowed in the
/// middle; a trailing newline is fine).
pub fn parse_poses(text: &str, path: &Path) -> Result<Vec<Pose>> {
    let mut poses = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    let last_nonblank = lines.iter().rposition(|l| !l.trim().is_empty());
    let Some(last) = last_nonblank else {
        bail!("{}: empty pose file", path.display());
    };
    for (i, line) in lines[..=last].iter().enumerate() {
        let line_no = i + 1;
        let v = parse_numbers(line, path, line_no)?;
        if v.len() != 12 {
            bail!(
                "{}:{}: expected 12 numbers (3x4 [R|t] row-major), found {}",
                path.display(),
                line_no,
                v.len()
            );
        }
        let arr: [f64; 12] = v.try_into().expect("length checked");
        let pose = Pose::from_kitti_row(&arr);
        match pose_problem(&pose) {
            None => {}
            Some(PoseProblem::NotARotation(err)) => bail!(
                "{}:{}: rotation block is not a rotation (orthonormality error {:.3e} > {:.0e})",
                path.display(),
                line_no,
                err,
                ORTHONORMAL_TOLERANCE
            ),
            Some(PoseProblem::TooFar { axis, value }) => bail!(
                "{}:{}: field {} ({} m) puts the position beyond {:.0e} m of the origin (a unit or a parsing slip?)",
                path.display(),
                line_no,
                4 * axis + 4,
                value,
                MAX_COORDINATE_M
            ),
        }
        poses.push(pose);
    }
    Ok(poses)
}

pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read pose file", path.display()))?;
    parse_poses(&text, path)
}

/// Digits after the point in written poses: they read back exact to 1e-9
/// relative.
pub const POSE_DIGITS: usize = 9;

/// Formats poses as KITTI lines (C `%e`, as the devkit writes them).
pub fn format_poses(poses: &[Pose]) -> String {
    let mut s = String::with_capacity(poses.len() * 200);
    for p in poses {
        let row = p.to_kitti_row();
        let parts: Vec<String> = row.iter().map(|v| format_c_exp(*v, POSE_DIGITS)).collect();
        s.push_str(&parts.join(" "));
        s.push('\n');
    }
    s
}

use crate::files::write_atomic;

pub fn write_poses(path: &Path, poses: &[Pose]) -> Result<()> {
    write_atomic(path, format_poses(poses).as_bytes())
}

/// Relative poses `T_i = P_{i-1}^-1 P_i` for i = 1..N-1.
pub fn relative_poses(global: &[Pose]) -> Vec<Pose> {
    global.windows(2).map(|w| w[0].inverse() * w[1]).collect()
}

/// Global poses from relative ones, frame 0 at identity: `P_i = P_{i-1} T_i`.
pub fn chain(relative: &[Pose]) -> Vec<Pose> {
    let mut out = Vec::with_capacity(relative.len() + 1);
    out.push(Pose::identity());
    for t in relative {
        let next = out.last().expect("non-empty") * t;
        out.push(next);
    }
    out
}
