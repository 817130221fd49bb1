#!/usr/bin/env python3
"""The per-frame latency table of `uvo bench --stream --json` (markdown),
with PyTorch's batch-1 stream of the same networks beside it where
`tools/bench_pytorch.py --stream` wrote one (second argument; each of its
runs, CPU or CUDA, a column pair).

    python3 tools/stream_table.py STREAM.json [PYTORCH.json]
"""
import json
import sys


def label(run):
    if run["device"] == "cuda":
        return f"PyTorch CUDA {'TF32' if run.get('tf32') else 'FP32'}"
    return f"PyTorch CPU ({run.get('threads')} threads)"


def main():
    report = json.load(open(sys.argv[1]))
    torch_runs = []
    if len(sys.argv) > 2:
        torch = json.load(open(sys.argv[2]))
        torch_runs = [r for r in torch.get("runs", []) if r.get("stream")]
    print(f"Odometry::step per frame on {report['adapter']['name']} (wall clock, ms)\n")
    extra = "".join(f" {label(r)} median | uvo / it |" for r in torch_runs)
    print("| network | median | p99 | max | frames | start-up | first frame |" + extra)
    print("| --- | --- | --- | --- | --- | --- | --- |" + " --- | --- |" * len(torch_runs))
    for f in report.get("stream", []):
        cells = ""
        for r in torch_runs:
            t = next((s for s in r["stream"] if s["preset"] == f["preset"]), None)
            cells += f" {t['median_ms']:.2f} | {f['median_ms'] / t['median_ms']:.2f} |" if t else " - | - |"
        print(
            f"| {f['preset']} | {f['median_ms']:.2f} | {f['p99_ms']:.2f} | {f['max_ms']:.2f} "
            f"| {f['frames']} | {f['startup_ms']:.1f} | {f['first_ms']:.2f} |" + cells
        )


if __name__ == "__main__":
    main()
