//! Umeyama's closed-form least-squares alignment of two point sets
//! (IEEE PAMI 1991): the rotation, translation and, optionally, scale that
//! map `x` onto `y` with the smallest sum of squared distances.

use nalgebra::{Matrix3, Vector3};

/// `y ~ scale * r * x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    pub scale: f64,
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl Similarity {
    pub fn identity() -> Self {
        Self {
            scale: 1.0,
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p * self.scale + self.t
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum UmeyamaError {
    #[error("alignment needs the same number of points on both sides ({0} vs {1})")]
    CountMismatch(usize, usize),
    #[error("alignment needs at least 3 points, found {0}")]
    TooFewPoints(usize),
    #[error("the estimated positions do not spread (all at one point): no scale can be fitted")]
    Degenerate,
}

/// Fits `y ~ s R x + t`; with `with_scale == false`, `s = 1` (SE(3)).
pub fn umeyama(
    x: &[Vector3<f64>],
    y: &[Vector3<f64>],
    with_scale: bool,
) -> Result<Similarity, UmeyamaError> {
    if x.len() != y.len() {
        return Err(UmeyamaError::CountMismatch(x.len(), y.len()));
    }
    let n = x.len();
    if n < 3 {
        return Err(UmeyamaError::TooFewPoints(n));
    }
    let inv_n = 1.0 / n as f64;
    let mean_x = x.iter().sum::<Vector3<f64>>() * inv_n;
    let mean_y = y.iter().sum::<Vector3<f64>>() * inv_n;
    let mut cov = Matrix3::zeros();
    let mut var_x = 0.0;
    for (a, b) in x.iter().zip(y) {
        let dx = a - mean_x;
        cov += (b - mean_y) * dx.transpose();
        var_x += dx.norm_squared();
    }
    cov *= inv_n;
    var_x *= inv_n;

    let svd = cov.svd(true, true);
    let u = svd.u.expect("requested");
    let v_t = svd.v_t.expect("requested");
    // A reflection is never a valid answer: flip the weakest direction.
    let mut s = Matrix3::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * v_t;
    let scale = if with_scale {
        if var_x <= f64::MIN_POSITIVE {
            return Err(UmeyamaError::Degenerate);
        }
        (Matrix3::from_diagonal(&svd.singular_values) * s).trace() / var_x
    } else {
        1.0
    };
    let t = mean_y - r * mean_x * scale;
    Ok(Similarity { scale, r, t })
}
