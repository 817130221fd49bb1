#!/usr/bin/env bash
# Two builds of uvo side by side on the tiny preset, alternating, each twice:
# `uvo bench`'s training step and inference per frame pair and peak bytes,
# and the steady-state steps of a short `uvo train` (its first two steps
# left out). Usage: tools/compare-train-speed.sh OLD_UVO NEW_UVO [DATA]
# (DATA: a training world, default data/uvo-train-world; run from the
# checkout). Nothing else should run meanwhile: the figures are wall times.
set -euo pipefail
old=${1:?usage: $0 OLD_UVO NEW_UVO [DATA]}
new=${2:?usage: $0 OLD_UVO NEW_UVO [DATA]}
data=${3:-data/uvo-train-world}
out=$(mktemp -d /tmp/uvo-speed.XXXXXX)
for round in 1 2; do
  for v in old new; do
    bin=$old; [ "$v" = new ] && bin=$new
    "$bin" bench --json --no-kernels --presets tiny --batch 4 --steps 5 --reps 5 > "$out/bench-$v-$round.json"
    "$bin" train --data "$data" --train 00,01,02,03 --preset tiny --batch 4 --seq-len 5 \
      --loss uvo --window 5 --steps 14 --checkpoint-every 1000 --out "$out/run-$v-$round" --resize --quiet > /dev/null
  done
done
python3 - "$out" <<'PY'
import json, statistics as st, sys
out = sys.argv[1]
print("round build  bench train ms/pair  infer ms/pair  train MB  infer MB  loop ms/pair  loop pairs/s  loop/bench")
for r in (1, 2):
    for v in ("old", "new"):
        b = json.load(open(f"{out}/bench-{v}-{r}.json"))["steps"][0]
        steps = [json.loads(l) for l in open(f"{out}/run-{v}-{r}/metrics.jsonl")]
        steps = [s for s in steps if "seconds" in s][2:]
        loop = st.median(s["seconds"] for s in steps) * 1000 / 20
        print(f"{r:5} {v:5} {b['train_ms_per_pair']:20.1f} {b['infer_ms_per_pair']:14.1f} "
              f"{b['train_peak_bytes']/1e6:9.1f} {b['infer_peak_bytes']/1e6:9.1f} {loop:13.1f} "
              f"{st.median(s['frames_per_s'] for s in steps):13.2f} {loop/b['train_ms_per_pair']:11.3f}")
PY
rm -rf "$out"
