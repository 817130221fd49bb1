//! SO(3) in f64: skew matrices, Rodrigues exp, log with care near 0 and pi,
//! and the left Jacobian, following `shared/spec/uvo-math.md`.

use nalgebra::{Matrix3, Vector3};

/// Below this angle (rad) the closed forms are replaced by Taylor series.
pub const SMALL_ANGLE: f64 = 1e-5;

/// `a^`, the skew matrix with `hat(a) * b = a x b`.
pub fn hat(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Inverse of [`hat`] (reads the antisymmetric part).
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// Rodrigues: `exp(phi^)`.
pub fn exp(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let t = t2.sqrt();
    let k = hat(phi);
    let (a, b) = if t < SMALL_ANGLE {
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
        )
    } else {
        (t.sin() / t, (1.0 - t.cos()) / t2)
    };
    Matrix3::identity() + k * a + k * k * b
}

/// Inverse of [`exp`], angle in `[0, pi]`.
pub fn log(r: &Matrix3<f64>) -> Vector3<f64> {
    let cos_t = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    // atan2 of (sin t, cos t) rather than acos: acos loses precision near pi
    // and its error would be amplified again by 1 / sin t below.
    let w = vee(r);
    let sin_t = w.norm();
    let t = sin_t.atan2(cos_t);
    if t < SMALL_ANGLE {
        // sin t / t ~ 1 + t^2/6: the antisymmetric part gives phi directly.
        return w * (1.0 + t * t / 6.0);
    }
    if std::f64::consts::PI - t < 1e-3 {
        // Near pi the antisymmetric part vanishes; read the axis from the
        // symmetric part R + R^T = 2 cos t I + 2 (1 - cos t) a a^T.
        let s = (r + r.transpose()) * 0.5 - Matrix3::identity() * cos_t;
        let d = Vector3::new(s[(0, 0)], s[(1, 1)], s[(2, 2)]);
        let i = d.imax();
        let mut axis = s.column(i).into_owned();
        let n = axis.norm();
        if n > 0.0 {
            axis /= n;
        }
        // Choose the sign that agrees with the (small) antisymmetric part.
        if w.dot(&axis) < 0.0 {
            axis = -axis;
        }
        return axis * t;
    }
    w * (t / sin_t)
}

/// Left Jacobian `J = I + (1 - cos t)/t^2 phi^ + (t - sin t)/t^3 (phi^)^2`.
pub fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let t = t2.sqrt();
    let k = hat(phi);
    let (a, b) = if t < SMALL_ANGLE {
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// Inverse of the left Jacobian.
pub fn left_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let t = t2.sqrt();
    let k = hat(phi);
    let b = if t < SMALL_ANGLE {
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        1.0 / t2 - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() - k * 0.5 + k * k * b
}

/// Rotation angle of a rotation matrix in `[0, pi]`.
pub fn angle(r: &Matrix3<f64>) -> f64 {
    ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}
