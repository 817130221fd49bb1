"""uvo.propagate and uvo.compound against `uvo propagate` on the same files."""

import numpy as np
import pytest

import uvo
from support import random_covariances, read_covariances, trajectory, write_covariances, write_poses


@pytest.fixture(scope="module")
def chain():
    rng = np.random.default_rng(11)
    poses = trajectory(rng, 30)
    return poses, random_covariances(rng, 29)


@pytest.mark.parametrize("order", [2, 4])
def test_propagate_equals_the_cli(chain, order, tmp_path, uvo_cli):
    poses, covs = chain
    write_poses(tmp_path / "poses.txt", poses)
    write_covariances(tmp_path / "cov.txt", covs)
    uvo_cli("propagate", "--poses", tmp_path / "poses.txt", "--cov", tmp_path / "cov.txt",
            "--order", order, "--out", tmp_path / "global.txt")
    cli = read_covariances(tmp_path / "global.txt")
    got = uvo.propagate(poses, covs, order=order)
    assert got.shape == (30, 6, 6) and got.dtype == np.float64
    assert not got[0].any()
    # The CLI prints 10 significant digits ({:.9e}): each entry agrees to
    # half a unit of the 10th digit.
    np.testing.assert_allclose(got, cli, rtol=6e-10, atol=0)
    # The uncertainty grows along the chain.
    assert np.trace(got[-1]) > np.trace(got[1]) > 0


def test_orders_differ_and_compound_is_one_step_of_propagate(chain):
    poses, covs = chain
    # Large rotation uncertainty makes the 4th-order terms matter.
    big = covs * 300
    g4 = uvo.propagate(poses[:3], big[:2], order=4)
    g2 = uvo.propagate(poses[:3], big[:2], order=2)
    assert np.abs(g4[2] - g2[2]).max() > 1e-6 * np.abs(g4[2]).max()
    # P_2's covariance is the compounding of step 1's and step 2's about P_1
    # (P_0 is the identity and certain, so P_1's covariance is step 1's).
    for order, g in ((4, g4), (2, g2)):
        c = uvo.compound(big[0], big[1], poses[1], order=order)
        np.testing.assert_allclose(c, g[2], rtol=1e-12, atol=0)


def test_compound_accepts_diagonals_and_a_3x4_pose(chain):
    poses, covs = chain
    d1, d2 = np.diag(covs[0]).copy(), np.diag(covs[1]).copy()
    full = uvo.compound(np.diag(d1), np.diag(d2), poses[5])
    np.testing.assert_array_equal(uvo.compound(d1, d2, poses[5][:3]), full)
