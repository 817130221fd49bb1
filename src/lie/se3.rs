//! SE(3) in f64 with tangent order `[rho; phi]` and left perturbations
//! (`shared/spec/uvo-math.md`, "Conventions").

use super::so3;
use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

/// A rigid transform `[[R, t], [0, 1]]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    pub fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    pub fn new(r: Matrix3<f64>, t: Vector3<f64>) -> Self {
        Self { r, t }
    }

    pub fn inverse(&self) -> Self {
        let rt = self.r.transpose();
        Self {
            r: rt,
            t: -(rt * self.t),
        }
    }

    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }

    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t);
        m
    }

    /// A pose from the 16 numbers of its 4x4 matrix, row-major.
    pub fn from_row_major(v: &[f64]) -> Self {
        Self::from_matrix(&Matrix4::from_row_slice(&v[..16]))
    }

    pub fn from_matrix(m: &Matrix4<f64>) -> Self {
        Self {
            r: m.fixed_view::<3, 3>(0, 0).into_owned(),
            t: m.fixed_view::<3, 1>(0, 3).into_owned(),
        }
    }

    /// The 12 numbers of a KITTI pose line: `[R | t]` row-major.
    pub fn to_kitti_row(&self) -> [f64; 12] {
        let mut out = [0.0; 12];
        for i in 0..3 {
            for j in 0..3 {
                out[4 * i + j] = self.r[(i, j)];
            }
            out[4 * i + 3] = self.t[i];
        }
        out
    }

    pub fn from_kitti_row(v: &[f64; 12]) -> Self {
        let r = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
        Self {
            r,
            t: Vector3::new(v[3], v[7], v[11]),
        }
    }

    /// `Ad(T) = [[C, r^ C], [0, C]]`.
    pub fn adjoint(&self) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(so3::hat(&self.t) * self.r));
        a.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.r);
        a
    }

    /// Largest deviation of `R^T R` from identity, and `det R`: how far the
    /// rotation block is from a rotation.
    pub fn orthonormality_error(&self) -> f64 {
        let e = (self.r.transpose() * self.r - Matrix3::identity())
            .abs()
            .max();
        e.max((self.r.determinant() - 1.0).abs())
    }
}

impl std::ops::Mul for Pose {
    type Output = Pose;
    fn mul(self, rhs: Pose) -> Pose {
        self.compose(&rhs)
    }
}

impl std::ops::Mul for &Pose {
    type Output = Pose;
    fn mul(self, rhs: &Pose) -> Pose {
        self.compose(rhs)
    }
}

pub fn rho(xi: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(xi[0], xi[1], xi[2])
}

pub fn phi(xi: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(xi[3], xi[4], xi[5])
}

pub fn join(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// `exp(xi^) = [[C, J rho], [0, 1]]`.
pub fn exp(xi: &Vector6<f64>) -> Pose {
    let p = phi(xi);
    Pose {
        r: so3::exp(&p),
        t: so3::left_jacobian(&p) * rho(xi),
    }
}

/// Inverse of [`exp`].
pub fn log(t: &Pose) -> Vector6<f64> {
    let p = so3::log(&t.r);
    join(&(so3::left_jacobian_inv(&p) * t.t), &p)
}

/// `xi^curly = [[phi^, rho^], [0, phi^]]`.
pub fn curly_wedge(xi: &Vector6<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    let ph = so3::hat(&phi(xi));
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&ph);
    m.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&so3::hat(&rho(xi)));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&ph);
    m
}

/// The 6x6 left Jacobian of SE(3), such that
/// `exp((xi + d)^) ~ exp((J_l(xi) d)^) exp(xi^)`.
pub fn left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
    let p = phi(xi);
    let j = so3::left_jacobian(&p);
    let q = left_jacobian_q(&rho(xi), &p);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&q);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
    m
}

/// Inverse of [`left_jacobian`]: `[[J^-1, -J^-1 Q J^-1], [0, J^-1]]`.
pub fn left_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
    let p = phi(xi);
    let ji = so3::left_jacobian_inv(&p);
    let q = left_jacobian_q(&rho(xi), &p);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-ji * q * ji));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&ji);
    m
}

/// The `Q(rho, phi)` block of the SE(3) left Jacobian (Barfoot, eq. 7.86).
fn left_jacobian_q(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let t = t2.sqrt();
    let px = so3::hat(phi);
    let rx = so3::hat(rho);
    let (c1, c2, c3) = if t < 1e-3 {
        // Series of the three coefficients around t = 0.
        (
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
            1.0 / 24.0 - t2 / 720.0 + t2 * t2 / 40320.0,
            1.0 / 120.0 - t2 / 2520.0 + t2 * t2 / 120960.0,
        )
    } else {
        let (s, c) = t.sin_cos();
        let t3 = t2 * t;
        let t4 = t2 * t2;
        let t5 = t4 * t;
        (
            (t - s) / t3,
            (t2 + 2.0 * c - 2.0) / (2.0 * t4),
            (2.0 * t - 3.0 * s + t * c) / (2.0 * t5),
        )
    };
    rx * 0.5
        + (px * rx + rx * px + px * rx * px) * c1
        + (px * px * rx + rx * px * px - px * rx * px * 3.0) * c2
        + (px * rx * px * px + px * px * rx * px) * c3
}
