#!/usr/bin/env bash
# Two builds of uvo side by side: `uvo bench`'s training step and inference
# per frame pair and training peak bytes, for each network given, the builds
# alternating, ROUNDS times (default 2). Nothing else should run meanwhile:
# the figures are wall times.
#
#   tools/compare-step-speed.sh OLD_UVO NEW_UVO [PRESET:BATCHxPAIRS ...]
#
# Default networks: small:8x8 (the bundled model's, at its training batch),
# tiny:8x5, paper:1x2. Prints one row per network, round and build, then the
# speed-ups (old / new) of the training step per round.
set -euo pipefail
old=${1:?usage: $0 OLD_UVO NEW_UVO [PRESET:BATCHxPAIRS ...]}
new=${2:?usage: $0 OLD_UVO NEW_UVO [PRESET:BATCHxPAIRS ...]}
shift 2
nets=("$@")
[ ${#nets[@]} -eq 0 ] && nets=(small:8x8 tiny:8x5 paper:1x2)
rounds=${ROUNDS:-2}
out=$(mktemp -d /tmp/uvo-step-speed.XXXXXX)
for net in "${nets[@]}"; do
  preset=${net%%:*}; shape=${net#*:}; batch=${shape%x*}; pairs=${shape#*x}
  for round in $(seq 1 "$rounds"); do
    for v in old new; do
      bin=$old; [ "$v" = new ] && bin=$new
      load=$(cut -d' ' -f1 /proc/loadavg)
      "$bin" bench --json --no-kernels --presets "$preset" --batch "$batch" --steps "$pairs" --reps 3 \
        > "$out/$preset-$v-$round.json" 2> /dev/null
      echo "$load" > "$out/$preset-$v-$round.load"
    done
  done
done
python3 - "$out" "$rounds" "${nets[@]}" <<'PY'
import json, sys
out, rounds, nets = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
print("network  batch x pairs  round  build  load  train ms/pair  infer ms/pair  train peak MB")
speed = []
for net in nets:
    preset, shape = net.split(":")
    for r in range(1, rounds + 1):
        row = {}
        for v in ("old", "new"):
            s = json.load(open(f"{out}/{preset}-{v}-{r}.json"))["steps"][0]
            load = open(f"{out}/{preset}-{v}-{r}.load").read().strip()
            row[v] = s["train_ms_per_pair"]
            print(f"{preset:8} {shape:>13}  {r:5}  {v:5}  {load:>4}  {s['train_ms_per_pair']:13.2f}  "
                  f"{s['infer_ms_per_pair']:13.2f}  {s['train_peak_bytes'] / 2**20:13.1f}")
        speed.append(f"{preset} round {r}: training step {row['old'] / row['new']:.2f}x")
print("\n".join(speed))
PY
rm -rf "$out"
