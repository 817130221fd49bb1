#!/usr/bin/env python3
"""Merges the JSON of `uvo bench --json`, benches/burn-compare and
tools/bench_pytorch.py (taken in one run, see tools/bench_side_by_side.sh)
into the markdown table of README "Performance", with the ratios of issue 9.

    python3 tools/bench_table.py UVO.json BURN.json PYTORCH.json [LOADAVG...]
                                 [--against cpu|cuda|cuda-tf32] [--cpu-fma FMA.json]
A missing file may be given as '-'. `--against` picks the PyTorch run the
ratios are taken to (default cpu; cuda and cuda-tf32 are the CUDA runs with
TF32 off and on). `--cpu-fma` is the output of tools/fma_probe.c taken in the
same run: the kernels' GFLOP/s are then also given as a share of the CPU's own
256-bit FMA peak, beside the share of the adapter's FMA probe.
"""
import argparse
import json


def load(path):
    if path == "-":
        return None
    with open(path) as f:
        return json.load(f)


def by_key(kernels):
    return {(k["name"], k["shape"]): k for k in kernels or []}


def fmt(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


AGAINST = {"cpu": ("cpu", None, "PyTorch CPU"), "cuda": ("cuda", False, "PyTorch CUDA FP32"),
           "cuda-tf32": ("cuda", True, "PyTorch CUDA TF32")}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("uvo")
    ap.add_argument("burn")
    ap.add_argument("pytorch")
    ap.add_argument("loads", nargs="*", help="'PART LOADAVG' of each part, in the order they ran")
    ap.add_argument("--against", choices=sorted(AGAINST), default="cpu")
    ap.add_argument("--cpu-fma", help="tools/fma_probe.c's JSON, taken in the same run")
    a = ap.parse_args()
    uvo, burn, torch = load(a.uvo), load(a.burn), load(a.pytorch)
    loads = a.loads
    device, tf32, who = AGAINST[a.against]
    cpu_fma = load(a.cpu_fma).get("cpu_fma_gflops") if a.cpu_fma else None
    ceiling = uvo["ceiling_gflops"]
    burn_k = by_key(burn["kernels"]) if burn else {}
    torch_cpu = next((r for r in torch["runs"] if r["device"] == device and (tf32 is None or r["tf32"] == tf32)), None) if torch else None
    torch_k = by_key(torch_cpu["kernels"]) if torch_cpu else {}
    print(f"adapter: {uvo['adapter']['name']} ({uvo['adapter']['backend']}, {uvo['adapter']['device_type']}); "
          f"conv2d tiles: {uvo.get('conv_tiles', '?')}, operands in {uvo.get('conv_operands', 'buffers')}; FMA ceiling of this run: {ceiling:.1f} GFLOP/s")
    if cpu_fma:
        print(f"CPU 256-bit FMA peak (tools/fma_probe.c, same run): {cpu_fma:.1f} GFLOP/s; "
              f"the adapter's probe reaches {100 * ceiling / cpu_fma:.0f} % of it")
    if torch:
        where = f"CPU threads {torch_cpu['threads']}" if torch_cpu and device == "cpu" else (torch_cpu["name"] if torch_cpu else f"no {who} run")
        print(f"{torch['library']}, {who}: {where}")
    if loads:
        print("load average (1 min) before each part: " + ", ".join(loads))
    print()
    cpu_col = " uvo % of CPU FMA peak |" if cpu_fma else ""
    print(f"| kernel | shape | uvo GFLOP/s | uvo % of ceiling |{cpu_col} Burn GFLOP/s | uvo / Burn | {who} GFLOP/s | uvo / PyTorch |")
    print("| --- | --- | ---: | ---: |" + (" ---: |" if cpu_fma else "") + " ---: | ---: | ---: | ---: |")
    for k in uvo["kernels"]:
        key = (k["name"], k["shape"])
        b, t = burn_k.get(key), torch_k.get(key)
        label = k["shape"].split("(")[-1].rstrip(")") if "(" in k["shape"] else k["shape"]
        if k["name"] == "gemm":
            label = k["shape"].split(" ")[0]
        cpu_cell = f" {fmt(100 * k['gflops'] / cpu_fma, 1)} % |" if cpu_fma else ""
        print(f"| {k['name']} | {label} | {fmt(k['gflops'])} | {fmt(100 * k['ratio_to_ceiling'], 1)} % |{cpu_cell} "
              f"{fmt(b and b['gflops'])} | {fmt(b and b['gflops'] and k['gflops'] / b['gflops'])} | "
              f"{fmt(t and t['gflops'])} | {fmt(t and k['gflops'] / t['gflops'])} |")
    if uvo["steps"]:
        torch_steps = {s["preset"]: s for s in (torch_cpu["steps"] if torch_cpu else [])}
        print()
        print(f"| network | batch x pairs | uvo train ms/pair | {who} train ms/pair | uvo / PyTorch (train) | "
              f"uvo infer ms/pair | {who} infer ms/pair | uvo / PyTorch (infer) | uvo train peak MiB |")
        print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for s in uvo["steps"]:
            t = torch_steps.get(s["preset"])
            mib = s.get("train_peak_bytes", 0) / 2**20
            print(f"| {s['preset']} | {s['batch']} x {s['pairs_per_sequence']} | {fmt(s['train_ms_per_pair'])} | "
                  f"{fmt(t and t['train_ms_per_pair'])} | {fmt(t and s['train_ms_per_pair'] / t['train_ms_per_pair'])} | "
                  f"{fmt(s['infer_ms_per_pair'])} | {fmt(t and t['infer_ms_per_pair'])} | "
                  f"{fmt(t and s['infer_ms_per_pair'] / t['infer_ms_per_pair'])} | {mib:.1f} |")
    if uvo.get("stream"):
        torch_stream = {s["preset"]: s for s in ((torch_cpu or {}).get("stream") or [])}
        print()
        print(f"| network (batch 1, LSTM carried) | frames | uvo median ms | uvo p99 ms | {who} median ms | {who} p99 ms | "
              f"uvo / PyTorch (median) | uvo / PyTorch (p99) |")
        print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for s in uvo["stream"]:
            t = torch_stream.get(s["preset"])
            print(f"| {s['preset']} | {s['frames']} | {fmt(s['median_ms'])} | {fmt(s['p99_ms'])} | "
                  f"{fmt(t and t['median_ms'])} | {fmt(t and t['p99_ms'])} | "
                  f"{fmt(t and s['median_ms'] / t['median_ms'])} | {fmt(t and s['p99_ms'] / t['p99_ms'])} |")


if __name__ == "__main__":
    main()
