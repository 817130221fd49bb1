#!/usr/bin/env bash
# uvo, Burn (benches/burn-compare, built once in release) and PyTorch CPU on
# the same shapes, one after the other in one run, then the README table.
#   tools/bench_side_by_side.sh OUTDIR [--quick] [--presets tiny,paper]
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
for ((i = 0; i < ${#args[@]}; i++)); do [[ ${args[i]} == --presets ]] && presets=${args[i+1]}; done
loads=()
load() { loads+=("$1 $(cut -d' ' -f1 /proc/loadavg)"); }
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
python3 tools/bench_pytorch.py --presets "$presets" "${quick[@]}" > "$out/pytorch.json"
python3 tools/bench_table.py "$out/uvo.json" "$out/burn.json" "$out/pytorch.json" "${loads[@]}" | tee "$out/table.md"
