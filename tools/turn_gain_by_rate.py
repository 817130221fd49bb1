#!/usr/bin/env python3
# How far a run's predicted turns go, by turn rate: for each bin of the true
# yaw rate |phi_y| (deg/step), the mean predicted yaw in the turn's direction
# over the mean true |yaw| (1: turns as far as the truth; under 1: too
# little), and the turn lost in each bin (the true |yaw| minus the predicted
# yaw in its direction, summed over the steps), from the committed predictions of a reproduction (docs/LEARNING.md,
# "Why test is harder than validation"). Also prints, per sequence of the
# ground truth, the yaw rate's mean, spread and 95th percentile.
#
#   python3 tools/turn_gain_by_rate.py REPRODUCTION_DIR SPLIT [RUN...]
#
# e.g. docs/reproduction-recipe2 test uvo-seed1 uvo-seed3; SPLIT is test
# (14-17), val (12-13), unseen (the unseen world, ground truth gt-unseen) or
# train (00-11: the truth alone, no runs).
# Yaw is the rotation about the camera's y axis (down), phi_y of the tangent
# [rho; phi]; rotation angles well under pi, as every step here. Numpy only.
import numpy as np, os, sys

BINS = [0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0]


def load_poses(path):
    a = np.loadtxt(path).reshape(-1, 3, 4)
    t = np.tile(np.eye(4), (len(a), 1, 1))
    t[:, :3, :] = a
    return t


def step_yaw_deg(poses):
    rel = np.linalg.inv(poses[:-1]) @ poses[1:]
    r = rel[:, :3, :3]
    angle = np.arccos(np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1, 1))
    k = np.where(angle < 1e-9, 0.5, angle / (2 * np.sin(np.maximum(angle, 1e-12))))
    return np.degrees((r[:, 0, 2] - r[:, 2, 0]) * k)


def main():
    if len(sys.argv) < 3 or (sys.argv[2] != "train" and len(sys.argv) < 4):
        sys.exit("usage: turn_gain_by_rate.py REPRODUCTION_DIR SPLIT [RUN...]")
    root, split, runs = sys.argv[1], sys.argv[2], sys.argv[3:]
    gt_dir = os.path.join(root, "gt-unseen" if split == "unseen" else "gt")
    if split == "train":
        names, runs = [f"{k:02d}" for k in range(12)], []
    else:
        first = os.path.join(root, "predictions", runs[0], split)
        names = sorted(f[:-4] for f in os.listdir(first) if f.endswith(".txt") and "_" not in f)
    truth = {n: step_yaw_deg(load_poses(os.path.join(gt_dir, n + ".txt"))) for n in names}
    print("sequence  mean  sd  p95|yaw|  (deg/step)")
    for n in names:
        y = truth[n]
        print(f"{n}  {y.mean():+.3f}  {y.std():.3f}  {np.percentile(np.abs(y), 95):.2f}")
    x = np.concatenate([truth[n] for n in names])
    print("bin |yaw| deg/step: steps, then predicted/true per run")
    header = "  ".join(f"{r:>16}" for r in runs)
    print(f"{'bin':>10} {'steps':>6}  {header}")
    predicted = {
        r: np.concatenate(
            [step_yaw_deg(load_poses(os.path.join(root, "predictions", r, split, n + ".txt"))) for n in names]
        )
        for r in runs
    }
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        m = (np.abs(x) >= lo) & (np.abs(x) < hi)
        if m.sum() == 0:
            continue
        cells = []
        for r in runs:
            y = predicted[r]
            cells.append(f"{np.mean(y[m] * np.sign(x[m])) / np.mean(np.abs(x[m])):16.2f}")
        print(f"{lo:4.2f}-{hi:<5.2f} {int(m.sum()):6d}  {'  '.join(cells)}")
    if runs:
        print("turn lost per bin (deg, summed over the steps: true |yaw| minus the predicted yaw in its direction)")
        for lo, hi in zip(BINS[:-1], BINS[1:]):
            m = (np.abs(x) >= lo) & (np.abs(x) < hi)
            if m.sum() == 0:
                continue
            cells = [f"{np.sum(np.abs(x[m]) - predicted[r][m] * np.sign(x[m])):16.1f}" for r in runs]
            print(f"{lo:4.2f}-{hi:<5.2f} {int(m.sum()):6d}  {'  '.join(cells)}")


if __name__ == "__main__":
    main()
