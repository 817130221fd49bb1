//! Covariance files of `uvo propagate`: one 6x6 covariance per line, left
//! perturbation, `[rho; phi]` order, either 6 numbers (the diagonal) or 21
//! (the upper triangle, row-major). Errors name the file and the 1-based line.

use super::pose_file::parse_numbers;
use anyhow::{bail, Result};
use nalgebra::{Matrix6, SymmetricEigen};
use std::path::Path;

/// Eigenvalues below `-PSD_TOLERANCE * max |eigenvalue|` make a covariance
/// "not positive semi-definite" (rounding of printed values is tolerated).
pub const PSD_TOLERANCE: f64 = 1e-9;

/// The 21 numbers of the upper triangle, row-major.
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

pub fn from_upper_triangle(v: &[f64]) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    let mut k = 0;
    for i in 0..6 {
        for j in i..6 {
            m[(i, j)] = v[k];
            m[(j, i)] = v[k];
            k += 1;
        }
    }
    m
}

/// What a covariance line must be: per-step covariances that give an
/// interval and a likelihood must be positive definite; a global covariance
/// may be singular (it is zero at frame 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Definiteness {
    SemiDefinite,
    Definite,
}

/// Eigenvalues at or below `DEFINITE_TOLERANCE * max |eigenvalue|` make a
/// covariance "not positive definite".
pub const DEFINITE_TOLERANCE: f64 = 1e-12;

/// Parses one covariance line (6 or 21 numbers) and checks that it is
/// positive semi-definite.
pub fn parse_covariance_line(line: &str, path: &Path, line_no: usize) -> Result<Matrix6<f64>> {
    parse_covariance_line_as(line, path, line_no, Definiteness::SemiDefinite)
}

/// Parses one covariance line (6 or 21 numbers) and checks its definiteness.
pub fn parse_covariance_line_as(
    line: &str,
    path: &Path,
    line_no: usize,
    need: Definiteness,
) -> Result<Matrix6<f64>> {
    let v = parse_numbers(line, path, line_no)?;
    let m = match v.len() {
        6 => Matrix6::from_diagonal(&nalgebra::Vector6::from_column_slice(&v)),
        21 => from_upper_triangle(&v),
        n => bail!(
            "{}:{}: expected 6 numbers (diagonal) or 21 (upper triangle, row-major), found {n}",
            path.display(),
            line_no
        ),
    };
    if let Some(problem) = definiteness_problem(&m, need) {
        bail!("{}:{}: {problem}", path.display(), line_no);
    }
    Ok(m)
}

/// Why a symmetric matrix is not a covariance as `need` asks (None when it
/// is): the check of every covariance line, for callers with matrices from
/// elsewhere (the Python package's arrays).
pub fn definiteness_problem(m: &Matrix6<f64>, need: Definiteness) -> Option<String> {
    let eig = SymmetricEigen::new(*m).eigenvalues;
    let scale = eig.iter().fold(0.0f64, |a, &e| a.max(e.abs()));
    let min = eig.min();
    let (bad, what) = match need {
        Definiteness::SemiDefinite => (min < -PSD_TOLERANCE * scale, "semi-definite"),
        Definiteness::Definite => (min <= DEFINITE_TOLERANCE * scale, "definite"),
    };
    bad.then(|| {
        format!(
            "covariance is not positive {what} (smallest eigenvalue {min:.3e}, largest |eigenvalue| {scale:.3e})"
        )
    })
}

/// Parses every line of a non-empty covariance file (a trailing newline is
/// fine, blank lines are not), whatever their number.
pub fn parse_covariance_lines(
    text: &str,
    path: &Path,
    need: Definiteness,
) -> Result<Vec<Matrix6<f64>>> {
    let lines: Vec<&str> = text.lines().collect();
    let Some(last) = lines.iter().rposition(|l| !l.trim().is_empty()) else {
        bail!("{}: empty covariance file", path.display());
    };
    lines[..=last]
        .iter()
        .enumerate()
        .map(|(i, l)| parse_covariance_line_as(l, path, i + 1, need))
        .collect()
}

/// Parses a covariance file with exactly `expected` lines (a trailing
/// newline is fine, blank lines are not).
pub fn parse_covariances(text: &str, path: &Path, expected: usize) -> Result<Vec<Matrix6<f64>>> {
    let lines: Vec<&str> = text.lines().collect();
    let count = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    if count != expected {
        bail!(
            "{}: expected {expected} covariance lines (one per relative pose, N-1 for N poses), found {count}",
            path.display()
        );
    }
    lines[..count]
        .iter()
        .enumerate()
        .map(|(i, l)| parse_covariance_line(l, path, i + 1))
        .collect()
}

/// One line of 21 numbers per covariance.
pub fn format_covariances(covs: &[Matrix6<f64>]) -> String {
    let mut s = String::with_capacity(covs.len() * 21 * 17);
    for c in covs {
        let row = upper_triangle(c);
        for (k, v) in row.iter().enumerate() {
            if k > 0 {
                s.push(' ');
            }
            s.push_str(&format!("{v:.9e}"));
        }
        s.push('\n');
    }
    s
}
