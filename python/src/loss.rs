//! `loss`: one evaluation of a training loss and its gradient by the GPU
//! kernels training runs (what `uvo loss` computes from safetensors files).

use crate::arrays::{self, value_error};
use crate::{errors, gpu};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use uvo::graph::LossEvaluator;
use uvo::ops::uvo_loss::{LossConfig, LossKind, UvoLoss};

/// What ``uvo.loss`` returns.
#[pyclass(module = "uvo", name = "Loss", frozen)]
pub struct Loss {
    /// The loss ``L`` (float): ``l_inc + l_comp`` for ``uvo``.
    #[pyo3(get)]
    loss: f64,
    /// The per-step part ``L_inc`` (mean over batch and steps).
    #[pyo3(get)]
    l_inc: f64,
    /// The composed-window part ``L_comp`` (0 for ``mse`` and ``nll``).
    #[pyo3(get)]
    l_comp: f64,
    /// ``dL / d outputs``, float32, the shape of ``outputs``.
    #[pyo3(get)]
    gradient: Py<PyArrayDyn<f32>>,
    /// Composed windows whose covariance was not positive definite (jittered
    /// to factor, or failed).
    #[pyo3(get)]
    non_positive_definite: u32,
    /// Of those, the windows that could not be factored even jittered (their
    /// value is NaN and they give no gradient).
    #[pyo3(get)]
    failed: u32,
}

#[pymethods]
impl Loss {
    fn __repr__(&self) -> String {
        format!(
            "Loss(loss={}, l_inc={}, l_comp={}, non_positive_definite={}, failed={})",
            self.loss, self.l_inc, self.l_comp, self.non_positive_definite, self.failed
        )
    }
}

/// A training loss and its gradient, by the GPU kernels training runs.
///
/// Args:
///     kind: ``"uvo"`` (``L_inc + L_comp``, the paper's), ``"nll"``
///         (``L_inc``), ``"mse"`` (DeepVO's, rotation weight 100) or
///         ``"mse-composed"``.
///     outputs: ``(B, L, 12)`` float32 or float64, the network's outputs per
///         step: ``xi`` (6, the se(3) vector of the relative pose,
///         ``[rho; phi]``) then ``s`` (6, log-variances: the covariance is
///         ``diag(exp(s))``, of a LEFT perturbation).
///     gt_relative: ``(B, L, 4, 4)`` float32 or float64, the true relative
///         poses ``T_i = P_{i-1}^-1 P_i``.
///     window: the longest composed window ``W`` (windows of 2..W steps),
///         2 to 8.
///
/// Returns:
///     ``Loss``: ``loss``, ``l_inc``, ``l_comp``, ``gradient`` (float32,
///     ``(B, L, 12)``) and the count of windows that were not positive
///     definite. The kernels compute in float32 whatever the input dtype.
///
/// The same numbers as ``uvo loss --loss KIND --window W``; releases the GIL.
#[pyfunction]
#[pyo3(signature = (kind, outputs, gt_relative, window=5))]
pub fn loss(
    py: Python<'_>,
    kind: &str,
    outputs: &Bound<'_, PyAny>,
    gt_relative: &Bound<'_, PyAny>,
    window: usize,
) -> PyResult<Loss> {
    let Some(kind) = LossKind::parse(kind) else {
        return Err(value_error(
            "kind",
            format!("must be one of uvo, nll, mse, mse-composed, not {kind:?}"),
        ));
    };
    let (out, out_shape) = arrays::float_values(outputs, "outputs", &[&[None, None, Some(12)]])?;
    let (gt, gt_shape) = arrays::float_values(
        gt_relative,
        "gt_relative",
        &[&[None, None, Some(4), Some(4)]],
    )?;
    if gt_shape[..2] != out_shape[..2] {
        return Err(value_error(
            "gt_relative",
            format!(
                "expected shape ({}, {}, 4, 4) to match outputs' (B, L) = ({}, {}), got ({}, {}, 4, 4)",
                out_shape[0], out_shape[1], out_shape[0], out_shape[1], gt_shape[0], gt_shape[1]
            ),
        ));
    }
    let (batch, steps) = (out_shape[0], out_shape[1]);
    // The kernels' own checks (empty batch, window range) with their messages.
    let op = UvoLoss::new(LossConfig::new(kind, window), batch, steps).map_err(errors::value)?;
    let out32: Vec<f32> = out.iter().map(|&v| v as f32).collect();
    let gt32: Vec<f32> = gt.iter().map(|&v| v as f32).collect();
    let r = py
        .detach(|| -> anyhow::Result<_> {
            let gpu = gpu::device(None)?;
            LossEvaluator::new(&gpu, op)?.run(&out32, &gt32)
        })
        .map_err(errors::runtime)?;
    Ok(Loss {
        loss: r.loss.into(),
        l_inc: r.l_inc.into(),
        l_comp: r.l_comp.into(),
        gradient: arrays::array_of(py, r.grad, &out_shape)?.unbind(),
        non_positive_definite: r.nonpd,
        failed: r.failed,
    })
}
