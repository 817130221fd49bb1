#!/usr/bin/env bash
# uvo, Burn (benches/burn-compare, built once in release) and PyTorch CPU on
# the same shapes, one after the other in one run, then the README table,
# with the CPU's own 256-bit FMA peak (tools/fma_probe.c, built with gcc and
# run before and after the benchmarks; the best counts) as a second ceiling.
#   tools/bench_side_by_side.sh OUTDIR [--quick] [--presets tiny,paper] [--stream [--frames N]]
# With --stream both uvo and PyTorch also stream frames at batch 1 (the
# LSTM state carried) and the table gains the per-frame latencies.
# Needs: the uvo binary (UVO, default target/release/uvo: the kernels run in the
# driver's JIT either way, but the host's share of a training step does not), the burn-compare binary (BURN_COMPARE, default
# benches/burn-compare/target/release/burn-compare), python3 with torch.
set -euo pipefail
out=${1:?usage: tools/bench_side_by_side.sh OUTDIR [uvo bench flags]}
shift
mkdir -p "$out"
burn=${BURN_COMPARE:-benches/burn-compare/target/release/burn-compare}
quick=()
for a in "$@"; do [[ $a == --quick ]] && quick=(--quick); done
presets=tiny
args=("$@")
stream=()
for ((i = 0; i < ${#args[@]}; i++)); do
  [[ ${args[i]} == --presets ]] && presets=${args[i+1]}
  [[ ${args[i]} == --stream ]] && stream+=(--stream)
  [[ ${args[i]} == --frames ]] && stream+=(--frames "${args[i+1]}")
done
loads=()
load() { loads+=("$1 $(cut -d' ' -f1 /proc/loadavg)"); }
fma=()
if gcc -O2 -mavx2 -mfma -pthread tools/fma_probe.c -o "$out/fma_probe" 2>/dev/null; then
  load fma-probe
  "$out/fma_probe" "$(nproc)" > "$out/cpu_fma_before.json"
  fma=(--cpu-fma "$out/cpu_fma.json")
else
  echo "no gcc with AVX2/FMA: the CPU FMA peak column is left out" >&2
fi
load uvo
"${UVO:-target/release/uvo}" bench --json "$@" > "$out/uvo.json"
if [[ -x $burn ]]; then
  load burn
  "$burn" "${quick[@]}" > "$out/burn.json"
else
  echo "no $burn: Burn column left empty" >&2
  echo '{"kernels": []}' > "$out/burn.json"
fi
load pytorch
python3 tools/bench_pytorch.py --presets "$presets" "${quick[@]}" "${stream[@]}" > "$out/pytorch.json"
if [[ ${#fma[@]} -gt 0 ]]; then
  load fma-probe
  "$out/fma_probe" "$(nproc)" > "$out/cpu_fma_after.json"
  # The better of the two probes: a busy moment only lowers a probe.
  python3 -c 'import json,sys; r=[json.load(open(p)) for p in sys.argv[1:3]]; json.dump(max(r, key=lambda x: x["cpu_fma_gflops"] or 0), open(sys.argv[3], "w"))' \
    "$out/cpu_fma_before.json" "$out/cpu_fma_after.json" "$out/cpu_fma.json"
fi
python3 tools/bench_table.py "$out/uvo.json" "$out/burn.json" "$out/pytorch.json" "${loads[@]}" "${fma[@]}" | tee "$out/table.md"
