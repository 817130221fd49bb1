//! Covariance files for `uvo eval`, one 6x6 matrix per line, `[rho; phi]`
//! order, 21 numbers (upper triangle, row-major) or 6 (the diagonal): the
//! format of `uvo propagate` and `uvo infer`, parsed by
//! `lie::covariance_file`. Errors name the file and the 1-based line.

use crate::lie::covariance_file::{parse_covariance_lines, Definiteness};
use anyhow::{Context, Result};
use nalgebra::Matrix6;
use std::path::Path;

pub use crate::lie::covariance_file::upper_triangle;

/// Reads a covariance file. With `require_positive_definite`, every matrix
/// must be positive definite (per-step covariances); otherwise positive
/// semi-definite is enough (a global covariance is zero at frame 0).
pub fn read_covariances(path: &Path, require_positive_definite: bool) -> Result<Vec<Matrix6<f64>>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read covariance file", path.display()))?;
    let need = if require_positive_definite {
        Definiteness::Definite
    } else {
        Definiteness::SemiDefinite
    };
    parse_covariance_lines(&text, path, need)
}
