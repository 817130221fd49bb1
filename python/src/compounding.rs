//! `propagate` and `compound`: the SE(3) covariance compounding of
//! `uvo propagate` (`shared/spec/uvo-math.md`, "Compounding two uncertain
//! poses"), on float64 arrays. CPU, f64: no GPU and no GIL needed beyond the
//! array reads.

use crate::arrays::{self, value_error};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use uvo::lie::compound::{first_overflow, Order};
use uvo::lie::covariance_file::Definiteness;

fn order_of(order: u32) -> PyResult<Order> {
    Order::from_number(order)
        .ok_or_else(|| value_error("order", format!("must be 2 or 4, not {order}")))
}

/// Covariances of N global poses from the covariances of the N-1 steps.
///
/// Args:
///     poses: ``(N, 4, 4)`` or ``(N, 3, 4)`` float64, the global poses ``P_i``
///         (camera-to-world of frame 0, KITTI's convention).
///     covariances: ``(N-1, 6, 6)`` float64 (or ``(N-1, 6)`` diagonals): row
///         ``i-1`` is the covariance of the step ``T_i = P_{i-1}^-1 P_i``.
///     order: 4 (the 4th-order compounding) or 2 (its first two terms).
///
/// Returns:
///     ``(N, 6, 6)`` float64: the covariance of each ``P_i``; ``P_0`` is taken
///     as certain, so the first is zero.
///
/// Covariances are of LEFT perturbations, tangent order ``[rho; phi]``
/// (translation first): ``T = exp(eps^) Tbar``, ``eps ~ N(0, S)``. The same
/// figures as ``uvo propagate --poses P --cov C --order K``.
///
/// Raises:
///     ValueError: an argument of the wrong dtype, shape or value (naming it),
///         or variances so large that the compounding overflows float64.
#[pyfunction]
#[pyo3(signature = (poses, covariances, order=4))]
pub fn propagate<'py>(
    py: Python<'py>,
    poses: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    order: u32,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let order = order_of(order)?;
    let global = arrays::poses(poses, "poses")?;
    if global.is_empty() {
        return Err(value_error("poses", "needs at least one pose"));
    }
    let steps = arrays::covariances(
        covariances,
        "covariances",
        Some(global.len() - 1),
        Definiteness::SemiDefinite,
    )?;
    let out = uvo::lie::compound::propagate(&global, &steps, order);
    if let Some(k) = first_overflow(&out) {
        return Err(value_error(
            "covariances",
            format!("the compounded covariance overflows f64 at frame {k} (after step {k}, row {} of covariances): its variances are too large to propagate", k.saturating_sub(1)),
        ));
    }
    arrays::matrices6(py, &out)
}

/// Covariance of the product ``T1 T2`` of two independent uncertain poses.
///
/// Args:
///     covariance1: ``(6, 6)`` float64, covariance of ``T1 = exp(e1^) T1bar``.
///     covariance2: ``(6, 6)`` float64, covariance of ``T2 = exp(e2^) T2bar``.
///     pose1: ``(4, 4)`` or ``(3, 4)`` float64, the mean ``T1bar`` (its adjoint
///         moves ``covariance2`` into ``T1``'s frame).
///     order: 4 or 2.
///
/// Returns:
///     ``(6, 6)`` float64: the covariance of ``e`` in
///     ``T1 T2 = exp(e^) T1bar T2bar``.
///
/// LEFT perturbations, tangent order ``[rho; phi]``. ``propagate`` folds this
/// along a trajectory.
#[pyfunction]
#[pyo3(signature = (covariance1, covariance2, pose1, order=4))]
pub fn compound<'py>(
    py: Python<'py>,
    covariance1: &Bound<'py, PyAny>,
    covariance2: &Bound<'py, PyAny>,
    pose1: &Bound<'py, PyAny>,
    order: u32,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let order = order_of(order)?;
    let s1 = arrays::covariance(covariance1, "covariance1")?;
    let s2 = arrays::covariance(covariance2, "covariance2")?;
    let t1 = arrays::pose(pose1, "pose1")?;
    let out = uvo::lie::compound::compound(&s1, &s2, &t1, order);
    if first_overflow(std::slice::from_ref(&out)).is_some() {
        return Err(value_error(
            "covariance2",
            "the compounded covariance overflows f64: the variances are too large",
        ));
    }
    arrays::matrix6(py, &out)
}
