#!/usr/bin/env bash
# The twelve training runs of `uvo reproduce --scale small`, in two lanes of
# `uvo train` processes at once (uvo reproduce itself trains one run at a
# time), each run resumable: call this again to carry on. The runs are the
# ones `uvo reproduce --scale small --runs RUNS` reuses: the same options
# (seeds 1-3; each seed's mse run first, its other losses started from its
# warm-up with --from-warmup). Then:
#
#   uvo reproduce --scale small --runs "$RUNS" --out docs/reproduction-recipe4
#
# (docs/reproduction holds the first recipe's runs, trained without the
# batch-norm refresh; docs/reproduction-recipe2 the second's, which kept
# the best validation after the warm-up; docs/reproduction-recipe3 the
# third's, which keeps the best after step 1200; docs/reproduction-recipe4
# this recipe's: the same runs, each scored by its final weight average,
# average.safetensors, which only a run trained here has: a run recorded
# in docs/reproduction-recipe3 stands by its best's predictions, not its
# average's, so the script trains it again.)
#
# Environment: UVO (default target/release/uvo; train from a copy, so that
# rebuilding does not change a running run), WORLD (default
# data/uvo-train-world: `uvo synth --out data/uvo-train-world --sequences 18
# --frames 600 --size 208x64 --seed 1`), RUNS (default runs/reproduction-small),
# ENCODER (default runs/flow-small/encoder.safetensors), RECORDS (default
# docs/reproduction-recipe4/runs: runs recorded there as finished, by `uvo reproduce
# --no-training` in an earlier session, are not trained again), SECONDS_LIMIT
# (per invocation of uvo train, default 30000), WARMUPS (default RUNS: a
# folder of runs whose mse-seedS saved the end of its mean warm-up with
# these options, e.g. the runs of before --bn-refresh-batches or
# --select-after, which only change validation; then every run of seed S,
# mse included, starts there).
set -euo pipefail
cd "$(dirname "$0")/.."
UVO=${UVO:-target/release/uvo}
WORLD=${WORLD:-data/uvo-train-world}
RUNS=${RUNS:-runs/reproduction-small}
ENCODER=${ENCODER:-runs/flow-small/encoder.safetensors}
RECORDS=${RECORDS:-docs/reproduction-recipe4/runs}
WARMUPS=${WARMUPS:-$RUNS}
mkdir -p "$RUNS"

# train LOSS SEED OPTION...: uvo train with the reproduction's options.
train() {
  local loss=$1 seed=$2 out="$RUNS/$1-seed$2"
  shift 2
  local weights=()
  [ "${loss#mse}" != "$loss" ] && weights=(--axis-weights standardised)
  nice -n 10 "$UVO" train --data "$WORLD" --resize \
    --train 00,01,02,03,04,05,06,07,08,09,10,11 --val 12,13 \
    --preset small --batch 8 --seq-len 8 --clip-norm 5 --jitter 0 --mirror 0.5 --quiet \
    --init-encoder "$ENCODER" --loss "$loss" "${weights[@]}" --window 5 --lr 1e-3 --warmup 50 \
    --final-lr-fraction 0.1 --steps 1600 --validate-every 80 --checkpoint-every 40 \
    --seed "$seed" --mean-warmup 800 --ema-decay 0.995 --bn-refresh-batches 32 --select-after 1200 \
    --max-seconds "${SECONDS_LIMIT:-30000}" --out "$out" "$@" >> "$out.log" 2>&1
}

finished() { [ -f "$1/last.json" ] && grep -q '"step": 1600' "$1/last.json"; }

# A record of these options: the first recipe's records (no batch-norm
# refresh) are not these runs and are trained again; a second recipe's
# record (the best kept after the warm-up) is one where its best came
# after step 1200 anyway, as uvo reproduce judges it.
recorded_finished() {
  finished "$1" || return 1
  grep -q '"select_after": 1200' "$1/config.json" && return 0
  grep -q '"bn_refresh_batches": 32' "$1/config.json" &&
    ! grep -q '"select_after"' "$1/config.json" &&
    [ "$(sed -n 's/.*"best_step": *\([0-9]*\).*/\1/p' "$1/last.json")" -gt 1200 ] 2>/dev/null
}

# ensure_warmup LOSS SEED: LOSS's run of SEED has saved the end of its mean
# warm-up. A run finished in an earlier session is here only as its record:
# it is trained again to step 800 (bit for bit what it was; training is
# deterministic), once, while the other lane waits on the lock.
ensure_warmup() {
  local src="$RUNS/$1-seed$2"
  [ -f "$src/warmup.safetensors" ] && return 0
  (
    flock 9
    [ -f "$src/warmup.safetensors" ] && exit 0
    resume=()
    [ -f "$src/last.safetensors" ] && resume=(--resume)
    train "$1" "$2" --stop-after 800 "${resume[@]}" || true
    [ -f "$src/warmup.safetensors" ]
  ) 9>"$RUNS/.warmup-$1-seed$2.lock"
}

# run LOSS SEED [FROM_LOSS]: one run, resumed if it has a checkpoint, from
# FROM_LOSS's warm-up of the same seed if it has none, skipped if finished
# here or recorded as finished in an earlier session.
run() {
  local loss=$1 seed=$2 from=${3:-} out="$RUNS/$1-seed$2"
  finished "$out" && return 0
  recorded_finished "$RECORDS/$loss-seed$seed" && return 0
  local start=()
  if [ -f "$out/last.safetensors" ]; then start=(--resume)
  elif [ "$WARMUPS" != "$RUNS" ] && [ -f "$WARMUPS/mse-seed$seed/warmup.safetensors" ]; then
    start=(--from-warmup "$WARMUPS/mse-seed$seed")
  elif [ -n "$from" ]; then
    ensure_warmup "$from" "$seed"
    start=(--from-warmup "$RUNS/$from-seed$seed")
  else
    # The warm-up source itself: its first 800 steps go through the lock,
    # so that a run of the other lane waiting on this warm-up never trains
    # the same folder at the same time.
    ensure_warmup "$loss" "$seed"
    start=(--resume)
  fi
  train "$loss" "$seed" "${start[@]}"
}

lane() {
  for job in "$@"; do
    # shellcheck disable=SC2086
    run $job || { echo "run $job failed: see $RUNS/${job%% *}-seed*.log" >&2; return 1; }
  done
}

# Each lane trains a seed's warm-up first and then runs that fork from it;
# the mse and uvo runs of every seed come before the others (the recipe must
# teach both on every seed), and five of those six are done after two runs'
# time per lane: lane 1 trains seed 1's and seed 3's mse runs, then seed 3's
# uvo run, while lane 2 trains seed 2's mse run and seed 1's and 2's uvo runs.
# Seed 3's nll run is lane 2's last: with the seven runs before it recorded,
# each lane then has four runs' time left (lane 1: seed 1's warm-up and nll,
# seed 3's warm-up and mse-composed; lane 2: seed 2's warm-up and
# mse-composed, seed 2's and seed 3's nll).
lane "mse 1" "mse 3" "uvo 3 mse" "nll 1 mse" "mse-composed 3 mse" &
lane "mse 2" "uvo 1 mse" "uvo 2 mse" "mse-composed 1 mse" "mse-composed 2 mse" "nll 2 mse" "nll 3 mse" &
wait
