# Type stubs of the extension module uvo._native (the Rust half of the
# package); the docstrings are the extension's own (help(uvo.propagate)).
import os
from typing import Any, Literal, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]
Float = Union[npt.NDArray[np.float32], npt.NDArray[np.float64]]

class OdometryStep:
    """One step of ``Odometry.step``: float64 arrays; covariances of LEFT
    perturbations, tangent order ``[rho; phi]``."""

    @property
    def relative(self) -> F64:
        """(4, 4): T_i = P_{i-1}^-1 P_i, the motion since the previous frame."""
    @property
    def covariance(self) -> F64:
        """(6, 6): its covariance."""
    @property
    def global_pose(self) -> F64:
        """(4, 4): P_i, in the frame of the first frame."""
    @property
    def global_covariance(self) -> F64:
        """(6, 6): its covariance, compounded to 4th order."""

class Odometry:
    """Streaming visual odometry on the GPU (see help(uvo.Odometry))."""

    def __init__(
        self, checkpoint: Union[str, os.PathLike[str]], adapter: Optional[str] = None
    ) -> None: ...
    def step(self, frame: npt.NDArray[np.uint8]) -> Optional[OdometryStep]:
        """(H, W, 3) uint8 RGB at the network's size; None for the first frame."""
    def reset(self) -> None:
        """The next frame is a first frame; state, pose and covariance reset."""
    @property
    def config(self) -> dict[str, Any]:
        """The network's configuration (image_height, image_width, ...)."""
    @property
    def global_pose(self) -> F64:
        """(4, 4): the latest frame's pose."""
    @property
    def global_covariance(self) -> F64:
        """(6, 6): its covariance."""

class Loss:
    """What ``uvo.loss`` returns."""

    @property
    def loss(self) -> float: ...
    @property
    def l_inc(self) -> float: ...
    @property
    def l_comp(self) -> float: ...
    @property
    def gradient(self) -> F32:
        """dL / d outputs, (B, L, 12) float32."""
    @property
    def non_positive_definite(self) -> int: ...
    @property
    def failed(self) -> int: ...

def propagate(poses: F64, covariances: F64, order: Literal[2, 4] = 4) -> F64:
    """(N, 6, 6) covariances of N global poses from the N-1 steps' ones."""

def compound(
    covariance1: F64, covariance2: F64, pose1: F64, order: Literal[2, 4] = 4
) -> F64:
    """(6, 6) covariance of T1 T2 given those of T1 = exp(e1^) pose1 and T2."""

def loss(
    kind: Literal["uvo", "nll", "mse", "mse-composed"],
    outputs: Float,
    gt_relative: Float,
    window: int = 5,
) -> Loss:
    """A training loss and its gradient by the GPU kernels."""

def kitti_metric(gt: F64, est: F64) -> dict[str, Any]:
    """segments, t_rel_pct, r_deg_per_100m, per_length (the KITTI devkit's)."""

def ate(gt: F64, est: F64, align: Literal["none", "se3", "sim3"] = "se3") -> float:
    """RMSE (m) of positions after the alignment."""

def calibration(
    gt: F64,
    est: F64,
    covariances: F64,
    fixed_interval_from: Optional[Tuple[F64, F64]] = None,
) -> dict[str, Any]:
    """The calibration object of ``uvo eval --json``."""

def evaluate(
    gt: F64,
    est: F64,
    covariances: Optional[F64] = None,
    align: Literal["none", "se3", "sim3"] = "none",
    fixed_interval_from: Optional[Tuple[F64, F64]] = None,
    name: str = "00",
) -> dict[str, Any]:
    """The whole ``uvo eval --json`` object of one sequence."""

def adapter_info(adapter: Optional[str] = None) -> dict[str, Any]:
    """What ``uvo info --json`` reports of the adapter."""
