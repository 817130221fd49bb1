#!/usr/bin/env bash
# The learning-curve runs (a) and (b) of docs/LEARNING.md, resumable: each call
# trains run A_OR_B for at most SECONDS (default 540) and carries on where the
# last call stopped; then redraws docs/learning/ with `uvo curve` (with (c) and
# (d), (e) and the PyTorch cross-check of (e) where their runs exist). Run
# (c) is the earlier bundled model's run; (d) is (c) with `--loss nll`; (e),
# stage 4 of tools/train-bundled-model.sh, is the standardised-MSE run; the
# commands are in docs/LEARNING.md.
#
#   tools/learning-curve.sh a|b [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
UVO=${UVO:-target/release/uvo}
WORLD=data/uvo-train-world
case "${1:-}" in
  a) preset=configs/small-plain.toml ;;
  b) preset=small ;;
  *) echo "usage: tools/learning-curve.sh a|b [SECONDS]" >&2; exit 2 ;;
esac
run=runs/curve-$1
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
if [ ! -f "$WORLD/synth.json" ]; then
  rm -rf "$WORLD"
  "$UVO" synth --out "$WORLD" --sequences 18 --frames 600 --size 208x64 --seed 1
fi
resume=(); [ -f "$run/last.safetensors" ] && resume=(--resume)
"$UVO" train --data "$WORLD" --resize \
  --train 00,01,02,03,04,05,06,07,08,09,10,11,12,13 --val 14,15,16,17 \
  --preset "$preset" --loss uvo --window 5 --batch 8 --seq-len 8 \
  --lr 1e-3 --warmup 50 --final-lr-fraction 0.1 --clip-norm 5 --jitter 0.1 --mirror 0.5 \
  --steps 940 --validate-every 160 --checkpoint-every 40 --seed 1 \
  --max-seconds "${2:-540}" --quiet --out "$run" "${resume[@]}"
curves=()
[ -f runs/curve-a/metrics.jsonl ] && curves+=(--run "a: no batch norm, raw targets=runs/curve-a")
[ -f runs/curve-b/metrics.jsonl ] && curves+=(--run "b: batch norm + standardised targets=runs/curve-b")
# (c) counts the 32 000 pairs of its flow pretraining too.
[ -f runs/uvo-small/metrics.jsonl ] && curves+=(--run "c: (b) + flow-pretrained encoder=runs/uvo-small+32000")
[ -f runs/curve-d/metrics.jsonl ] && curves+=(--run "d: (c) with --loss nll=runs/curve-d+32000")
[ -f runs/curve-e/metrics.jsonl ] && curves+=(--run "e: (c)'s encoder, standardised MSE=runs/curve-e+32000")
[ -f runs/curve-g/metrics.jsonl ] && curves+=(--run "g: (e) without jitter=runs/curve-g+32000")
[ -f runs/curve-g3/metrics.jsonl ] && curves+=(--run "g3: (g) with window seed 3=runs/curve-g3+32000")
# Not trained by uvo: the PyTorch study script on the same world from the same encoder.
[ -f runs/pytorch-e/metrics.jsonl ] && curves+=(--run "PyTorch CPU, recipe (e), seed 1=runs/pytorch-e+32000")
[ -f runs/pytorch-e-s2/metrics.jsonl ] && curves+=(--run "PyTorch CPU, recipe (e), seed 2=runs/pytorch-e-s2+32000")
"$UVO" curve "${curves[@]}" --out docs/learning
