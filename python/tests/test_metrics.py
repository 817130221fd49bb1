"""uvo.kitti_metric, uvo.ate, uvo.calibration and uvo.evaluate against
`uvo eval --json` on the same poses: the same code, so the same floats."""

import json

import numpy as np
import pytest

import uvo
from support import perturbed, random_covariances, trajectory, write_covariances, write_poses


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A 250-frame sequence (about 370 m: segments of 100-300 m), its
    estimate, per-step covariances, and a validation pair."""
    rng = np.random.default_rng(5)
    d = tmp_path_factory.mktemp("eval")
    gt = trajectory(rng, 250)
    est = perturbed(rng, gt)
    covs = random_covariances(rng, 249, scale=4e-4)
    val_gt = trajectory(rng, 80)
    val_est = perturbed(rng, val_gt)
    for name, poses in (("gt", gt), ("est", est), ("val_gt", val_gt), ("val_est", val_est)):
        write_poses(d / f"{name}.txt", poses)
    write_covariances(d / "cov.txt", covs)
    return d, gt, est, covs, val_gt, val_est


def cli_eval(uvo_cli, d, *extra):
    return json.loads(uvo_cli("eval", "--gt", d / "gt.txt", "--est", d / "est.txt", "--json", *extra))


def test_kitti_metric_equals_the_cli(files, uvo_cli):
    d, gt, est, *_ = files
    seq = cli_eval(uvo_cli, d)["sequences"][0]
    got = uvo.kitti_metric(gt, est)
    assert got["segments"] == seq["segments"] > 0
    assert got["t_rel_pct"] == seq["t_rel_pct"] > 0
    assert got["r_deg_per_100m"] == seq["r_deg_per_100m"] > 0
    assert got["per_length"] == seq["per_length"]


@pytest.mark.parametrize("align", ["none", "se3", "sim3"])
def test_ate_equals_the_cli(files, uvo_cli, align):
    d, gt, est, *_ = files
    seq = cli_eval(uvo_cli, d, "--align", align)["sequences"][0]
    assert uvo.ate(gt, est, align=align) == seq["ate_rmse_m"]


def test_ate_aligns_by_default():
    rng = np.random.default_rng(2)
    gt = trajectory(rng, 40)
    shift = np.eye(4)
    shift[:3, 3] = [3.0, -1.0, 2.0]
    est = np.array([shift @ p for p in gt])
    assert uvo.ate(gt, est) < 1e-9
    assert uvo.ate(gt, est, align="none") == pytest.approx(np.linalg.norm([3.0, -1.0, 2.0]))


def test_calibration_equals_the_cli(files, uvo_cli):
    d, gt, est, covs, val_gt, val_est = files
    cli = cli_eval(uvo_cli, d, "--cov", d / "cov.txt")["sequences"][0]["calibration"]
    got = uvo.calibration(gt, est, covs)
    assert got == cli
    assert got["steps"] == 249 and "fixed" not in got["table"][0]
    fixed_cli = cli_eval(uvo_cli, d, "--cov", d / "cov.txt", "--fixed-interval-from",
                         d / "val_est.txt", d / "val_gt.txt")["sequences"][0]["calibration"]
    fixed = uvo.calibration(gt, est, covs, fixed_interval_from=(val_gt, val_est))
    assert fixed == fixed_cli
    assert len(fixed["table"][0]["fixed"]) == 6


def test_evaluate_is_the_whole_cli_object(files, uvo_cli):
    d, gt, est, covs, *_ = files
    cli = cli_eval(uvo_cli, d, "--cov", d / "cov.txt", "--align", "se3")
    got = uvo.evaluate(gt, est, covs, align="se3", name="gt")
    assert got == cli
