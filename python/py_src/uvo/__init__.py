"""uvo: deep visual odometry with calibrated uncertainty, on the GPU (wgpu).

The Rust engine's streaming odometry, SE(3) covariance compounding, training
losses and metrics, on numpy arrays (float64 for geometry).

Conventions (``shared/spec/uvo-math.md`` of the repository): a tangent vector
is ``xi = [rho; phi]`` (translation first, rotation second); uncertainty is a
LEFT perturbation, ``T = exp(eps^) Tbar`` with ``eps ~ N(0, Sigma)``; the
relative pose of step ``i`` is ``T_i = P_{i-1}^-1 P_i`` with ``P_i`` the
camera-to-world pose of frame ``i`` in the frame of frame 0 (KITTI's).

Errors raise ``ValueError`` for arguments uvo refuses (naming the argument),
``OSError`` / ``FileNotFoundError`` for files it cannot read and
``RuntimeError`` when the GPU fails.
"""

from ._native import (
    Loss,
    Odometry,
    OdometryStep,
    __version__,
    adapter_info,
    ate,
    calibration,
    compound,
    evaluate,
    kitti_metric,
    loss,
    propagate,
)

__all__ = [
    "Loss",
    "Odometry",
    "OdometryStep",
    "__version__",
    "adapter_info",
    "ate",
    "calibration",
    "compound",
    "evaluate",
    "kitti_metric",
    "loss",
    "propagate",
]
