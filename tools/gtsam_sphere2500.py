#!/usr/bin/env python3
"""GTSAM and `uvo posegraph` side by side on sphere2500, in one run.

Both tools read the same g2o file, solve it with Levenberg-Marquardt (GTSAM:
readG2o + LevenbergMarquardtOptimizer with default parameters and a tight
prior on vertex 0; uvo: vertex 0 fixed), and both results are scored here with
the same code: the RMSE of positions after the best rigid alignment (Kabsch)
onto sphere2500_gt.txt. Times are wall-clock seconds of the solve alone
(after reading the file), the median of --repeats runs taken alternately.

Needs `pip install gtsam numpy` and a release build (`cargo build --release`).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def kitti_positions(path):
    rows = np.loadtxt(path, ndmin=2)
    if rows.shape[1] != 12:
        sys.exit(f"{path}: expected 12 numbers per line, found {rows.shape[1]}")
    return rows.reshape(-1, 3, 4)[:, :, 3]


def aligned_ate(estimate, truth):
    """RMSE after the rotation + translation that best maps estimate onto truth."""
    a = estimate - estimate.mean(axis=0)
    b = truth - truth.mean(axis=0)
    u, _, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = u @ np.diag([1.0, 1.0, d]) @ vt
    return float(np.sqrt(np.mean(np.sum((a @ r.T - b) ** 2, axis=1))))


def run_gtsam(g2o_path):
    import gtsam

    t0 = time.perf_counter()
    graph, initial = gtsam.readG2o(g2o_path, True)
    read_s = time.perf_counter() - t0
    prior = gtsam.noiseModel.Diagonal.Variances(np.full(6, 1e-6))
    graph.add(gtsam.PriorFactorPose3(0, initial.atPose3(0), prior))
    params = gtsam.LevenbergMarquardtParams()
    t0 = time.perf_counter()
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    result = optimizer.optimize()
    solve_s = time.perf_counter() - t0
    positions = np.array([result.atPose3(k).translation() for k in range(initial.size())])
    return {
        "initial_cost": graph.error(initial),
        "final_cost": graph.error(result),
        "iterations": optimizer.iterations(),
        "solve_s": solve_s,
        "read_s": read_s,
        "positions": positions,
    }


def run_uvo(uvo, g2o_path, extra):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "poses.txt")
        cmd = [uvo, "posegraph", "--in", g2o_path, "--out-poses", out, "--json", *extra]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall_s = time.perf_counter() - t0
        if proc.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
        report = json.loads(proc.stdout)
        return {
            "initial_cost": report["initial_cost"],
            "final_cost": report["final_cost"],
            "iterations": report["iterations"],
            "solve_s": report["time"],
            "read_s": report["read_seconds"],
            "process_s": wall_s,
            "positions": kitti_positions(out),
        }


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(root, "tests", "data", "posegraph"))
    ap.add_argument("--uvo", default=os.path.join(root, "target", "release", "uvo"))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    g2o_path = os.path.join(args.data, "sphere2500.g2o")
    truth = kitti_positions(os.path.join(args.data, "sphere2500_gt.txt"))
    if not os.path.exists(args.uvo):
        sys.exit(f"{args.uvo}: not found; run `cargo build --release` first")

    rows = {
        "GTSAM LM (readG2o)": lambda: run_gtsam(g2o_path),
        "uvo, --info-convention gtsam": lambda: run_uvo(args.uvo, g2o_path, ["--info-convention", "gtsam"]),
        "uvo, --info-convention gtsam --rel-tol 1e-5": lambda: run_uvo(
            args.uvo, g2o_path, ["--info-convention", "gtsam", "--rel-tol", "1e-5"]
        ),
        "uvo, --info-convention g2o (default)": lambda: run_uvo(args.uvo, g2o_path, []),
    }
    runs = {name: [] for name in rows}
    for _ in range(args.repeats):
        for name, fn in rows.items():
            runs[name].append(fn())

    from importlib.metadata import version

    print(f"sphere2500: {g2o_path}")
    print(f"GTSAM {version('gtsam')}, numpy {np.__version__}, {os.cpu_count()} CPUs, "
          f"median of {args.repeats} alternating runs")
    print()
    print("| solver | initial cost | final cost | iterations | solve time (s) | ATE vs GT (m, rigid-aligned) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, rs in runs.items():
        r = rs[0]
        ate = aligned_ate(r["positions"], truth)
        t = statistics.median(x["solve_s"] for x in rs)
        print(f"| {name} | {r['initial_cost']:.6f} | {r['final_cost']:.6f} | {r['iterations']} | {t:.3f} | {ate:.6f} |")
    print()
    print("cost = 1/2 sum of squared Mahalanobis errors (GTSAM's graph.error; GTSAM's includes the prior on vertex 0)")


if __name__ == "__main__":
    main()
