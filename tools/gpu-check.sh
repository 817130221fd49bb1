#!/usr/bin/env bash
# The check a lent machine with an NVIDIA GPU runs, in one call of at most
# 8 minutes (LIMIT seconds, default 470): what the adapter is, uvo's kernel
# and network benchmark, the per-frame latency of streaming odometry
# (`uvo bench --stream`, table stream.md, beside PyTorch CUDA's batch-1
# stream of the same networks), the per-dispatch profile of a training step
# and of the streaming step (stream-profile.txt), the
# same shapes and steps in PyTorch CUDA with TF32 off and on, and the ratio
# tables. Every part has its own time limit and a failed part is logged, not
# fatal, so whatever ran comes back.
#
#   OUT=DIR tools/gpu-check.sh        (default DIR: $OUT, else gpu-check-out)
#
# Environment: UVO (the binary, default target/release/uvo, built beforehand:
# the device machine reaches no registry), PRESETS (default tiny,paper),
# PROFILE_PRESET (default paper), STREAM_PRESETS (default small,tiny,paper),
# STREAM_FRAMES (default 200), BENCH_FLAGS (extra `uvo bench` flags, e.g.
# --quick for a dry run on lavapipe), LIMIT. Where PyTorch has no CUDA (or is
# missing) the PyTorch part is skipped and the tables hold uvo alone.
set -uo pipefail
cd "$(dirname "$0")/.."

out=${OUT:-gpu-check-out}
mkdir -p "$out"
UVO=${UVO:-target/release/uvo}
PRESETS=${PRESETS:-tiny,paper}
PROFILE_PRESET=${PROFILE_PRESET:-paper}
STREAM_PRESETS=${STREAM_PRESETS:-small,tiny,paper}
STREAM_FRAMES=${STREAM_FRAMES:-200}
LIMIT=${LIMIT:-470}
read -r -a bench_flags <<< "${BENCH_FLAGS:-}"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
start=$(date +%s)
left() { echo $((LIMIT - ($(date +%s) - start))); }
log() { echo "gpu-check: $*" | tee -a "$out/log.txt" >&2; }

# part NAME SECONDS FILE CMD...: CMD's stdout to FILE, stderr to NAME.err,
# killed after min(SECONDS, time left).
part() {
  local name=$1 secs=$2 file=$3
  shift 3
  local budget; budget=$(left)
  ((budget < secs)) && secs=$budget
  if ((secs < 5)); then
    log "$name: skipped, no time left"
    return 1
  fi
  local t0; t0=$(date +%s)
  timeout "$secs" "$@" > "$file" 2> "$out/$name.err"
  local rc=$?
  log "$name: exit $rc after $(($(date +%s) - t0)) s (limit $secs s)"
  return $rc
}

log "start $(date -u +%FT%TZ); load $(cut -d' ' -f1-3 /proc/loadavg); $(nproc) CPUs"
part nvidia-smi 20 "$out/nvidia-smi.txt" nvidia-smi || log "no nvidia-smi"
part info 30 "$out/info.txt" "$UVO" info
part bench 170 "$out/uvo.json" "$UVO" bench --json --presets "$PRESETS" "${bench_flags[@]}"
part stream 45 "$out/stream.json" "$UVO" bench --stream --no-kernels --json --presets "$STREAM_PRESETS" --frames "$STREAM_FRAMES" --reps 1
part profile 90 "$out/profile.json" "$UVO" bench --profile --json --presets "$PROFILE_PRESET" --batch 2 --steps 5 --reps 3
part stream-profile 20 "$out/stream-profile.txt" "$UVO" bench --profile --stream --presets small --reps 20
if python3 -c 'import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)' 2> /dev/null; then
  quick=()
  [[ " ${bench_flags[*]} " == *" --quick "* ]] && quick=(--quick)
  part pytorch 150 "$out/pytorch.json" python3 tools/bench_pytorch.py --presets "$PRESETS" --no-cpu "${quick[@]}"
  part pytorch-stream 40 "$out/pytorch-stream.json" python3 tools/bench_pytorch.py --presets "$STREAM_PRESETS" --no-cpu \
    --no-kernels --no-steps --stream --frames "$STREAM_FRAMES"
else
  log "pytorch: skipped (no torch with CUDA here)"
  echo '{"library": "none", "runs": []}' > "$out/pytorch.json"
fi
[[ -s $out/pytorch-stream.json ]] || echo '{"library": "none", "runs": []}' > "$out/pytorch-stream.json"
if [[ -s $out/stream.json ]]; then
  python3 tools/stream_table.py "$out/stream.json" "$out/pytorch-stream.json" > "$out/stream.md" 2>> "$out/log.txt" \
    || log "stream table failed"
fi

if [[ -s $out/uvo.json ]]; then
  for against in cuda cuda-tf32; do
    python3 tools/bench_table.py "$out/uvo.json" - "$out/pytorch.json" --against "$against" > "$out/table-$against.md" 2>> "$out/log.txt" \
      || log "table against $against failed"
  done
  cat "$out/table-cuda.md"
fi
[[ -s $out/stream.md ]] && cat "$out/stream.md"
log "done in $(($(date +%s) - start)) s; files: $(cd "$out" && echo *)"
