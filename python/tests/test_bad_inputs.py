"""Bad arguments raise ValueError naming the argument (and uvo's reason);
files that are not there raise FileNotFoundError; nothing panics."""

import numpy as np
import pytest

import uvo
from support import random_covariances, trajectory

RNG = np.random.default_rng(3)
POSES = trajectory(RNG, 12)
COVS = random_covariances(RNG, 11)


def raises(match, f, *args, **kwargs):
    with pytest.raises(ValueError, match=match):
        f(*args, **kwargs)


@pytest.mark.parametrize(
    "poses, covs, match",
    [
        (POSES.astype(np.float32), COVS, r"^poses: expected a numpy array of float64, got dtype float32"),
        (POSES.tolist(), COVS, r"^poses: expected a numpy array of float64, got list"),
        (POSES, COVS.astype(np.int64), r"^covariances: .*float64.*int64"),
        (POSES[:, :2], COVS, r"^poses: expected shape \(N, 4, 4\) or \(N, 3, 4\), got \(12, 2, 4\)"),
        (POSES, COVS[:5], r"^covariances: expected 11 covariances"),
        (POSES, COVS[:, :5], r"^covariances: expected shape"),
    ],
)
def test_propagate_refuses_dtype_and_shape(poses, covs, match):
    raises(match, uvo.propagate, poses, covs)


def test_non_finite_and_invalid_values_are_named():
    p = POSES.copy()
    p[3, 0, 3] = np.nan
    raises(r"^poses: entry 51 \(row-major\) is not finite \(NaN\)", uvo.propagate, p, COVS)
    c = COVS.copy()
    c[2, 1, 1] = np.inf
    raises(r"^covariances: entry .* is not finite \(inf\)", uvo.propagate, POSES, c)
    p = POSES.copy()
    p[4, :3, :3] *= 1.1
    raises(r"^poses\[4\]: rotation block is not a rotation", uvo.propagate, p, COVS)
    p = POSES.copy()
    p[2, 3, 0] = 0.5
    raises(r"^poses\[2\]: the last row of a 4x4 pose must be \[0, 0, 0, 1\]", uvo.propagate, p, COVS)
    c = COVS.copy()
    c[6, 0, 1] += 1.0
    raises(r"^covariances\[6\]: covariance is not symmetric", uvo.propagate, POSES, c)
    c = COVS.copy()
    c[1] = -c[1]
    raises(r"^covariances\[1\]: covariance is not positive semi-definite", uvo.propagate, POSES, c)
    raises(r"^order: must be 2 or 4, not 3", uvo.propagate, POSES, COVS, order=3)
    raises(r"^covariances: the compounded covariance overflows f64", uvo.propagate, POSES, COVS * 1e300)


def test_compound_names_its_arguments():
    raises(r"^covariance1: expected shape \(6, 6\) or \(6\)", uvo.compound, COVS[0][:5], COVS[1], POSES[1])
    raises(r"^covariance2: .*float64", uvo.compound, COVS[0], COVS[1].astype(np.float32), POSES[1])
    raises(r"^pose1: expected shape \(4, 4\) or \(3, 4\)", uvo.compound, COVS[0], COVS[1], POSES[:2])


def test_metrics_name_their_arguments():
    est = POSES.copy()
    raises(r"^est: 11 poses, but gt has 12", uvo.kitti_metric, POSES, est[:11])
    raises(r"^gt: .*float64.*int64", uvo.ate, POSES.astype(np.int64), est)
    raises(r"^align: must be one of none, se3, sim3", uvo.ate, POSES, est, align="sim2")
    raises(r"^covariances\[0\]: covariance is not positive definite", uvo.calibration, POSES, est, np.zeros((11, 6)))
    raises(r"^fixed_interval_from: expected a pair", uvo.calibration, POSES, est, COVS, fixed_interval_from=POSES)
    raises(r"^gt: needs at least 2 poses, found 1", uvo.kitti_metric, POSES[:1], est[:1])


def test_loss_names_its_arguments():
    out = np.zeros((1, 3, 12), dtype=np.float32)
    gt = np.tile(np.eye(4, dtype=np.float32), (1, 3, 1, 1))
    raises(r"^kind: must be one of uvo, nll, mse, mse-composed, not \"l2\"", uvo.loss, "l2", out, gt)
    raises(r"^outputs: expected a numpy array of float32 or float64, got dtype int32", uvo.loss, "mse", out.astype(np.int32), gt)
    raises(r"^outputs: expected shape \(N, N, 12\), got \(1, 3, 11\)", uvo.loss, "mse", out[..., :11], gt)
    raises(r"^gt_relative: expected shape \(1, 3, 4, 4\) to match", uvo.loss, "mse", out, gt[:, :2])
    bad = out.copy()
    bad[0, 1, 7] = np.nan
    raises(r"^outputs: entry 19 \(row-major\) is not finite", uvo.loss, "uvo", bad, gt)
    # The kernels' own limits, in uvo's words.
    raises(r"window 9 must be in 2\.\.=8", uvo.loss, "uvo", out, gt, window=9)
    raises(r"batch \(0\) and steps \(3\) must be at least 1", uvo.loss, "mse", out[:0], gt[:0])


def test_odometry_refuses_bad_frames_and_files(micro_checkpoint, tmp_path):
    with pytest.raises(FileNotFoundError, match="no-such.safetensors"):
        uvo.Odometry(tmp_path / "no-such.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="junk.safetensors"):
        uvo.Odometry(junk)
    with pytest.raises(ValueError, match="matches no adapter; available"):
        uvo.Odometry(micro_checkpoint, adapter="no adapter has this name")
    o = uvo.Odometry(micro_checkpoint)
    frame = np.zeros((24, 40, 3), dtype=np.uint8)
    raises(r"^frame: expected a numpy array of uint8 \(RGB\), got dtype float64", o.step, frame.astype(np.float64))
    raises(r"^frame: expected shape \(24, 40, 3\)", o.step, frame[:, :39])
    raises(r"^frame: expected shape \(24, 40, 3\)", o.step, frame[..., 0])
    raises(r"^frame: expected a numpy array of uint8 \(RGB\), got NoneType", o.step, None)
    # A refused frame changes nothing: the next good one is still the first.
    assert o.step(frame) is None
