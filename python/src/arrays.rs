//! numpy arrays in and out. Every argument is checked here, before any
//! work, and a bad one raises `ValueError` naming the argument: the dtype
//! (no silent casts: a float32 pose array or an int frame is a caller's slip
//! worth hearing about), the shape, non-finite entries, and the checks
//! uvo's own files pass (rotations, positions, definiteness).

use nalgebra::{Matrix3, Matrix6, Vector3};
use numpy::ndarray::ArrayViewD;
use numpy::prelude::*;
use numpy::{Element, PyArray1, PyArrayDyn, PyUntypedArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use uvo::lie::covariance_file::{definiteness_problem, Definiteness};
use uvo::lie::pose_file::{pose_problem, PoseProblem, MAX_COORDINATE_M, ORTHONORMAL_TOLERANCE};
use uvo::lie::Pose;

/// How far a covariance may be from symmetric, relative to its largest entry
/// (rounding of a product `A S A^T` stays far below).
const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// How far the last row of a 4x4 pose may be from `[0, 0, 0, 1]`.
const HOMOGENEOUS_ROW_TOLERANCE: f64 = 1e-9;

pub fn value_error(name: &str, what: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{name}: {what}"))
}

fn shape_text(shape: &[usize]) -> String {
    let inner: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    match inner.len() {
        1 => format!("({},)", inner[0]),
        _ => format!("({})", inner.join(", ")),
    }
}

/// `obj` as a numpy array of `T`, whatever its layout; anything else
/// (a list, another dtype) is refused naming `name` and `expected`.
pub fn typed<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    expected: &str,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let Ok(untyped) = obj.cast::<PyUntypedArray>() else {
        let type_name = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        return Err(value_error(
            name,
            format!("expected a numpy array of {expected}, got {type_name}"),
        ));
    };
    let dtype = untyped.dtype();
    if !dtype.is_equiv_to(&numpy::dtype::<T>(obj.py())) {
        return Err(value_error(
            name,
            format!("expected a numpy array of {expected}, got dtype {dtype}"),
        ));
    }
    Ok(untyped
        .cast::<PyArrayDyn<T>>()
        .expect("dtype checked")
        .clone())
}

/// A float64 array of one of the `shapes` (`None` = any size on that
/// axis), every entry finite; its values, row-major, and its shape.
pub fn f64_values(
    obj: &Bound<'_, PyAny>,
    name: &str,
    shapes: &[&[Option<usize>]],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    finite_values(&typed::<f64>(obj, name, "float64")?, name, shapes)
}

/// The same for arrays of float32 or float64 (inputs of the float32 GPU
/// kernels, where a float64 array loses nothing it would keep elsewhere).
pub fn float_values(
    obj: &Bound<'_, PyAny>,
    name: &str,
    shapes: &[&[Option<usize>]],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    match typed::<f32>(obj, name, "float32 or float64") {
        Ok(a) => finite_values(&a, name, shapes),
        Err(_) => finite_values(
            &typed::<f64>(obj, name, "float32 or float64")?,
            name,
            shapes,
        ),
    }
}

fn finite_values<T: Element + Copy + Into<f64>>(
    array: &Bound<'_, PyArrayDyn<T>>,
    name: &str,
    shapes: &[&[Option<usize>]],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let shape = array.shape().to_vec();
    check_shape(name, &shape, shapes)?;
    let readonly = array.readonly();
    let view: ArrayViewD<'_, T> = readonly.as_array();
    let values: Vec<f64> = view.iter().map(|&v| v.into()).collect();
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(value_error(
            name,
            format!("entry {i} (row-major) is not finite ({v})"),
        ));
    }
    Ok((values, shape))
}

fn check_shape(name: &str, shape: &[usize], shapes: &[&[Option<usize>]]) -> PyResult<()> {
    let fits = |want: &[Option<usize>]| {
        want.len() == shape.len()
            && want
                .iter()
                .zip(shape)
                .all(|(w, s)| w.is_none_or(|w| w == *s))
    };
    if shapes.iter().any(|w| fits(w)) {
        return Ok(());
    }
    let wanted: Vec<String> = shapes
        .iter()
        .map(|w| {
            let dims: Vec<String> = w
                .iter()
                .map(|d| d.map_or("N".to_string(), |d| d.to_string()))
                .collect();
            format!("({})", dims.join(", "))
        })
        .collect();
    Err(value_error(
        name,
        format!(
            "expected shape {}, got {}",
            wanted.join(" or "),
            shape_text(shape)
        ),
    ))
}

/// A pose checked as a pose file line is checked.
fn checked_pose(name: &str, index: Option<usize>, v: &[f64], rows: usize) -> PyResult<Pose> {
    let at = match index {
        Some(i) => format!("{name}[{i}]"),
        None => name.to_string(),
    };
    if rows == 4 {
        let last = [v[12], v[13], v[14], v[15] - 1.0];
        if last.iter().any(|x| x.abs() > HOMOGENEOUS_ROW_TOLERANCE) {
            return Err(value_error(
                &at,
                format!(
                    "the last row of a 4x4 pose must be [0, 0, 0, 1], got [{}, {}, {}, {}]",
                    v[12], v[13], v[14], v[15]
                ),
            ));
        }
    }
    let r = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let pose = Pose::new(r, Vector3::new(v[3], v[7], v[11]));
    match pose_problem(&pose) {
        None => Ok(pose),
        Some(PoseProblem::NotARotation(err)) => Err(value_error(
            &at,
            format!("rotation block is not a rotation (orthonormality error {err:.3e} > {ORTHONORMAL_TOLERANCE:.0e})"),
        )),
        Some(PoseProblem::TooFar { axis, value }) => Err(value_error(
            &at,
            format!("position {axis} ({value} m) lies beyond {MAX_COORDINATE_M:.0e} m of the origin (a unit slip?)"),
        )),
    }
}

/// N poses, `(N, 4, 4)` or `(N, 3, 4)` (KITTI's `[R | t]` rows), float64.
pub fn poses(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Pose>> {
    let (v, shape) = f64_values(
        obj,
        name,
        &[&[None, Some(4), Some(4)], &[None, Some(3), Some(4)]],
    )?;
    let per = shape[1] * 4;
    v.chunks_exact(per)
        .enumerate()
        .map(|(i, c)| checked_pose(name, Some(i), c, shape[1]))
        .collect()
}

/// One pose, `(4, 4)` or `(3, 4)`, float64.
pub fn pose(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Pose> {
    let (v, shape) = f64_values(obj, name, &[&[Some(4), Some(4)], &[Some(3), Some(4)]])?;
    checked_pose(name, None, &v, shape[0])
}

fn checked_covariance(at: &str, v: &[f64], need: Definiteness) -> PyResult<Matrix6<f64>> {
    let m = if v.len() == 6 {
        Matrix6::from_diagonal(&nalgebra::Vector6::from_column_slice(v))
    } else {
        Matrix6::from_row_slice(v)
    };
    let scale = m.abs().max();
    let asymmetry = (m - m.transpose()).abs().max();
    if asymmetry > SYMMETRY_TOLERANCE * scale {
        return Err(value_error(
            at,
            format!("covariance is not symmetric (largest |S - S^T| entry {asymmetry:.3e}, largest |S| entry {scale:.3e})"),
        ));
    }
    match definiteness_problem(&m, need) {
        None => Ok(m),
        Some(problem) => Err(value_error(at, problem)),
    }
}

/// Covariances `(M, 6, 6)`, or `(M, 6)` diagonals, float64, symmetric and
/// definite as `need` asks; `count` of them when given.
pub fn covariances(
    obj: &Bound<'_, PyAny>,
    name: &str,
    count: Option<usize>,
    need: Definiteness,
) -> PyResult<Vec<Matrix6<f64>>> {
    let (v, shape) = f64_values(obj, name, &[&[None, Some(6), Some(6)], &[None, Some(6)]])?;
    if let Some(n) = count.filter(|&n| n != shape[0]) {
        return Err(value_error(
            name,
            format!(
                "expected {n} covariances (one per step: frames - 1), got {}",
                shape[0]
            ),
        ));
    }
    let per = shape[1..].iter().product();
    v.chunks_exact(per)
        .enumerate()
        .map(|(i, c)| checked_covariance(&format!("{name}[{i}]"), c, need))
        .collect()
}

/// One covariance, `(6, 6)` or a `(6,)` diagonal.
pub fn covariance(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix6<f64>> {
    let (v, _) = f64_values(obj, name, &[&[Some(6), Some(6)], &[Some(6)]])?;
    checked_covariance(name, &v, Definiteness::SemiDefinite)
}

/// Row-major values as a numpy array of `shape`.
pub fn array_of<'py, T: Element>(
    py: Python<'py>,
    values: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    PyArray1::from_vec(py, values).reshape(shape.to_vec())
}

pub fn matrices6<'py>(
    py: Python<'py>,
    m: &[Matrix6<f64>],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let values = m
        .iter()
        .flat_map(|c| (0..6).flat_map(move |i| (0..6).map(move |j| c[(i, j)])))
        .collect();
    array_of(py, values, &[m.len(), 6, 6])
}

pub fn matrix6<'py>(py: Python<'py>, m: &Matrix6<f64>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = matrices6(py, std::slice::from_ref(m))?;
    a.reshape(vec![6, 6])
}

pub fn pose4<'py>(py: Python<'py>, p: &Pose) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let m = p.to_matrix();
    let values = (0..4)
        .flat_map(|i| (0..4).map(move |j| m[(i, j)]))
        .collect();
    array_of(py, values, &[4, 4])
}
