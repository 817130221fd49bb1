"""Shared helpers of the package's tests: random trajectories and
covariances, and the text files the `uvo` command line reads and writes."""

from pathlib import Path

import numpy as np

# The repository's root (python/tests/ is two folders below it).
REPO = Path(__file__).resolve().parents[2]


def rotation(axis_angle):
    """Rodrigues: the rotation matrix of an axis-angle vector."""
    a = np.asarray(axis_angle, dtype=np.float64)
    t = np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    if t < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(t) / t * k + (1 - np.cos(t)) / t**2 * (k @ k)


def pose(axis_angle, t):
    p = np.eye(4)
    p[:3, :3] = rotation(axis_angle)
    p[:3, 3] = t
    return p


def trajectory(rng, frames, step_m=1.5):
    """A car-like path: forward along z with some yaw and noise, (N, 4, 4)."""
    poses = [np.eye(4)]
    for _ in range(frames - 1):
        step = pose(
            rng.normal(0, [0.005, 0.03, 0.005]), [rng.normal(0, 0.05), 0, step_m]
        )
        poses.append(poses[-1] @ step)
    return np.array(poses)


def perturbed(rng, gt, sigma_t=0.02, sigma_r=0.002):
    """An estimate: the ground truth's steps with noise on each, re-chained."""
    est = [gt[0].copy()]
    for a, b in zip(gt[:-1], gt[1:]):
        step = np.linalg.inv(a) @ b
        noise = pose(rng.normal(0, sigma_r, 3), rng.normal(0, sigma_t, 3))
        est.append(est[-1] @ noise @ step)
    return np.array(est)


def random_covariances(rng, n, scale=1e-3):
    """n positive definite 6x6 matrices with correlations."""
    out = []
    for _ in range(n):
        a = rng.normal(0, 1, (6, 6))
        out.append(scale * (a @ a.T / 6 + 0.1 * np.eye(6)))
    return np.array(out)


def write_poses(path, poses):
    """A KITTI pose file, every digit kept (the CLI reads the same f64s)."""
    with open(path, "w") as f:
        for p in poses:
            f.write(" ".join(f"{v:.17g}" for v in p[:3, :4].reshape(-1)) + "\n")


def write_covariances(path, covs):
    """21 numbers a line: the upper triangle, row-major, every digit kept."""
    iu = np.triu_indices(6)
    with open(path, "w") as f:
        for c in covs:
            f.write(" ".join(f"{v:.17g}" for v in c[iu]) + "\n")


def read_covariances(path):
    iu = np.triu_indices(6)
    out = []
    for line in Path(path).read_text().splitlines():
        m = np.zeros((6, 6))
        m[iu] = [float(v) for v in line.split()]
        out.append(m + np.triu(m, 1).T)
    return np.array(out)
