//! Covariance files, one 6x6 matrix per line, `[rho; phi]` order:
//! 21 numbers (upper triangle, row-major) or 6 numbers (the diagonal, i.e.
//! variances). Errors name the file and the 1-based line.

use crate::lie::pose_file::parse_numbers;
use anyhow::{bail, Context, Result};
use nalgebra::Matrix6;
use std::path::Path;

/// Relative tolerance on symmetric-eigen checks: a covariance must be
/// positive definite to give an interval and a likelihood.
const MIN_EIGEN_RELATIVE: f64 = 1e-12;

/// Builds the matrix from 6 (diagonal) or 21 (upper triangle) numbers.
pub fn matrix_from_numbers(v: &[f64]) -> Option<Matrix6<f64>> {
    let mut m = Matrix6::zeros();
    match v.len() {
        6 => {
            for i in 0..6 {
                m[(i, i)] = v[i];
            }
        }
        21 => {
            let mut k = 0;
            for i in 0..6 {
                for j in i..6 {
                    m[(i, j)] = v[k];
                    m[(j, i)] = v[k];
                    k += 1;
                }
            }
        }
        _ => return None,
    }
    Some(m)
}

/// The 21 upper-triangle numbers, row-major.
pub fn upper_triangle(m: &Matrix6<f64>) -> [f64; 21] {
    let mut out = [0.0; 21];
    let mut k = 0;
    for i in 0..6 {
        for j in i..6 {
            out[k] = m[(i, j)];
            k += 1;
        }
    }
    out
}

/// Parses a covariance file. With `require_positive_definite`, every matrix
/// must be positive definite (per-step covariances); otherwise positive
/// semi-definite is enough (a global covariance is zero at frame 0).
pub fn parse_covariances(text: &str, path: &Path, require_positive_definite: bool) -> Result<Vec<Matrix6<f64>>> {
    let lines: Vec<&str> = text.lines().collect();
    let Some(last) = lines.iter().rposition(|l| !l.trim().is_empty()) else {
        bail!("{}: empty covariance file", path.display());
    };
    let mut out = Vec::with_capacity(last + 1);
    for (i, line) in lines[..=last].iter().enumerate() {
        let line_no = i + 1;
        let v = parse_numbers(line, path, line_no)?;
        let Some(m) = matrix_from_numbers(&v) else {
            bail!(
                "{}:{}: expected 6 (variances) or 21 (upper triangle, row-major) numbers, found {}",
                path.display(),
                line_no,
                v.len()
            );
        };
        let eig = m.symmetric_eigenvalues();
        let largest = eig.max().abs().max(f64::MIN_POSITIVE);
        let smallest = eig.min();
        let bad = if require_positive_definite {
            smallest <= largest * MIN_EIGEN_RELATIVE
        } else {
            smallest < -largest * 1e-9
        };
        if bad {
            bail!(
                "{}:{}: covariance is not positive {}definite (smallest eigenvalue {:.3e})",
                path.display(),
                line_no,
                if require_positive_definite { "" } else { "semi-" },
                smallest
            );
        }
        out.push(m);
    }
    Ok(out)
}

pub fn read_covariances(path: &Path, require_positive_definite: bool) -> Result<Vec<Matrix6<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("{}: cannot read covariance file", path.display()))?;
    parse_covariances(&text, path, require_positive_definite)
}
