#!/usr/bin/env bash
# Trains the model bundled before the reproduction's (its best checkpoint is
# runs/uvo-small-tune-g3/best.safetensors; models/README.md, "The model
# bundled before"), in resumable slices: each call works for at most SECONDS
# (default 540) and the next call carries on where it stopped, so the
# training fits sessions or machines lent for a while at a time. Every stage
# is a `uvo` command that checkpoints on its time limit exactly as on Ctrl-C;
# a resumed run gives the numbers of an uninterrupted one.
#
#   tools/train-bundled-model.sh [SECONDS]
#
# Stages (each skipped once done):
#   1. the odometry world: 18 sequences of 600 frames at 208x64, seed 1
#      (read at the network's 104x32; train 00-13, validation 14-17);
#   2. the flow world: 6 sequences of 400 frames at 208x64, seed 2, with
#      ground-truth optical flow (another world: pretraining never sees the
#      odometry validation sequences);
#   3. flow pretraining of the encoder (FlowNetS decoder, multi-scale EPE);
#   4. odometry training from the pretrained encoder with the squared loss,
#      every axis standardised by the training targets' spread, without
#      photometric jitter (run (g) of docs/LEARNING.md: with jitter 0.1, run
#      (e), the network never learned the forward speed);
#   5. the covariances: stage 4's best checkpoint fine-tuned with the uvo
#      loss (`--init-model`, lower learning rate);
#   6. stage 5's best.safetensors (by validation t_rel) copied to the bundled
#      model.
#
# Environment: UVO (the binary, default target/release/uvo), DATA (default
# data), RUNS (default runs).
set -euo pipefail
cd "$(dirname "$0")/.."

UVO=${UVO:-target/release/uvo}
DATA=${DATA:-data}
RUNS=${RUNS:-runs}
LIMIT=${1:-540}
WORLD=$DATA/uvo-train-world
FLOW_WORLD=$DATA/uvo-flow-world
FLOW_RUN=$RUNS/flow-small
MEAN_RUN=$RUNS/curve-g3
RUN=$RUNS/uvo-small-tune-g3
FLOW_STEPS=${FLOW_STEPS:-4000}
STEPS=${STEPS:-1600}
TUNE_STEPS=${TUNE_STEPS:-320}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}

start=$(date +%s)
left() { echo $((LIMIT - ($(date +%s) - start))); }

if [ ! -f "$WORLD/synth.json" ]; then
  rm -rf "$WORLD"
  "$UVO" synth --out "$WORLD" --sequences 18 --frames 600 --size 208x64 --seed 1
fi
if [ ! -f "$FLOW_WORLD/synth.json" ]; then
  rm -rf "$FLOW_WORLD"
  "$UVO" synth --out "$FLOW_WORLD" --sequences 6 --frames 400 --size 208x64 --seed 2 --flow
fi

last_step() { tail -n 400 "$1/metrics.jsonl" 2>/dev/null | grep -o '"step":[0-9]*' | tail -n 1 | cut -d: -f2; }

if [ ! -f "$FLOW_RUN/encoder.safetensors" ] || [ "$(last_step "$FLOW_RUN")" != "$FLOW_STEPS" ]; then
  [ "$(left)" -gt 30 ] || exit 0
  resume=(); [ -f "$FLOW_RUN/last.safetensors" ] && resume=(--resume)
  "$UVO" pretrain-flow --data "$FLOW_WORLD" --preset small --resize \
    --train 00,01,02,03,04 --val 05 --steps "$FLOW_STEPS" --batch 8 \
    --lr 1e-3 --clip-norm 5 --mirror 0.5 --validate-every 500 --seed 1 \
    --max-seconds "$(left)" --out "$FLOW_RUN" "${resume[@]}"
  [ "$(last_step "$FLOW_RUN")" = "$FLOW_STEPS" ] || { echo "train-bundled-model: flow pretraining at step $(last_step "$FLOW_RUN") of $FLOW_STEPS"; exit 0; }
fi

TRAIN_ARGS=(--data "$WORLD" --resize
  --train 00,01,02,03,04,05,06,07,08,09,10,11,12,13 --val 14,15,16,17
  --preset small --batch 8 --seq-len 8 --clip-norm 5 --jitter 0 --mirror 0.5 --quiet)

if [ "$(last_step "$MEAN_RUN")" != "$STEPS" ]; then
  [ "$(left)" -gt 30 ] || exit 0
  resume=(); [ -f "$MEAN_RUN/last.safetensors" ] && resume=(--resume)
  "$UVO" train "${TRAIN_ARGS[@]}" --init-encoder "$FLOW_RUN/encoder.safetensors" \
    --loss mse --axis-weights standardised \
    --lr 1e-3 --warmup 50 --final-lr-fraction 0.1 --steps "$STEPS" \
    --validate-every 80 --checkpoint-every 40 --seed 3 \
    --max-seconds "$(left)" --out "$MEAN_RUN" "${resume[@]}"
  echo "train-bundled-model: odometry training at step $(last_step "$MEAN_RUN") of $STEPS"
  [ "$(last_step "$MEAN_RUN")" = "$STEPS" ] || exit 0
fi

[ "$(left)" -gt 30 ] || exit 0
resume=(); [ -f "$RUN/last.safetensors" ] && resume=(--resume)
"$UVO" train "${TRAIN_ARGS[@]}" --init-model "$MEAN_RUN/best.safetensors" \
  --loss uvo --window 5 --lr 1e-4 --warmup 20 --final-lr-fraction 0.1 --steps "$TUNE_STEPS" \
  --validate-every 40 --checkpoint-every 20 --seed 2 \
  --max-seconds "$(left)" --out "$RUN" "${resume[@]}"

echo "train-bundled-model: covariance fine-tuning at step $(last_step "$RUN") of $TUNE_STEPS"
if [ "$(last_step "$RUN")" = "$TUNE_STEPS" ]; then
  echo "train-bundled-model: done; the model is $RUN/best.safetensors (best by validation; models/uvo-small.safetensors is now the reproduction's, models/README.md)"
fi
