//! The figures of `uvo eval --json` from arrays: each function builds the
//! same checked sequence `uvo eval` builds from files and runs the same
//! `uvo::eval::evaluate`, then hands back its part of the JSON object.

use crate::arrays::{self, value_error};
use crate::{errors, json};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use uvo::eval::ate::Alignment;
use uvo::eval::calibration::{step_residuals, FixedInterval};
use uvo::eval::evaluate::{evaluate as evaluate_all, SequenceFigures};
use uvo::eval::figures_json::figures_json;
use uvo::eval::inputs::SequenceInput;
use uvo::lie::covariance_file::Definiteness;

fn alignment_of(align: &str) -> PyResult<Alignment> {
    match align {
        "none" => Ok(Alignment::None),
        "se3" => Ok(Alignment::Se3),
        "sim3" => Ok(Alignment::Sim3),
        other => Err(value_error(
            "align",
            format!("must be one of none, se3, sim3, not {other:?}"),
        )),
    }
}

/// A ground-truth / estimate pair, checked as `uvo eval` checks its files.
fn sequence(
    name: &str,
    gt: &Bound<'_, PyAny>,
    est: &Bound<'_, PyAny>,
    covariances: Option<&Bound<'_, PyAny>>,
) -> PyResult<SequenceInput> {
    let gt = arrays::poses(gt, "gt")?;
    let est = arrays::poses(est, "est")?;
    if gt.len() != est.len() {
        return Err(value_error(
            "est",
            format!("{} poses, but gt has {}", est.len(), gt.len()),
        ));
    }
    if gt.len() < 2 {
        return Err(value_error(
            "gt",
            format!("needs at least 2 poses, found {}", gt.len()),
        ));
    }
    let step_cov = covariances
        .map(|c| arrays::covariances(c, "covariances", Some(gt.len() - 1), Definiteness::Definite))
        .transpose()?;
    Ok(SequenceInput {
        name: name.to_string(),
        gt_path: PathBuf::from("gt"),
        est_path: PathBuf::from("est"),
        gt,
        est,
        step_cov,
        global_cov: None,
        // Arrays carry no writer's manifest: windows as independent steps.
        lag_correlation: Vec::new(),
    })
}

/// The interval of `--fixed-interval-from`, from a `(gt, est)` pair.
fn fixed_interval(pair: &Bound<'_, PyAny>) -> PyResult<FixedInterval> {
    let (gt, est): (Bound<'_, PyAny>, Bound<'_, PyAny>) = pair.extract().map_err(|_| {
        value_error(
            "fixed_interval_from",
            "expected a pair (validation gt, validation est) of pose arrays",
        )
    })?;
    let v = sequence("validation", &gt, &est, None)?;
    Ok(FixedInterval::fit(&step_residuals(&v.gt, &v.est)))
}

fn figures(
    input: SequenceInput,
    alignment: Alignment,
    fixed: Option<FixedInterval>,
) -> PyResult<SequenceFigures> {
    let mut e = evaluate_all(&[input], alignment, fixed.as_ref()).map_err(errors::value)?;
    Ok(e.figures.sequences.remove(0))
}

/// The KITTI odometry benchmark's metric, as its development kit computes it.
///
/// Args:
///     gt: ``(N, 4, 4)`` or ``(N, 3, 4)`` float64 ground-truth global poses.
///     est: the estimate, same shape.
///
/// Returns:
///     dict: ``segments``, ``t_rel_pct`` (translation error, %),
///     ``r_deg_per_100m`` (rotation error, deg per 100 m) and
///     ``per_length`` (the same per segment length, 100..800 m): the
///     figures of ``uvo eval --json`` for this sequence (``None`` where
///     there is no segment of that length, never 0.0).
#[pyfunction]
pub fn kitti_metric<'py>(
    py: Python<'py>,
    gt: &Bound<'py, PyAny>,
    est: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let e = evaluate_all(
        &[sequence("sequence", gt, est, None)?],
        Alignment::None,
        None,
    )
    .map_err(errors::value)?;
    // As `--json` prints them: a figure over no segment is None, not 0.0.
    let v = figures_json(&e.figures).map_err(errors::value)?;
    let seq = &v["sequences"][0];
    let out = PyDict::new(py);
    for key in ["segments", "t_rel_pct", "r_deg_per_100m", "per_length"] {
        out.set_item(key, json::to_python(py, &seq[key])?)?;
    }
    Ok(out)
}

/// Absolute trajectory error: RMSE (m) of positions after an alignment.
///
/// Args:
///     gt, est: ``(N, 4, 4)`` or ``(N, 3, 4)`` float64 global poses.
///     align: ``"se3"`` (rotation and translation, Umeyama), ``"sim3"``
///         (with scale) or ``"none"``.
///
/// Returns:
///     float: ``ate_rmse_m`` of ``uvo eval --align ALIGN --json``.
#[pyfunction]
#[pyo3(signature = (gt, est, align="se3"))]
pub fn ate(gt: &Bound<'_, PyAny>, est: &Bound<'_, PyAny>, align: &str) -> PyResult<f64> {
    let alignment = alignment_of(align)?;
    let f = figures(sequence("sequence", gt, est, None)?, alignment, None)?;
    Ok(f.ate_rmse_m)
}

/// Calibration of per-step covariances against the true per-step errors.
///
/// Args:
///     gt, est: ``(N, 4, 4)`` or ``(N, 3, 4)`` float64 global poses.
///     covariances: ``(N-1, 6, 6)`` float64 (or ``(N-1, 6)`` diagonals),
///         positive definite: the covariance of step ``T_i = P_{i-1}^-1 P_i``
///         of the estimate, LEFT perturbation, ``[rho; phi]``. The error of
///         a step is ``log(That_i Tgt_i^-1)``.
///     fixed_interval_from: optional ``(val_gt, val_est)``: a validation
///         pair on which a fixed per-axis interval is fitted for comparison
///         (``uvo eval --fixed-interval-from VAL_EST VAL_GT``).
///
/// Returns:
///     dict: the ``calibration`` object of ``uvo eval --json``: ``steps``,
///     ``axes``, ``table`` (out-of-range shares and widths at 1, 2, 3
///     sigma), ``coverage`` (the whole curve) and ``gaussian_nll``.
#[pyfunction]
#[pyo3(signature = (gt, est, covariances, fixed_interval_from=None))]
pub fn calibration<'py>(
    py: Python<'py>,
    gt: &Bound<'py, PyAny>,
    est: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    fixed_interval_from: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let fixed = fixed_interval_from.map(fixed_interval).transpose()?;
    let input = sequence("sequence", gt, est, Some(covariances))?;
    let f = figures(input, Alignment::None, fixed)?;
    json::to_python(py, &f.calibration)
}

/// Everything ``uvo eval --json`` reports of one sequence, as its dict.
///
/// Args:
///     gt, est: ``(N, 4, 4)`` or ``(N, 3, 4)`` float64 global poses.
///     covariances: optional per-step covariances (as for ``calibration``).
///     align: the alignment before the ATE (``"none"``, as the CLI's default).
///     fixed_interval_from: optional ``(val_gt, val_est)``.
///     name: the sequence's name in the result (the CLI uses the file stem).
///
/// Returns:
///     dict: ``sequences`` (one), ``pooled`` and ``mean_of_sequences``.
#[pyfunction]
#[pyo3(signature = (gt, est, covariances=None, align="none", fixed_interval_from=None, name="00"))]
pub fn evaluate<'py>(
    py: Python<'py>,
    gt: &Bound<'py, PyAny>,
    est: &Bound<'py, PyAny>,
    covariances: Option<&Bound<'py, PyAny>>,
    align: &str,
    fixed_interval_from: Option<&Bound<'py, PyAny>>,
    name: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let alignment = alignment_of(align)?;
    let fixed = fixed_interval_from.map(fixed_interval).transpose()?;
    let input = sequence(name, gt, est, covariances)?;
    let e = evaluate_all(&[input], alignment, fixed.as_ref()).map_err(errors::value)?;
    json::to_python(py, &figures_json(&e.figures).map_err(errors::value)?)
}
