#!/usr/bin/env bash
# One resumable slice of a recipe run of issue 26 (docs/LEARNING.md, "Frame
# skips"): the reproduction's split of the training world (train 00-11,
# validation 12-13; 14-17 untouched), `small` from the flow-pretrained
# encoder, (g)'s schedule, the given loss, seed and largest frame skip. Call it
# again to carry on (it resumes RUNS/NAME); extra arguments go to `uvo train`
# (e.g. --mean-warmup 800).
#
#   tools/recipe-run.sh NAME LOSS SEED SKIP [uvo train options...]
#
# Environment: UVO (default target/release/uvo; train from a copy, so that
# rebuilding does not change a running run), WORLD (default
# data/uvo-train-world: `uvo synth --out data/uvo-train-world --sequences 18
# --frames 600 --size 208x64 --seed 1`), RUNS (default runs), SECONDS_LIMIT
# (default 20000).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 4 ] || { sed -n 2,16p "$0"; exit 2; }
NAME=$1 LOSS=$2 SEED=$3 SKIP=$4
shift 4
UVO=${UVO:-target/release/uvo}
WORLD=${WORLD:-data/uvo-train-world}
OUT=${RUNS:-runs}/$NAME
resume=()
[ -f "$OUT/last.safetensors" ] && resume=(--resume)
weights=()
[ "${LOSS#mse}" != "$LOSS" ] && weights=(--axis-weights standardised)
exec "$UVO" train --data "$WORLD" --resize \
  --train 00,01,02,03,04,05,06,07,08,09,10,11 --val 12,13 \
  --preset small --batch 8 --seq-len 8 --clip-norm 5 --jitter 0 --mirror 0.5 --quiet \
  --init-encoder runs/flow-small/encoder.safetensors \
  --loss "$LOSS" "${weights[@]}" --window 5 --lr 1e-3 --warmup 50 --final-lr-fraction 0.1 --steps 1600 \
  --validate-every 80 --checkpoint-every 40 --seed "$SEED" --max-frame-skip "$SKIP" \
  --max-seconds "${SECONDS_LIMIT:-20000}" --out "$OUT" "${resume[@]}" "$@"
