#!/usr/bin/env bash
# Trains the bundled model as models/README.md records it, in slices: each call
# trains for at most SECONDS (default 540) and the next call resumes the run, so
# the training fits machines that are lent for a few minutes at a time (a GPU
# session's commands end after ten). `uvo train` checkpoints on its time limit
# exactly as on Ctrl-C, and a resumed run gives the numbers of an uninterrupted one.
#
#   tools/train-bundled-model.sh [SECONDS]
#
# Environment: UVO (the binary, default target/release/uvo), WORLD (default
# data/uvo-train-world), RUN (default runs/uvo-tiny). When the run has ended
# (all steps done), best.safetensors is copied to models/uvo-tiny.safetensors;
# then record the adapter, wall time and figures in models/README.md.
set -euo pipefail
cd "$(dirname "$0")/.."

UVO=${UVO:-target/release/uvo}
WORLD=${WORLD:-data/uvo-train-world}
RUN=${RUN:-runs/uvo-tiny}
LIMIT=${1:-540}
STEPS=40000

if [ ! -f "$WORLD/poses/17.txt" ]; then
  "$UVO" synth --out "$WORLD" --sequences 18 --frames 600 --size 208x64 --seed 1
fi

resume=()
if [ -f "$RUN/last.safetensors" ]; then resume=(--resume); fi

"$UVO" train --data "$WORLD" \
  --train 00,01,02,03,04,05,06,07,08,09,10,11,12,13,14,15 --val 16,17 \
  --preset tiny --loss uvo --window 5 --batch 8 --seq-len 16 \
  --lr 3e-4 --warmup 500 --final-lr-fraction 0.1 --clip-norm 5 \
  --jitter 0.1 --mirror 0.5 --steps "$STEPS" \
  --validate-every 1000 --checkpoint-every 500 --seed 1 \
  --max-seconds "$LIMIT" --quiet --out "$RUN" "${resume[@]}"

last_step=$(tail -n 200 "$RUN/metrics.jsonl" | grep -o '"step":[0-9]*' | tail -n 1 | cut -d: -f2)
echo "train-bundled-model: step ${last_step:-0} of $STEPS"
if [ "${last_step:-0}" -ge "$STEPS" ]; then
  cp "$RUN/best.safetensors" models/uvo-tiny.safetensors
  echo "train-bundled-model: wrote models/uvo-tiny.safetensors (best by validation)"
fi
