#!/usr/bin/env python3
"""Merges the JSON of `uvo bench --json`, benches/burn-compare and
tools/bench_pytorch.py (taken in one run, see tools/bench_side_by_side.sh)
into the markdown table of README "Performance", with the ratios of issue 9.

    python3 tools/bench_table.py UVO.json BURN.json PYTORCH.json [LOADAVG...]
A missing file may be given as '-'.
"""
import json
import sys


def load(path):
    if path == "-":
        return None
    with open(path) as f:
        return json.load(f)


def by_key(kernels):
    return {(k["name"], k["shape"]): k for k in kernels or []}


def fmt(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


def main():
    uvo, burn, torch = (load(p) for p in sys.argv[1:4])
    loads = sys.argv[4:]
    ceiling = uvo["ceiling_gflops"]
    burn_k = by_key(burn["kernels"]) if burn else {}
    torch_cpu = next((r for r in torch["runs"] if r["device"] == "cpu"), None) if torch else None
    torch_k = by_key(torch_cpu["kernels"]) if torch_cpu else {}
    print(f"adapter: {uvo['adapter']['name']} ({uvo['adapter']['backend']}, {uvo['adapter']['device_type']}); "
          f"conv2d tiles: {uvo.get('conv_tiles', '?')}; FMA ceiling of this run: {ceiling:.1f} GFLOP/s")
    if torch:
        print(f"{torch['library']}, CPU threads {torch_cpu['threads'] if torch_cpu else '-'}")
    if loads:
        print("load average (1 min) before each part: " + ", ".join(loads))
    print()
    print("| kernel | shape | uvo GFLOP/s | uvo % of ceiling | Burn GFLOP/s | uvo / Burn | PyTorch CPU GFLOP/s | uvo / PyTorch |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for k in uvo["kernels"]:
        key = (k["name"], k["shape"])
        b, t = burn_k.get(key), torch_k.get(key)
        label = k["shape"].split("(")[-1].rstrip(")") if "(" in k["shape"] else k["shape"]
        if k["name"] == "gemm":
            label = k["shape"].split(" ")[0]
        print(f"| {k['name']} | {label} | {fmt(k['gflops'])} | {fmt(100 * k['ratio_to_ceiling'], 1)} % | "
              f"{fmt(b and b['gflops'])} | {fmt(b and b['gflops'] and k['gflops'] / b['gflops'])} | "
              f"{fmt(t and t['gflops'])} | {fmt(t and k['gflops'] / t['gflops'])} |")
    if uvo["steps"]:
        torch_steps = {s["preset"]: s for s in (torch_cpu["steps"] if torch_cpu else [])}
        print()
        print("| network | batch x pairs | uvo train ms/pair | PyTorch CPU train ms/pair | uvo / PyTorch (train) | "
              "uvo infer ms/pair | PyTorch CPU infer ms/pair | uvo / PyTorch (infer) | uvo train peak MiB |")
        print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for s in uvo["steps"]:
            t = torch_steps.get(s["preset"])
            mib = s.get("train_peak_bytes", 0) / 2**20
            print(f"| {s['preset']} | {s['batch']} x {s['pairs_per_sequence']} | {fmt(s['train_ms_per_pair'])} | "
                  f"{fmt(t and t['train_ms_per_pair'])} | {fmt(t and s['train_ms_per_pair'] / t['train_ms_per_pair'])} | "
                  f"{fmt(s['infer_ms_per_pair'])} | {fmt(t and t['infer_ms_per_pair'])} | "
                  f"{fmt(t and s['infer_ms_per_pair'] / t['infer_ms_per_pair'])} | {mib:.1f} |")


if __name__ == "__main__":
    main()
