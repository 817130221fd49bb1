//! f64 Cholesky of a 6x6 covariance with the non-positive-definite policy the
//! GPU kernels share: a pivot must keep at least `PD_REL_EPS` of its diagonal
//! entry; otherwise the matrix is "not PD" and is retried as
//! `Sigma + eps diag(Sigma)` with `eps = JITTER_START * 10^a`, a = 0..JITTER_TRIES-1
//! (relative jitter: invariant to the units of each axis). If every try fails
//! (or a diagonal entry is not positive and finite) the factor is `None`.

use nalgebra::{Matrix6, Vector6};

pub const PD_REL_EPS: f64 = 1e-6;
pub const JITTER_START: f64 = 1e-6;
pub const JITTER_TRIES: u32 = 8;

/// A lower-triangular factor `L L^T = Sigma + jitter diag(Sigma)`.
pub struct Factor {
    pub l: Matrix6<f64>,
    /// 0 when the matrix was positive definite as given.
    pub jitter: f64,
}

/// `x > floor`, false when either is NaN (a NaN pivot fails the test).
fn is_above(x: f64, floor: f64) -> bool {
    x.partial_cmp(&floor) == Some(std::cmp::Ordering::Greater)
}

/// Plain Cholesky with the relative pivot test; `None` when it fails.
pub fn cholesky_strict(m: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let mut l = Matrix6::zeros();
    for j in 0..6 {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !d.is_finite() || !is_above(d, PD_REL_EPS * m[(j, j)]) {
            return None;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in j + 1..6 {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    Some(l)
}

/// Cholesky with the jitter policy; `None` only when every try fails.
pub fn factor(m: &Matrix6<f64>) -> Option<Factor> {
    if (0..6).any(|i| !m[(i, i)].is_finite() || !is_above(m[(i, i)], 0.0)) {
        return None;
    }
    if let Some(l) = cholesky_strict(m) {
        return Some(Factor { l, jitter: 0.0 });
    }
    let mut eps = JITTER_START;
    for _ in 0..JITTER_TRIES {
        let mut j = *m;
        for i in 0..6 {
            j[(i, i)] *= 1.0 + eps;
        }
        if let Some(l) = cholesky_strict(&j) {
            return Some(Factor { l, jitter: eps });
        }
        eps *= 10.0;
    }
    None
}

/// Solves `L L^T x = b` by forward and back substitution.
pub fn solve(l: &Matrix6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    let mut y = Vector6::zeros();
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * y[k];
        }
        y[i] = s / l[(i, i)];
    }
    let mut x = Vector6::zeros();
    for i in (0..6).rev() {
        let mut s = y[i];
        for k in i + 1..6 {
            s -= l[(k, i)] * x[k];
        }
        x[i] = s / l[(i, i)];
    }
    x
}

/// `log |L L^T| = 2 sum log L_ii`.
pub fn log_det(l: &Matrix6<f64>) -> f64 {
    2.0 * (0..6).map(|i| l[(i, i)].ln()).sum::<f64>()
}

/// `(L L^T)^-1` column by column through [`solve`] (needed by the gradient
/// of the log-determinant; the loss itself only solves).
pub fn inverse(l: &Matrix6<f64>) -> Matrix6<f64> {
    let mut inv = Matrix6::zeros();
    for c in 0..6 {
        let mut e = Vector6::zeros();
        e[c] = 1.0;
        inv.set_column(c, &solve(l, &e));
    }
    inv
}
