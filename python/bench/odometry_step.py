"""Per-frame time of uvo.Odometry.step from Python against the Rust
uvo::infer::Odometry on the same frames, in one run, side by side.

    cargo build --release --example odometry_step_timing
    pip install ./python          # release, as users get it
    python3 python/bench/odometry_step.py [--checkpoint models/uvo-small.safetensors]

Two figures:
- side by side: a Rust process and the Python binding alternate
  (ALTERNATIONS times), each over the same FRAMES frames after WARMUP
  untimed steps, so that a change of the machine's load falls on both;
- within each Python call: the call's wall time against the time the Rust
  `Odometry::step` took inside it (the binding times it on its worker
  thread, `Odometry._inner_step_seconds`). Their difference is the binding's
  own cost (argument checks, the frame's copy, the hop to the worker thread,
  the result arrays), measured on the same step, so a busy machine moves
  both alike.
Prints medians and means, the overheads, and the load average before and after.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import uvo

REPO = Path(__file__).resolve().parents[2]


def frames(n, h, w, seed=4):
    """A textured plane sliding by: consecutive frames differ as a camera's do."""
    rng = np.random.default_rng(seed)
    texture = rng.integers(0, 256, (h + 3 * n, w + 3 * n, 3), dtype=np.uint8)
    return [np.ascontiguousarray(texture[2 * i : 2 * i + h, 3 * i : 3 * i + w]) for i in range(n)]


def python_round(odometry, fs, warmup):
    """(wall seconds of each call, seconds of the Rust step inside it)."""
    odometry.reset()
    wall, inner = [], []
    for i, f in enumerate(fs):
        start = time.perf_counter()
        step = odometry.step(f)
        elapsed = time.perf_counter() - start
        if step is not None and i > warmup:
            wall.append(elapsed)
            inner.append(odometry._inner_step_seconds)
    return wall, inner


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default=str(REPO / "models" / "uvo-small.safetensors"))
    p.add_argument("--rust-bin", default=None, help="the built example (default: target/release/examples/odometry_step_timing)")
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--alternations", type=int, default=3)
    args = p.parse_args()
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    rust_bin = Path(args.rust_bin or target / "release" / "examples" / "odometry_step_timing")
    if not rust_bin.is_file():
        sys.exit(f"{rust_bin}: build it first: cargo build --release --example odometry_step_timing")

    load_before = os.getloadavg()
    odometry = uvo.Odometry(args.checkpoint)
    cfg = odometry.config
    fs = frames(args.frames + args.warmup + 1, cfg["image_height"], cfg["image_width"])
    rust, python, inside = [], [], []
    with tempfile.TemporaryDirectory() as d:
        raw = Path(d) / "frames.rgb"
        raw.write_bytes(b"".join(f.tobytes() for f in fs))
        for _ in range(args.alternations):
            out = subprocess.run([str(rust_bin), args.checkpoint, str(raw), str(args.warmup)],
                                 check=True, capture_output=True, text=True).stdout
            rust += json.loads(out.strip().splitlines()[-1])
            wall, inner = python_round(odometry, fs, args.warmup)
            python += wall
            inside += inner
    load_after = os.getloadavg()

    def row(name, s):
        return f"| {name} | {len(s)} | {1e3 * statistics.median(s):.3f} | {1e3 * statistics.mean(s):.3f} | {1e3 * min(s):.3f} |"

    med_r, med_p = statistics.median(rust), statistics.median(python)
    mean_r, mean_p = statistics.mean(rust), statistics.mean(python)
    print(f"adapter: {uvo.adapter_info()['name']}; network {cfg['image_width']}x{cfg['image_height']} ({Path(args.checkpoint).name})")
    print(f"load average (1, 5, 15 min) before: {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}; "
          f"after: {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; cores: {os.cpu_count()}")
    print("| caller | steps | median ms | mean ms | min ms |")
    print("| --- | --- | --- | --- | --- |")
    print(row("Rust `uvo::infer::Odometry::step`", rust))
    print(row("Python `uvo.Odometry.step`", python))
    print(row("the Rust step inside each Python call", inside))
    own = [w - i for w, i in zip(python, inside)]
    print(row("the binding's own cost (call - Rust step)", own))
    print(f"side by side (separate processes): Python/Rust - 1 = median {100 * (med_p / med_r - 1):+.2f} %, mean {100 * (mean_p / mean_r - 1):+.2f} %")
    print(f"within the calls: binding's cost / Rust step = median {100 * statistics.median(own) / statistics.median(inside):.3f} %, "
          f"mean {100 * statistics.mean(own) / statistics.mean(inside):.3f} %")


if __name__ == "__main__":
    main()
